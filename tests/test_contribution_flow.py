"""A contribution made by CONTRIBUTING.md's steps passes the pull-request check and leaves main
green: its folder lints, imports only the public interface, and its record is one `score`
accepts beside the others. On a tiny frozen track of 8 episodes, so that the check's full
sandboxed replay takes seconds (on usar-v1 it replays 480 episodes, minutes)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from architecture import submission_violations
from test_dataset_cli import TINY_SPEC
from test_pr_check import commit, make_repo
from typer.testing import CliRunner

from benchmark import PACKAGE_ROOT
from benchmark.cli.app import app
from benchmark.dataset import build_dataset
from benchmark.dataset.store import ENV_EXTRA
from benchmark.harness import sandbox
from benchmark.harness.pr_check import main as pr_check_main
from benchmark.scoring.scores import score

NAME = "my_frontier"

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        sandbox.sandbox_problem() is not None and not os.environ.get("CI"),
        reason="the pull-request check needs the sandbox",
    ),
]


def mre_bench(*args: object) -> str:
    result = CliRunner().invoke(app, [str(a) for a in args], env={"COLUMNS": "300"})
    assert result.exit_code == 0, result.output
    return result.output


def test_the_documented_steps_pass_the_check_and_keep_main_green(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    build_dataset(TINY_SPEC, tmp_path / "datasets" / TINY_SPEC.id)
    monkeypatch.setenv(ENV_EXTRA, str(tmp_path / "datasets"))
    track = TINY_SPEC.id
    repo, base = make_repo(tmp_path / "repo")
    # 2. the folder: a copy of Nearest Frontier under its own name, with a README
    folder = repo / "submissions" / NAME
    shutil.copytree(
        PACKAGE_ROOT / "baselines" / "nearest_frontier",
        folder,
        ignore=shutil.ignore_patterns("__pycache__"),
    )
    manifest = folder / "submission.toml"
    manifest.write_text(
        manifest.read_text().replace('name = "nearest_frontier"', f'name = "{NAME}"')
    )
    assert submission_violations(folder) == []
    # 4. check, 5. the full protocol into the folder's runs/, 6. verify in the sandbox
    mre_bench("check", folder)
    mre_bench("run", folder, "--dataset", track, "--out", folder / "runs" / f"{track}-test")
    mre_bench("verify", folder, "--isolated", "--sample", "4")
    # 8. the pull request: that folder and nothing else
    commit(repo, "add my_frontier")
    assert pr_check_main(["--base", base, "--repo", str(repo)]) == 0, capsys.readouterr().out
    # after the merge: the record is scored, nothing refused
    scores = score(repo / "submissions")
    assert scores.refused == []
    assert [e.name for e in scores.entries] == [NAME]
