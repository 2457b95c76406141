"""CONTRIBUTING.md, as a contributor follows it: every command of "Adding a method" run as
written, in order, in a clone of a repository with an ``origin``, ending with the pre-PR check's
PASS and a record ``score`` accepts. On a tiny frozen track of 8 episodes, so that the check's
full sandboxed replay takes seconds (usar-v1's 480 take minutes): the one change made to a
documented command is that track's id for ``usar-v1``. The set-up lines (a venv, pip) are not
run here (network, a GB of wheels); the extra they install is checked against what the pre-PR
check runs instead. Also: docs/interface.md's tables are the interface's fields, and every
contributed method's folder passes the lint and type check the pre-PR check runs."""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from test_dataset_cli import TINY_SPEC
from test_pr_check import git, make_repo
from typer.testing import CliRunner

from benchmark import PACKAGE_ROOT
from benchmark.api import Action, Observation, RobotContext
from benchmark.cli import score as score_command
from benchmark.cli.app import app
from benchmark.cli.pr_check import folder_tools
from benchmark.dataset import build_dataset
from benchmark.dataset.store import ENV_EXTRA
from benchmark.harness import sandbox
from benchmark.harness.submission import MANIFEST_NAME
from benchmark.scoring.scores import score

NAME = "my_method"
"""The method CONTRIBUTING.md's commands name."""
SET_UP = ("python3 -m venv", "pip install", ". .venv/bin/activate")
"""Set-up commands, checked rather than run."""


