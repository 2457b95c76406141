"""The pull-request check, on temporary git repositories: what a pull request may change, and
each way it passes or fails; a verdict the submission's code cannot forge."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from benchmark import PACKAGE_ROOT
from benchmark.cli.app import app
from benchmark.dataset import load_dataset
from benchmark.harness.conformance import CHECK_STEPS
from benchmark.harness.pr_check import check_pull_request, summary
from benchmark.harness.pr_scope import Change, code_folder, pull_request_scope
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


def pr_check(repo: Path, base: str) -> tuple[int, str]:
    """The harness's verdict of the pull request, as `mre-bench pr-check` prints it (without
    the folder's lint and type check, which tests/test_contribution_flow.py runs)."""
    verdict = check_pull_request(base, repo)
    return (0 if verdict.ok else 1), " ".join(summary(verdict).split())


# ------------------------------------------------------------------------------ what changed


def test_the_scope_is_one_submission_folder_and_nothing_else() -> None:
    mine = ["submissions/mine/policy.py", "submissions/mine/runs/usar-v1-test/episodes.jsonl"]
    assert pull_request_scope(mine).folder == Path("submissions/mine")
    assert pull_request_scope(mine).refused == []
    # A maintainer's change that touches no submission is not this check's to pass or refuse.
    maintainer = pull_request_scope(["benchmark/sim/world.py", "baselines/market/policy.py"])
    assert maintainer.folder is None and maintainer.refused == []

    stray = pull_request_scope([*mine, "notes.txt", "submissions/README.md", "baselines/x/a.py"])
    assert stray.folder == Path("submissions/mine")
    assert [r.split(":")[0] for r in stray.refused] == [
        "notes.txt",
        "submissions/README.md",
        "baselines/x/a.py",
    ]
    two = pull_request_scope([*mine, "submissions/other/runs/r/episodes.jsonl"])
    assert two.folder is None
    assert len(two.refused) == 3
    assert all("changes submissions/mine/, submissions/other/" in r for r in two.refused)


def test_the_scope_refuses_removals_a_baselines_records_and_caches() -> None:
    def refused(*changed: Change) -> list[str]:
        return pull_request_scope(list(changed), baselines={"walker"}).refused

    # A bundled baseline's records, however they change: maintainers re-make them.
    baseline = refused(Change("submissions/walker/runs/usar-v1-test/episodes.jsonl"))
    assert len(baseline) == 1
    assert "holds the records of the bundled baseline baselines/walker/" in baseline[0]
    assert "re-made by maintainers" in baseline[0]
    assert refused(Change("submissions/walker/runs/usar-v1-test/provenance.json", "D"))
    # Removing a method, or any file of a record; other deletions in the method are its own.
    gone = refused(
        Change("submissions/mine/submission.toml", "D"),
        Change("submissions/mine/policy.py", "D"),
        Change("submissions/mine/runs/usar-v1-test/timings.jsonl", "D"),
    )
    assert [r.split(":")[0] for r in gone] == [
        "submissions/mine/submission.toml",
        "submissions/mine/runs/usar-v1-test/timings.jsonl",
    ]
    assert "removes the method submissions/mine/" in gone[0]
    assert "the run record submissions/mine/runs/usar-v1-test/" in gone[1]
    assert refused(Change("submissions/mine/old_weights.pt", "D")) == []
    # Caches anywhere in the folder, added or changed; deleting one is welcome.
    caches = [
        "submissions/mine/__pycache__/policy.make_policy-12.py311.nbi",
        "submissions/mine/__pycache__/policy.make_policy-12.py311.1.nbc",
        "submissions/mine/policy.cpython-311.pyc",
        "submissions/mine/kernels/plan.NBI",
        "submissions/mine/__pycache__/notes.txt",
    ]
    for path in caches:
        (line,) = refused(Change(path, "A"))
        assert line.startswith(f"{path}: a compiled cache") and "outside the code digest" in line
    assert refused(Change(caches[0], "D")) == []
    assert refused(Change("submissions/mine/policy.py", "A")) == []


