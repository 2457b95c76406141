"""The README's first hour, followed as a newcomer would: the setup-and-run block installs what CI
installs and plays the protocol into a folder git ignores, its test command is the one `.ci/run`
runs, and playing the main job leaves `git status` as it found it."""

from __future__ import annotations

import re
import shlex
import subprocess
from pathlib import Path

import pytest
from typer.testing import CliRunner

from benchmark import PACKAGE_ROOT
from benchmark.cli.app import app
from benchmark.cli.run import default_folder
from benchmark.harness.records import read_episodes

README = PACKAGE_ROOT / "README.md"
CI_RUN = PACKAGE_ROOT / ".ci" / "run"
runner = CliRunner()


def bash_blocks() -> list[str]:
    return re.findall(r"^```bash\n(.*?)^```", README.read_text(encoding="utf-8"), re.S | re.M)


def first_block() -> list[list[str]]:
    """The README's setup-and-run block, one argument list per command of its `&&` chain."""
    (line,) = bash_blocks()[0].strip().splitlines()
    return [shlex.split(part) for part in line.split("&&")]


def readme_test_command() -> str:
    """The README's test command: its first block that runs pytest."""
    return next(b for b in bash_blocks() if "pytest" in b).strip()


def command(name: str) -> list[str]:
    """The arguments after ``mre-bench NAME`` in the first block."""
    (found,) = [c[2:] for c in first_block() if c[:2] == ["mre-bench", name]]
    return found


def option(args: list[str], name: str) -> str | None:
    return args[args.index(name) + 1] if name in args else None


def git(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["git", "-C", str(PACKAGE_ROOT), *args], capture_output=True, text=True, check=False
    )


@pytest.fixture(scope="module")
def checkout() -> None:
    found = git("rev-parse", "--show-toplevel")
    if found.returncode != 0 or Path(found.stdout.strip()).resolve() != PACKAGE_ROOT:
        pytest.skip(f"not a git checkout of the project: {found.stderr.strip()}")


def ignored_and_untracked(path: Path) -> bool:
    rel = path.resolve().relative_to(PACKAGE_ROOT).as_posix()
    return git("check-ignore", "-q", rel).returncode == 0 and not git("ls-files", rel).stdout


def status() -> set[str]:
    found = git("status", "--porcelain", "--untracked-files=all")
    assert found.returncode == 0, found.stderr
    return set(found.stdout.splitlines())


def test_the_readme_installs_what_ci_installs() -> None:
    pips = [c for c in first_block() if c[:2] == ["pip", "install"]]
    ci = CI_RUN.read_text(encoding="utf-8")
    assert [c[2:] for c in pips] == [["torch==2.13.0"], ["-e", ".[dev]"]]
    assert re.findall(r"^python -m pip install --quiet (torch==\S+)", ci, re.M) == ["torch==2.13.0"]
    assert re.findall(r"^python -m pip install --quiet -e '([^']+)'", ci, re.M) == [".[dev]"]
    # Besides, AgileRL's venv (docs/env.md, "Recipes"), on the same PyTorch.
    agilerl = r"^\s*\.venv/agilerl/bin/python -m pip install --quiet "
    assert re.findall(agilerl + r"(torch==\S+)", ci, re.M) == ["torch==2.13.0"]
    assert re.findall(agilerl + r"-e '([^']+)'", ci, re.M) == [".[agilerl]"]
    # The CPU-only line installs the same PyTorch, from the index .ci/run takes from the same name.
    cpu = [b.strip() for b in bash_blocks() if "--index-url" in b]
    assert cpu == ['pip install torch==2.13.0 --index-url "$PYTORCH_CPU_INDEX"']
    assert '${PYTORCH_CPU_INDEX:+--index-url "$PYTORCH_CPU_INDEX"}' in ci


def test_the_readme_test_command_is_the_one_ci_runs() -> None:
    lines = [x for x in CI_RUN.read_text(encoding="utf-8").splitlines() if x.strip()]
    assert (
        readme_test_command()
        == lines[-1]
        == "ruff check . && ruff format --check . && mypy && pytest && pytest -m slow"
    )


def test_the_main_job_plays_the_full_protocol_into_a_folder_git_ignores(checkout: None) -> None:
    run = command("run")
    assert run[0] == "baselines/nearest_frontier"
    assert not {"--limit", "--conditions", "--maps", "--starts", "--replicates"} & set(run)
    out = option(run, "--out")
    folder = PACKAGE_ROOT / out if out else default_folder("nearest_frontier", "usar-v1", "test")
    assert ignored_and_untracked(folder), f"{folder} is not a scratch folder git ignores"
    episode = command("episode")
    for picture in ("--png", "--gif"):
        path = option(episode, picture)
        assert path is not None and ignored_and_untracked(PACKAGE_ROOT / path), (picture, path)


def test_the_default_run_folder_is_never_a_committed_record(checkout: None) -> None:
    folder = default_folder("nearest_frontier", "usar-v1", "test")
    assert (PACKAGE_ROOT / "submissions/nearest_frontier/runs/usar-v1-test").is_dir()
    assert ignored_and_untracked(folder)


def test_the_main_job_on_a_few_episodes_leaves_git_status_clean(
    checkout: None, tmp_path: Path
) -> None:
    """Its own commands, cut to 3 episodes and pointed at a temporary folder: whatever they write
    besides (a record rewritten, a picture at the top level) shows in `git status`."""
    before = status()
    run, out = command("run"), tmp_path / "record"
    if "--out" in run:
        del run[run.index("--out") : run.index("--out") + 2]
    result = runner.invoke(app, ["run", *run, "--limit", "3", "--workers", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    lines, _ = read_episodes(out)
    assert len(lines) == 3

    episode = command("episode")
    pictures = [episode.index(flag) + 1 for flag in ("--png", "--gif")]
    for at in pictures:
        episode[at] = str(tmp_path / Path(episode[at]).name)
    result = runner.invoke(app, ["episode", *episode])
    assert result.exit_code == 0, result.output
    assert all(Path(episode[at]).stat().st_size > 0 for at in pictures)
    assert status() - before == set(), "the README's main job wrote into the tracked tree"
