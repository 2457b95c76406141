"""The pull-request check: every submission a pull request changes passes the conformance check,
and every run record it carries replays identically, each episode in isolation.

Run by ``.github/workflows/submissions.yml`` as ``python -m benchmark.harness.pr_check --base
origin/main``; a contributor can run the same command in their clone before pushing.

A changed file under ``submissions/<name>/`` or ``baselines/<name>/`` marks that folder as
changed. A submission's run records live in ``submissions/<name>/runs/*/``, where
``mre-bench run`` writes them; a baseline's records live there too (``baselines/`` holds only
code), so a change to ``submissions/<name>/runs/`` of a baseline marks the baseline.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from benchmark import PACKAGE_ROOT
from benchmark.dataset import DatasetError
from benchmark.harness.conformance import REPORT_PREFIX, CheckItem, CheckReport
from benchmark.harness.records import RecordError
from benchmark.harness.submission import MANIFEST_NAME, SubmissionError, read_manifest
from benchmark.harness.verify import verify_run

KINDS = ("submissions", "baselines")
"""The top-level folders whose sub-folders are submissions."""

CHECK_TIMEOUT_S = 900.0
"""Longest the conformance check of one submission may take."""


class PRCheckError(Exception):
    """The check itself could not run (no git, an unknown base ref)."""


@dataclass
class SubmissionVerdict:
    """What the pull-request check found for one changed submission folder."""

    folder: Path
    """Relative to the repository root, e.g. ``submissions/my_method``."""
    passed: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    removed: bool = False
    """The pull request deletes the folder: nothing is left to check."""

    @property
    def ok(self) -> bool:
        return not self.problems


# ------------------------------------------------------------------------------ what changed


def changed_files(base: str, repo: Path = PACKAGE_ROOT) -> list[str]:
    """Paths (relative, POSIX) changed between the merge base of ``base`` and ``HEAD``."""
    try:
        done = subprocess.run(
            ["git", "-C", str(repo), "diff", "--name-only", "--no-renames", "-z", f"{base}...HEAD"],
            capture_output=True,
            check=False,
        )
    except FileNotFoundError:
        raise PRCheckError("git is not installed") from None
    if done.returncode != 0:
        message = done.stderr.decode(errors="replace").strip()
        raise PRCheckError(f"git diff {base}...HEAD in {repo} failed: {message}")
    return [p for p in done.stdout.decode().split("\0") if p]


def changed_submissions(base: str, repo: Path = PACKAGE_ROOT) -> list[Path]:
    """The submission folders (relative to ``repo``) that a changed file lies in, sorted.

    ``submissions/README.md`` and other files directly under ``submissions/`` or
    ``baselines/`` mark nothing. A change under ``submissions/<name>/`` where only
    ``baselines/<name>/`` is a submission (a baseline's run record) marks the baseline.
    """
    found: set[Path] = set()
    for name in changed_files(base, repo):
        parts = PurePosixPath(name).parts
        if len(parts) < 3 or parts[0] not in KINDS:
            continue
        folder = Path(parts[0], parts[1])
        baseline = Path("baselines", parts[1])
        if (
            parts[0] == "submissions"
            and not (repo / folder / MANIFEST_NAME).is_file()
            and (repo / baseline / MANIFEST_NAME).is_file()
        ):
            folder = baseline
        found.add(folder)
    return sorted(found)


def records_folder(folder: Path, repo: Path = PACKAGE_ROOT) -> Path:
    """Where the run records of a submission folder (relative to ``repo``) live."""
    if folder.parts[0] == "baselines":
        try:
            name = read_manifest(repo / folder).name
        except SubmissionError:
            name = folder.name
        return repo / "submissions" / name / "runs"
    return repo / folder / "runs"


# ------------------------------------------------------------------------------ checking


def run_check(folder: Path, dataset: str, timeout: float = CHECK_TIMEOUT_S) -> CheckReport:
    """:func:`benchmark.harness.conformance.check_submission` in a fresh interpreter.

    The submission's code is imported there and never in this process, which replays the run
    records with each policy isolated: nothing the code does in the check (patching modules,
    leaving state behind) can reach the records' verdict or another submission's check.
    """
    # -P: neither the working directory nor the submission folder goes on sys.path, so no file
    # of the submission shadows a module; PYTHONPATH leads to this very package.
    command = [sys.executable, "-P", "-m", "benchmark.harness.conformance", str(folder), dataset]
    paths = [str(PACKAGE_ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}
    try:
        done = subprocess.run(
            command, capture_output=True, text=True, env=env, timeout=timeout, check=False
        )
    except subprocess.TimeoutExpired:
        return CheckReport(folder, [CheckItem("check", False, f"not done within {timeout:g} s")])
    for line in reversed(done.stdout.splitlines()):
        if line.startswith(REPORT_PREFIX):
            return CheckReport.from_json(line[len(REPORT_PREFIX) :])
    tail = "\n".join(done.stderr.strip().splitlines()[-5:])
    ended = f"the check's process ended (exit code {done.returncode}) without a report:\n{tail}"
    return CheckReport(folder, [CheckItem("check", False, ended)])


def check_changed(
    folder: Path,
    repo: Path = PACKAGE_ROOT,
    dataset: str = "usar-v1",
    log: Callable[[str], None] | None = None,
) -> SubmissionVerdict:
    """Conformance check, then a full isolated replay of every run record, of one folder."""
    verdict = SubmissionVerdict(folder)
    repo = repo.resolve()
    path = repo / folder
    say = log or (lambda _: None)
    if not path.exists():
        verdict.removed = True
        return verdict

    say(f"{folder}: conformance check")
    report = run_check(path, dataset)
    for item in report.items:
        (verdict.passed if item.ok else verdict.problems).append(f"{item.name}: {item.detail}")
    if not report.ok:
        return verdict  # a record of code that does not pass the check would replay in vain
    manifest = read_manifest(path)
    if folder.parts[0] == "submissions" and manifest.name != folder.name:
        verdict.problems.append(
            f"{folder / MANIFEST_NAME}: field 'name' is {manifest.name!r}, but the folder is "
            f"{folder.name!r}; they must match (mre-bench run records under "
            f"submissions/<name>/runs/)"
        )
        return verdict

    runs = records_folder(folder, repo)
    record_dirs = sorted(p for p in runs.iterdir() if p.is_dir()) if runs.is_dir() else []
    if not record_dirs:
        verdict.problems.append(
            f"no run record under {runs.relative_to(repo)}/: run `mre-bench run {folder}` "
            f"(it writes {runs.relative_to(repo)}/<dataset>-<split>/), then `mre-bench verify "
            f"{folder}`, and commit the run folder with the pull request"
        )
        return verdict
    for run in record_dirs:
        rel = run.relative_to(repo)
        say(f"{folder}: replaying every episode of {rel}, each policy isolated")
        try:
            # The record must replay with the code of this pull request: the folder is given,
            # so the path recorded on the contributor's machine does not matter (the manifest
            # and the code digest still must match).
            result = verify_run(run, sample=None, isolated=True, submission=path)
        except (RecordError, SubmissionError, DatasetError) as exc:
            verdict.problems.append(f"run record {rel}: {exc}")
            continue
        if result.ok:
            verdict.passed.append(
                f"run record {rel}: complete, {result.checked} episode(s) replayed identically "
                "in isolation"
            )
        else:
            verdict.problems.extend(f"run record {rel}: {p}" for p in result.problems)
    return verdict


def check_pull_request(
    base: str,
    repo: Path = PACKAGE_ROOT,
    dataset: str = "usar-v1",
    log: Callable[[str], None] | None = None,
) -> list[SubmissionVerdict]:
    """Check every submission folder changed between ``base`` and ``HEAD`` in ``repo``."""
    repo = repo.resolve()
    return [check_changed(f, repo, dataset, log) for f in changed_submissions(base, repo)]


# ------------------------------------------------------------------------------ the command


def summary(verdicts: Sequence[SubmissionVerdict]) -> str:
    """A plain-text report, one block per submission, for the CI log."""
    if not verdicts:
        return "no submission changed: nothing to check"
    lines = []
    for v in verdicts:
        if v.removed:
            lines.append(f"REMOVED {v.folder}: the pull request deletes it; nothing to check")
            continue
        lines.append(f"{'PASS' if v.ok else 'FAIL'} {v.folder}")
        lines.extend(f"  ok   {p}" for p in v.passed)
        for problem in v.problems:
            first, *rest = problem.splitlines()
            lines.append(f"  FAIL {first}")
            lines.extend(f"       {r}" for r in rest)
    failed = sum(not v.ok for v in verdicts)
    lines.append(
        f"{len(verdicts)} submission(s) changed, {failed} failing"
        if failed
        else f"{len(verdicts)} submission(s) changed, all pass"
    )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None, repo: Path = PACKAGE_ROOT) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmark.harness.pr_check",
        description="Check the submissions a pull request changes, as the CI workflow does.",
    )
    parser.add_argument("--base", required=True, help="The branch merged into, e.g. origin/main.")
    parser.add_argument(
        "--repo", type=Path, default=repo, help="The repository (default: this checkout)."
    )
    parser.add_argument("--dataset", default="usar-v1", help="Dataset of the conformance check.")
    args = parser.parse_args(argv)
    try:
        verdicts = check_pull_request(
            args.base, args.repo, args.dataset, log=lambda m: print(m, file=sys.stderr, flush=True)
        )
    except (PRCheckError, DatasetError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(summary(verdicts))
    return 1 if any(not v.ok for v in verdicts) else 0


if __name__ == "__main__":
    sys.exit(main())
