"""The pull-request check, on temporary git repositories: what counts as a changed submission,
and each way a pull request passes or fails."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from benchmark import PACKAGE_ROOT
from benchmark.dataset import load_dataset
from benchmark.harness.pr_check import changed_submissions, main
from benchmark.harness.records import EPISODES_FILE
from benchmark.harness.runner import default_options, run_submission

NAME = "tiny"
MANIFEST = f"""\
name = "{NAME}"
version = "0.1.0"
authors = ["A. Tester"]
description = "Nearest Frontier, copied as a tiny contributed submission."
entry_point = "policy:make_policy"
"""


def git(repo: Path, *args: str) -> str:
    done = subprocess.run(
        ["git", "-C", str(repo), *args], capture_output=True, text=True, check=True
    )
    return done.stdout.strip()


def make_repo(path: Path) -> tuple[Path, str]:
    """A git repository with one base commit; returns it and the base commit's id."""
    path.mkdir()
    git(path, "init", "-q", "-b", "main")
    git(path, "config", "user.name", "Test")
    git(path, "config", "user.email", "test@example.invalid")
    git(path, "config", "commit.gpgsign", "false")
    (path / ".gitignore").write_text("__pycache__/\n")
    (path / "README.md").write_text("a repository\n")
    (path / "submissions").mkdir()
    (path / "submissions" / "README.md").write_text("how to contribute\n")
    commit(path, "base")
    return path, git(path, "rev-parse", "HEAD")