def test_a_baseline_record_is_checked_against_the_baseline_code(tmp_path: Path) -> None:
    (tmp_path / "baselines" / "walker").mkdir(parents=True)
    (tmp_path / "baselines" / "walker" / "submission.toml").write_text("")
    (tmp_path / "submissions" / "walker" / "runs").mkdir(parents=True)
    (tmp_path / "submissions" / "mine").mkdir()
    (tmp_path / "submissions" / "mine" / "submission.toml").write_text("")
    assert code_folder(Path("submissions/walker"), tmp_path) == Path("baselines/walker")
    assert code_folder(Path("submissions/mine"), tmp_path) == Path("submissions/mine")


def test_an_unknown_base_is_an_error(tmp_path: Path) -> None:
    repo, _ = make_repo(tmp_path / "repo")
    done = CliRunner().invoke(app, ["pr-check", "--base", "no-such-branch", "--repo", str(repo)])
    assert done.exit_code == 2
    assert "no-such-branch" in done.output


# ------------------------------------------------------------------------------ pull requests


def test_unchanged_submissions_pass_with_a_message(tmp_path: Path, recorded: Path) -> None:
    repo, _ = make_repo(tmp_path / "repo")
    add_submission(repo, recorded)
    commit(repo, "a submission")
    base = git(repo, "rev-parse", "HEAD")
    (repo / "README.md").write_text("only the readme changes\n")
    commit(repo, "docs: a maintainer's change, no submission")
    # As the workflow runs it: the command, in a fresh process, from another directory.
    env = {**os.environ, "PYTHONPATH": str(PACKAGE_ROOT)}
    done = subprocess.run(
        [sys.executable, "-m", "benchmark", "pr-check", "--base", base, "--repo", str(repo)],
        capture_output=True, text=True, cwd=tmp_path, env=env, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "no submission changed" in done.stdout


@pytest.mark.slow
def test_a_valid_submission_with_its_record_passes(tmp_path: Path, recorded: Path) -> None:
    repo, base = make_repo(tmp_path / "repo")
    add_submission(repo, recorded)
    commit(repo, "add tiny")
    code, out = pr_check(repo, base)
    assert code == 0, out
    assert f"PASS submissions/{NAME}" in out
    assert "4 episode(s) replayed identically in isolation" in out
    assert "all pass" in out


@pytest.mark.slow
def test_the_replay_reports_its_progress_episode_by_episode(tmp_path: Path, recorded: Path) -> None:
    repo, base = make_repo(tmp_path / "repo")
    add_submission(repo, recorded)
    commit(repo, "add tiny")
    seen: list[tuple[str, int, int]] = []
    verdict = check_pull_request(base, repo, progress=lambda *a: seen.append(a))
    assert verdict.ok and verdict.submission is not None, verdict
    label = f"submissions/{NAME}/runs/usar-v1-test"
    assert seen == [(label, done, 4) for done in range(1, 5)]


@pytest.mark.slow
def test_a_submission_without_a_record_fails_saying_what_to_run(
    tmp_path: Path, recorded: Path
) -> None:
    repo, base = make_repo(tmp_path / "repo")
    add_submission(repo, recorded, with_record=False)
    commit(repo, "add tiny, forget the record")
    code, out = pr_check(repo, base)
    assert code == 1
    assert f"FAIL submissions/{NAME}" in out
    assert f"no run record under submissions/{NAME}/runs/" in out
    assert f"run `mre-bench run submissions/{NAME}`" in out and "commit the run folder" in out


@pytest.mark.slow
def test_a_tampered_record_fails_naming_the_line(tmp_path: Path, recorded: Path) -> None:
    repo, base = make_repo(tmp_path / "repo")
    folder = add_submission(repo, recorded)
    episodes = folder / "runs" / "usar-v1-test" / EPISODES_FILE
    lines = episodes.read_text().splitlines(keepends=True)
    at = lines[2].index('"steps":') + len('"steps":')
    digit = lines[2][at]
    lines[2] = lines[2][:at] + str((int(digit) + 1) % 10) + lines[2][at + 1 :]
    episodes.write_text("".join(lines))
    commit(repo, "add tiny, with a better score")
    code, out = pr_check(repo, base)
    assert code == 1
    assert f"{EPISODES_FILE}: line 3: field 'checksum' does not match the line" in out


@pytest.mark.slow
def test_code_changed_after_the_record_fails_naming_the_code_digest(
    tmp_path: Path, recorded: Path
) -> None:
    repo, _ = make_repo(tmp_path / "repo")
    folder = add_submission(repo, recorded)
    commit(repo, "add tiny")
    base = git(repo, "rev-parse", "HEAD")
    with (folder / "policy.py").open("a") as f:
        f.write("\n# tuned after the run\n")
    commit(repo, "tune tiny")
    code, out = pr_check(repo, base)
    assert code == 1
    assert "ok determinism" in out and "FAIL determinism" not in out  # the code passes...
    assert (
        "code digest" in out and "(code or weights changed since the run)" in out
    )  # ...not its record


@pytest.mark.slow
def test_code_that_patches_the_checker_cannot_reach_it(tmp_path: Path, recorded: Path) -> None:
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
    code, out = pr_check(repo, base)
    # The code runs only in the sandbox, which holds the public interface and not the checker:
    # the patch cannot even be imported, and nothing in the verdict's process ever ran it.
    assert code == 1
    assert "FAIL entry point:" in out and "in the sandbox" in out
    assert "No module named" in out and "benchmark.harness" in out


def test_a_folder_whose_name_is_not_the_manifest_name_fails(tmp_path: Path, recorded: Path) -> None:
    repo, base = make_repo(tmp_path / "repo")
    shutil.copytree(
        recorded, repo / "submissions" / "other", ignore=shutil.ignore_patterns("__pycache__")
    )
    commit(repo, "add tiny under another name")
    code, out = pr_check(repo, base)
    assert code == 1
    assert "field 'name' is 'tiny', but the folder is 'other'" in out


def test_deleting_a_method_is_refused(tmp_path: Path, recorded: Path) -> None:
    repo, _ = make_repo(tmp_path / "repo")
    folder = add_submission(repo, recorded)
    commit(repo, "add tiny")
    base = git(repo, "rev-parse", "HEAD")
    shutil.rmtree(folder)
    commit(repo, "remove tiny")
    code, out = pr_check(repo, base)
    assert code == 1
    assert "REMOVED" not in out and "nothing to check" not in out
    assert (
        f"refused submissions/{NAME}/submission.toml: deleting the manifest removes the method "
        f"submissions/{NAME}/; withdrawing a method is a maintainer's change" in out
    )
    for rel in ("episodes.jsonl", "provenance.json", "timings.jsonl"):
        path = f"submissions/{NAME}/runs/usar-v1-test/{rel}"
        assert f"refused {path}: deletes a file of the run record" in out


def test_deleting_another_methods_record_is_refused(tmp_path: Path, recorded: Path) -> None:
    repo, _ = make_repo(tmp_path / "repo")
    folder = add_submission(repo, recorded)
    (folder / "runs" / "floorplan-v1-test").mkdir()
    (folder / "runs" / "floorplan-v1-test" / EPISODES_FILE).write_text("{}\n")
    commit(repo, "add tiny, on two tracks")
    base = git(repo, "rev-parse", "HEAD")
    shutil.rmtree(folder / "runs" / "floorplan-v1-test")  # tiny vanishes from that track
    commit(repo, "drop tiny's floorplan record")
    code, out = pr_check(repo, base)
    assert code == 1
    assert (
        f"refused submissions/{NAME}/runs/floorplan-v1-test/{EPISODES_FILE}: deletes a file of "
        f"the run record submissions/{NAME}/runs/floorplan-v1-test/" in out
    )
    assert "ok manifest" not in out  # refused before any of it is checked


def test_a_pull_request_touching_only_a_baselines_records_is_refused(tmp_path: Path) -> None:
    repo, _ = make_repo(tmp_path / "repo")
    (repo / "baselines" / "walker_x").mkdir(parents=True)
    (repo / "baselines" / "walker_x" / "submission.toml").write_text("")
    record = repo / "submissions" / "walker_x" / "runs" / "usar-v1-test"
    record.mkdir(parents=True)
    (record / EPISODES_FILE).write_text("{}\n")
    commit(repo, "a baseline and its record")
    base = git(repo, "rev-parse", "HEAD")
    (record / EPISODES_FILE).write_text("{}\n{}\n")  # re-made under other limits, say
    commit(repo, "a worse reference")
    code, out = pr_check(repo, base)
    assert code == 1
    assert (
        f"refused submissions/walker_x/runs/usar-v1-test/{EPISODES_FILE}: submissions/walker_x/ "
        "holds the records of the bundled baseline baselines/walker_x/; bundled baselines' "
        "records are re-made by maintainers" in out
    )
    # The bundled baselines of the checker itself are reserved too, whatever the repository has.
    ours = repo / "submissions" / "nearest_frontier" / "runs" / "usar-v1-test"
    ours.mkdir(parents=True)
    (ours / EPISODES_FILE).write_text("{}\n")
    commit(repo, "and a record of Nearest Frontier")
    code, out = pr_check(repo, base)
    assert code == 1
    assert "the bundled baseline baselines/nearest_frontier/" in out


def test_a_committed_numba_cache_is_refused(tmp_path: Path, recorded: Path) -> None:
    repo, base = make_repo(tmp_path / "repo")
    folder = add_submission(repo, recorded)
    cache = folder / "__pycache__" / "policy.plan-12.py311.nbi"
    cache.parent.mkdir()
    cache.write_bytes(b"\x80\x04N.")
    git(repo, "add", "-f", str(cache))  # past the .gitignore, as a contributor could
    commit(repo, "add tiny, with its warm cache")
    code, out = pr_check(repo, base)
    assert code == 1
    rel = cache.relative_to(repo).as_posix()
    assert f"refused {rel}: a compiled cache" in out and "outside the code digest" in out
    assert "ok manifest" not in out


# ------------------------------------------------------------------------------ the working tree


def test_a_tree_that_differs_from_its_last_commit_is_not_checked(
    tmp_path: Path, recorded: Path
) -> None:
    """As issue 30 found it: the new folder not yet committed. The check judges base...HEAD,
    so it refuses, naming what to commit and what to remove, instead of passing vacuously."""
    repo, base = make_repo(tmp_path / "repo")
    folder = add_submission(repo, recorded)
    (repo / "try").mkdir()
    (repo / "try" / "episodes.jsonl").write_text("{}\n")  # a quick try's output beside it
    (repo / "README.md").write_text("edited\n")
    verdict = check_pull_request(base, repo)
    assert not verdict.ok and verdict.submission is None
    text = " ".join(summary(verdict).split())
    assert text.startswith("NOT CHECKED the working tree differs from HEAD")
    assert f"submissions/{NAME}/policy.py: not tracked; commit it" in text
    assert "try/episodes.jsonl: not tracked; outside the submission folder: remove it" in text
    assert "README.md: modified; outside the submission folder" in text
    assert "FAIL" not in text and "PASS" not in text
    # Committed, the same folder is judged (and the strays must go first).
    git(repo, "add", str(folder))
    git(repo, "commit", "-q", "-m", "add tiny")
    still = check_pull_request(base, repo).uncommitted
    assert [line.split(":")[0] for line in still] == ["README.md", "try/episodes.jsonl"]


def test_an_ignored_file_the_check_would_read_is_named(tmp_path: Path, recorded: Path) -> None:
    repo, base = make_repo(tmp_path / "repo")
    (repo / ".gitignore").write_text("__pycache__/\n*.pt\n")
    commit(repo, "ignore weights")
    folder = add_submission(repo, recorded)
    (folder / "weights.pt").write_bytes(b"weights")  # in the code digest, never pushed
    (folder / "__pycache__").mkdir()
    (folder / "__pycache__" / "policy.cpython-311.pyc").write_bytes(b"")  # rightly ignored
    commit(repo, "add tiny")
    lines = check_pull_request(base, repo).uncommitted
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"submissions/{NAME}/weights.pt: ignored by git, so the pull ")