def documented_commands() -> list[str]:
    """Every command of CONTRIBUTING.md's "Adding a method", in order, one per line."""
    text = (PACKAGE_ROOT / "CONTRIBUTING.md").read_text()
    section = text.split("## Adding a method", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```bash\n(.*?)```", section, flags=re.S)
    return [line.strip() for block in blocks for line in block.splitlines() if line.strip()]


def test_the_set_up_installs_what_the_pre_pr_check_runs() -> None:
    setup = [c for c in documented_commands() if c.startswith(SET_UP)]
    assert setup, "CONTRIBUTING.md's first step installs something"
    installs = " && ".join(setup)
    extras = tomllib.loads((PACKAGE_ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    (extra,) = re.findall(r"pip install -e '\.\[(\w+)\]'", installs)
    tools = {re.split(r"[<>=]", req)[0] for req in extras[extra]}
    assert {"ruff", "mypy", "pytest"} <= tools  # what pr-check and step 4 run
    assert not tools & {"ray", "tensorboard", "mre-bench[marl]", "torchrl", "benchmarl"}
    pin = re.search(r"torch==[\d.]+", installs)
    assert pin is not None and pin.group() in (PACKAGE_ROOT / ".ci" / "run").read_text()


@pytest.mark.slow
@pytest.mark.skipif(
    sandbox.sandbox_problem() is not None and not os.environ.get("CI"),
    reason="the pre-PR check needs the sandbox",
)
def test_every_documented_step_runs_as_written_and_the_check_passes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    build_dataset(TINY_SPEC, tmp_path / "datasets" / TINY_SPEC.id)
    monkeypatch.setenv(ENV_EXTRA, str(tmp_path / "datasets"))  # here and in every command
    origin, _ = make_repo(tmp_path / "origin")
    for name in ("pyproject.toml", ".gitignore"):  # the tools' settings and what git ignores
        shutil.copy(PACKAGE_ROOT / name, origin / name)
    git(origin, "add", "-A")
    git(origin, "commit", "-q", "-m", "the project's settings")
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(origin), str(clone)], check=True)
    git(clone, "config", "user.name", "A. Contributor")
    git(clone, "config", "user.email", "contributor@example.invalid")
    # 2. the folder: Nearest Frontier under its own name, with a README
    folder = clone / "submissions" / NAME
    shutil.copytree(PACKAGE_ROOT / "baselines" / "nearest_frontier", folder,
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    manifest = folder / MANIFEST_NAME
    manifest.write_text(manifest.read_text().replace('"nearest_frontier"', f'"{NAME}"'))
    env = {
        **os.environ,
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
        "MYPY_CACHE_DIR": str(PACKAGE_ROOT / ".mypy_cache"),  # warm, as in a working clone
        "COLUMNS": "300",
    }
    verdict = ""
    for command in documented_commands():
        if command.startswith(SET_UP):
            continue
        done = subprocess.run(["bash", "-c", command.replace("usar-v1", TINY_SPEC.id)],
                              cwd=clone, env=env, capture_output=True, text=True)  # fmt: skip
        assert done.returncode == 0, f"{command}\n{done.stdout}{done.stderr}"
        verdict = done.stdout
    # the last command is the pre-PR check: its verdict, every record replayed
    assert verdict.rstrip().endswith("all pass") and f"PASS submissions/{NAME}" in verdict
    assert f"runs/{TINY_SPEC.id}-test: complete, 8 episode(s) replayed identically" in verdict
    assert git(clone, "status", "--porcelain") == ""  # the try's out/ is ignored, as promised
    scores = score(clone / "submissions")
    assert scores.refused == [] and [e.name for e in scores.entries] == [NAME]


# ------------------------------------------------------------------------------ the interface


def documented_fields(kind: str) -> list[tuple[str, str]]:
    """(field, type) rows of docs/interface.md's table for the class ``kind``."""
    text = (PACKAGE_ROOT / "docs" / "interface.md").read_text()
    section = text.split(f"## `{kind}`", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| `(\w+)` \| `(.+?)` \|", section, flags=re.M)
    return [(name, kind.replace("\\|", "|")) for name, kind in rows]


@pytest.mark.parametrize("kind", [RobotContext, Observation, Action], ids=lambda k: k.__name__)
def test_the_interface_page_lists_every_field_with_its_type(kind: type) -> None:
    fields = [(f.name, str(f.type)) for f in dataclasses.fields(kind)]
    assert documented_fields(kind.__name__) == fields


# ------------------------------------------------------------------------------ contributed code


def contributed() -> list[Path]:
    """Contributed methods' folders: a manifest of their own under submissions/ (the bundled
    baselines' folders there hold records only)."""
    return sorted(p.parent for p in (PACKAGE_ROOT / "submissions").glob(f"*/{MANIFEST_NAME}"))


@pytest.mark.parametrize("folder", contributed(), ids=lambda p: p.name)
def test_each_contributed_method_passes_the_pre_pr_checks_lint_and_types(folder: Path) -> None:
    """mypy's own file list cannot name submissions/ (it refuses a folder without Python
    files): each contributed folder is checked here, as `mre-bench pr-check` checks it."""
    failed = [d for ok, d in folder_tools(PACKAGE_ROOT, folder.relative_to(PACKAGE_ROOT)) if not ok]
    assert failed == []


# ------------------------------------------------------------------------------ what it writes


def test_score_writes_under_out_unless_told_never_the_published_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """CONTRIBUTING's `mre-bench score submissions/` on a clone: out/scores.json, which git
    ignores; leaderboard/scores.json is the publishing workflow's alone (it names it)."""
    monkeypatch.setattr(score_command, "PACKAGE_ROOT", tmp_path)  # a clone of the project
    (tmp_path / "submissions").mkdir()
    done = CliRunner().invoke(app, ["score", str(tmp_path / "submissions")])
    assert done.exit_code == 0, done.output
    assert (tmp_path / "out" / "scores.json").is_file()
    assert not (tmp_path / "leaderboard").exists()
    workflow = (PACKAGE_ROOT / ".github" / "workflows" / "publish.yml").read_text()
    assert "mre-bench score submissions/ --out leaderboard/scores.json" in workflow
    assert "/out/" in (PACKAGE_ROOT / ".gitignore").read_text().split()