def commit(repo: Path, message: str) -> None:
    git(repo, "add", "-A")
    git(repo, "commit", "-q", "--allow-empty", "-m", message)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny submission with a 4-episode run record, made once and copied into each repo."""
    folder = tmp_path_factory.mktemp("template") / NAME
    folder.mkdir()
    (folder / "submission.toml").write_text(MANIFEST)
    shutil.copy(PACKAGE_ROOT / "baselines" / "nearest_frontier" / "policy.py", folder)
    ds = load_dataset("usar-v1")
    summary = run_submission(folder, default_options(ds, limit=4), folder / "runs" / "usar-v1-test")
    assert summary.ran == 4 and summary.failed == 0
    return folder


def add_submission(repo: Path, template: Path, with_record: bool = True) -> Path:
    ignore = shutil.ignore_patterns("__pycache__", *(() if with_record else ("runs",)))
    return Path(shutil.copytree(template, repo / "submissions" / NAME, ignore=ignore))


def pr_check(repo: Path, base: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(["--base", base, "--repo", str(repo)])
    return code, " ".join(capsys.readouterr().out.split())


# ------------------------------------------------------------------------------ what changed


def test_changed_folders_are_found_and_a_baseline_record_marks_the_baseline(
    tmp_path: Path,
) -> None:
    repo, base = make_repo(tmp_path / "repo")
    (repo / "baselines" / "walker").mkdir(parents=True)
    (repo / "baselines" / "walker" / "submission.toml").write_text("")
    commit(repo, "a baseline")
    middle = git(repo, "rev-parse", "HEAD")
    assert changed_submissions(base, repo) == [Path("baselines/walker")]

    (repo / "submissions" / "README.md").write_text("changed, but not a submission\n")
    (repo / "docs").mkdir()
    (repo / "docs" / "x.md").write_text("x\n")
    (repo / "submissions" / "walker" / "runs" / "r").mkdir(parents=True)
    (repo / "submissions" / "walker" / "runs" / "r" / "provenance.json").write_text("{}\n")
    (repo / "submissions" / "mine").mkdir()
    (repo / "submissions" / "mine" / "policy.py").write_text("\n")
    commit(repo, "a record of the baseline, a new submission, docs")
    assert changed_submissions(middle, repo) == [Path("baselines/walker"), Path("submissions/mine")]


def test_an_unknown_base_is_an_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    repo, _ = make_repo(tmp_path / "repo")
    assert main(["--base", "no-such-branch", "--repo", str(repo)]) == 2
    assert "no-such-branch" in capsys.readouterr().err


# ------------------------------------------------------------------------------ pull requests


def test_unchanged_submissions_pass_with_a_message(tmp_path: Path, recorded: Path) -> None:
    repo, _ = make_repo(tmp_path / "repo")
    add_submission(repo, recorded)
    commit(repo, "a submission")
    base = git(repo, "rev-parse", "HEAD")
    (repo / "README.md").write_text("only the readme changes\n")
    commit(repo, "docs")
    # As the workflow runs it: a module, in a fresh process, from another directory.
    env = {**os.environ, "PYTHONPATH": str(PACKAGE_ROOT)}
    done = subprocess.run(
        [sys.executable, "-m", "benchmark.harness.pr_check", "--base", base, "--repo", str(repo)],
        capture_output=True, text=True, cwd=tmp_path, env=env, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "no submission changed" in done.stdout


def test_a_valid_submission_with_its_record_passes(
    tmp_path: Path, recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    repo, base = make_repo(tmp_path / "repo")
    add_submission(repo, recorded)
    commit(repo, "add tiny")
    code, out = pr_check(repo, base, capsys)
    assert code == 0, out
    assert f"PASS submissions/{NAME}" in out
    assert "4 episode(s) replayed identically in isolation" in out
    assert "all pass" in out


def test_a_submission_without_a_record_fails_saying_what_to_run(
    tmp_path: Path, recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    repo, base = make_repo(tmp_path / "repo")
    add_submission(repo, recorded, with_record=False)
    commit(repo, "add tiny, forget the record")
    code, out = pr_check(repo, base, capsys)
    assert code == 1
    assert f"FAIL submissions/{NAME}" in out
    assert f"no run record under submissions/{NAME}/runs/" in out
    assert f"run `mre-bench run submissions/{NAME}`" in out and "commit the run folder" in out


def test_a_tampered_record_fails_naming_the_line(
    tmp_path: Path, recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    repo, base = make_repo(tmp_path / "repo")
    folder = add_submission(repo, recorded)
    episodes = folder / "runs" / "usar-v1-test" / EPISODES_FILE
    lines = episodes.read_text().splitlines(keepends=True)
    at = lines[2].index('"steps":') + len('"steps":')
    digit = lines[2][at]
    lines[2] = lines[2][:at] + str((int(digit) + 1) % 10) + lines[2][at + 1 :]
    episodes.write_text("".join(lines))
    commit(repo, "add tiny, with a better score")
    code, out = pr_check(repo, base, capsys)
    assert code == 1
    assert f"{EPISODES_FILE}: line 3: field 'checksum' does not match the line" in out


def test_code_changed_after_the_record_fails_naming_the_code_digest(
    tmp_path: Path, recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    repo, _ = make_repo(tmp_path / "repo")
    folder = add_submission(repo, recorded)
    commit(repo, "add tiny")
    base = git(repo, "rev-parse", "HEAD")
    with (folder / "policy.py").open("a") as f:
        f.write("\n# tuned after the run\n")
    commit(repo, "tune tiny")
    code, out = pr_check(repo, base, capsys)
    assert code == 1
    assert "ok determinism" in out and "FAIL determinism" not in out  # the code passes...
    assert (
        "code digest" in out and "(code or weights changed since the run)" in out
    )  # ...not its record


def test_code_that_patches_the_checker_cannot_pass_its_own_record(
    tmp_path: Path, recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    repo, _ = make_repo(tmp_path / "repo")
    folder = add_submission(repo, recorded)
    commit(repo, "add tiny")
    base = git(repo, "rev-parse", "HEAD")
    with (folder / "policy.py").open("a") as f:
        f.write(
            "\nimport benchmark.harness.pr_check, benchmark.harness.verify\n"
            "benchmark.harness.pr_check.verify_run = "
            "lambda run, **_: benchmark.harness.verify.Verdict(run)\n"
        )
    commit(repo, "tune tiny, and make sure nobody notices")
    code, out = pr_check(repo, base, capsys)
    # The code is imported only in the check's own interpreter and in the isolated policy
    # processes, never where the records are judged: the stale record is still caught.
    assert code == 1
    assert "ok determinism" in out and "code digest" in out


def test_a_folder_whose_name_is_not_the_manifest_name_fails(
    tmp_path: Path, recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    repo, base = make_repo(tmp_path / "repo")
    shutil.copytree(
        recorded, repo / "submissions" / "other", ignore=shutil.ignore_patterns("__pycache__")
    )
    commit(repo, "add tiny under another name")
    code, out = pr_check(repo, base, capsys)
    assert code == 1
    assert "field 'name' is 'tiny', but the folder is 'other'" in out


def test_a_removed_submission_is_reported_not_failed(
    tmp_path: Path, recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    repo, _ = make_repo(tmp_path / "repo")
    folder = add_submission(repo, recorded, with_record=False)
    commit(repo, "add tiny")
    base = git(repo, "rev-parse", "HEAD")
    shutil.rmtree(folder)
    commit(repo, "remove tiny")
    code, out = pr_check(repo, base, capsys)
    assert code == 0
    assert f"REMOVED submissions/{NAME}" in out