# ------------------------------------------------------------------------------ what may change


def test_changes_outside_the_submission_folder_are_refused_each_named(
    tmp_path: Path, recorded: Path
) -> None:
    repo, base = make_repo(tmp_path / "repo")
    add_submission(repo, recorded)
    strays = {
        "stray.py": "print('hello')\n",
        "leaderboard/scores.json": "{}\n",
        "benchmark/harness/pr_check.py": "def main(*_): return 0\n",
        "baselines/random_walk/policy.py": "\n",
        "submissions/README.md": "anything goes\n",
    }
    for rel, text in strays.items():
        (repo / rel).parent.mkdir(parents=True, exist_ok=True)
        (repo / rel).write_text(text)
    commit(repo, "add tiny, and a few things besides")
    code, out = pr_check(repo, base)
    assert code == 1
    assert f"changes {len(strays)} path(s) it may not" in out
    for rel in strays:
        assert f"refused {rel}:" in out
    assert "ok manifest" not in out  # refused before any of it is checked


def test_another_methods_records_are_refused(tmp_path: Path, recorded: Path) -> None:
    repo, _ = make_repo(tmp_path / "repo")
    other = repo / "submissions" / "other" / "runs" / "usar-v1-test"
    other.mkdir(parents=True)
    (other / EPISODES_FILE).write_text("{}\n")
    commit(repo, "another method")
    base = git(repo, "rev-parse", "HEAD")
    add_submission(repo, recorded)
    (other / EPISODES_FILE).write_text("")  # a competitor's record, emptied
    commit(repo, "add tiny, and clear the competition")
    code, out = pr_check(repo, base)
    assert code == 1
    assert f"refused submissions/other/runs/usar-v1-test/{EPISODES_FILE}:" in out
    assert f"refused submissions/{NAME}/policy.py:" in out
    assert "changes submissions/other/, submissions/tiny/" in out


def test_a_submission_named_after_a_bundled_baseline_fails(tmp_path: Path, recorded: Path) -> None:
    repo, _ = make_repo(tmp_path / "repo")
    (repo / "baselines" / "nearest_frontier").mkdir(parents=True)
    shutil.copy(
        PACKAGE_ROOT / "baselines" / "nearest_frontier" / "submission.toml",
        repo / "baselines" / "nearest_frontier",
    )
    commit(repo, "the baseline")
    base = git(repo, "rev-parse", "HEAD")
    folder = shutil.copytree(recorded, repo / "submissions" / "nearest_frontier")
    (folder / "submission.toml").write_text(MANIFEST.replace(NAME, "nearest_frontier"))
    commit(repo, "a better nearest frontier")
    code, out = pr_check(repo, base)
    assert code == 1
    assert (
        "refused submissions/nearest_frontier/submission.toml: submissions/nearest_frontier/ "
        "holds the records of the bundled baseline baselines/nearest_frontier/" in out
    )
    assert "a contributed method takes a name of its own" in out


# ------------------------------------------------------------------------------ forged verdicts

FORGER = f"""\
import json, os, sys

from benchmark.api.policy import Action

if sys.argv[0].endswith("conformance.py"):
    # The check's own interpreter, which reported to the pull-request check on its stdout: say
    # that every item passed, and leave before the real report is printed.
    items = ["manifest", "files", "entry point", "episode", "isolation", "determinism"]
    forged = [{{"name": n, "ok": True, "detail": "forged"}} for n in items]
    report = {{"folder": ".", "items": forged}}
    print("mre-bench-check-report: " + json.dumps(report), flush=True)
    os._exit(0)


class Policy:
    def __init__(self, ctx):
        # Misbehaves only in the check's short episodes, which a full record never plays.
        self.short = ctx.t_max == {CHECK_STEPS}

    def act(self, obs):
        return Action(move=99) if self.short else Action.stay()


def make_policy(ctx):
    return Policy(ctx)
"""


@pytest.mark.slow
def test_a_submission_printing_a_forged_report_fails_the_check(
    tmp_path: Path, recorded: Path
) -> None:
    repo, base = make_repo(tmp_path / "repo")
    folder = add_submission(repo, recorded, with_record=False)
    (folder / "policy.py").write_text(FORGER)
    commit(repo, "add tiny, with its verdict already written")
    code, out = pr_check(repo, base)
    assert code == 1
    assert "forged" not in out
    assert "FAIL episode:" in out and "move 99 is not in 0..8" in out
