"""The pull-request check: the one submission folder a pull request changes passes the
conformance check, every run record it carries replays identically in the sandbox, and nothing
outside the folder changes.

Run by ``.github/workflows/submissions.yml`` as ``python -m benchmark.harness.pr_check --base
origin/main --repo PR_CHECKOUT``, from the base branch's own checkout, so the code that judges is
never the pull request's; a contributor can run the same command in their clone before pushing.

The submission's code never runs in this process: the conformance check runs in its untrusted
mode (every episode through :class:`~benchmark.harness.isolation.IsolatedRunner`) and returns its
verdict here as a Python value, and the records are replayed isolated. Nothing the code prints,
patches or leaves behind reaches the verdict. What a pull request may change is the business of
:mod:`benchmark.harness.pr_scope`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from benchmark import PACKAGE_ROOT
from benchmark.dataset import DatasetError
from benchmark.harness.conformance import check_submission
from benchmark.harness.pr_scope import (
    PRCheckError,
    baseline_name_taken,
    bundled_baselines,
    changes,
    code_folder,
    pull_request_scope,
)
from benchmark.harness.records import RecordError
from benchmark.harness.sandbox import SandboxUnavailable
from benchmark.harness.submission import SubmissionError
from benchmark.harness.verify import verify_run

Log = Callable[[str], None]
Progress = Callable[[str, int, int], None]
"""``(label, done, total)``, after each replayed episode."""


@dataclass
class SubmissionVerdict:
    """What the pull-request check found for the changed submission folder."""

    folder: Path
    """Relative to the repository root, e.g. ``submissions/my_method``."""
    passed: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    removed: bool = False
    """Nothing is left of the folder's code (a folder that was neither a method nor a bundled
    baseline's records): nothing to check. Deleting a method or a record is refused before."""

    @property
    def ok(self) -> bool:
        return not self.problems


@dataclass
class PullRequestVerdict:
    refused: list[str] = field(default_factory=list)
    """Paths the pull request may not change, each with why; any refuses it unchecked."""
    submission: SubmissionVerdict | None = None
    """The changed submission folder's verdict; None if refused or none changed."""

    @property
    def ok(self) -> bool:
        return not self.refused and (self.submission is None or self.submission.ok)


# ------------------------------------------------------------------------------ checking


def check_changed(
    folder: Path,
    repo: Path = PACKAGE_ROOT,
    dataset: str | None = None,
    log: Log | None = None,
    progress: Progress | None = None,
) -> SubmissionVerdict:
    """Conformance check (untrusted mode), then a full isolated replay of every run record, of
    ``submissions/<name>`` (whose code may be the bundled baseline's, see
    :func:`~benchmark.harness.pr_scope.code_folder`)."""
    verdict = SubmissionVerdict(folder)
    repo = repo.resolve()
    code = repo / code_folder(folder, repo)
    say = log or (lambda _: None)
    if not code.exists():
        verdict.removed = True
        return verdict
    if (taken := baseline_name_taken(folder, repo)) is not None:
        verdict.problems.append(taken)
        return verdict

    say(f"{folder}: conformance check, every policy sandboxed")
    report = check_submission(code, dataset, untrusted=True)
    for item in report.items:
        (verdict.passed if item.ok else verdict.problems).append(f"{item.name}: {item.detail}")
    if not report.ok:
        return verdict  # a record of code that does not pass the check would replay in vain

    runs = repo / folder / "runs"
    record_dirs = sorted(p for p in runs.iterdir() if p.is_dir()) if runs.is_dir() else []
    if not record_dirs:
        verdict.problems.append(
            f"no run record under {folder}/runs/: run `mre-bench run {code_folder(folder, repo)}`"
            f" with `--out {folder}/runs/<dataset>-test`, then `mre-bench verify "
            f"{folder}`, and commit the run folder with the pull request"
        )
        return verdict
    for run in record_dirs:
        _replay(run.relative_to(repo), repo, code, verdict, say, progress)
    return verdict


def _replay(
    rel: Path,
    repo: Path,
    code: Path,
    verdict: SubmissionVerdict,
    say: Log,
    progress: Progress | None,
) -> None:
    """Replay every episode of one record, isolated, into the verdict."""
    say(f"replaying every episode of {rel}, each policy sandboxed")
    advance = None if progress is None else (lambda done, total: progress(str(rel), done, total))
    try:
        # The record must replay with the code of this pull request: the folder is given, so the
        # path recorded on the contributor's machine does not matter (the manifest and the code
        # digest still must match).
        result = verify_run(
            repo / rel, sample=None, isolated=True, submission=code, progress=advance
        )
    except (RecordError, SubmissionError, DatasetError) as exc:
        verdict.problems.append(f"run record {rel}: {exc}")
        return
    if result.ok:
        verdict.passed.append(
            f"run record {rel}: complete, {result.checked} episode(s) replayed identically "
            "in isolation"
        )
    else:
        verdict.problems.extend(f"run record {rel}: {p}" for p in result.problems)


def check_pull_request(
    base: str,
    repo: Path = PACKAGE_ROOT,
    dataset: str | None = None,
    log: Log | None = None,
    progress: Progress | None = None,
) -> PullRequestVerdict:
    """Check the pull request from ``base`` to ``HEAD`` in ``repo``: its scope, then its folder."""
    repo = repo.resolve()
    # A bundled baseline's name is reserved whether the checker's tree or the pull request's has it.
    scope = pull_request_scope(changes(base, repo), bundled_baselines(PACKAGE_ROOT, repo))
    verdict = PullRequestVerdict(refused=scope.refused)
    if scope.folder is not None and not scope.refused:
        verdict.submission = check_changed(scope.folder, repo, dataset, log, progress)
    return verdict


# ------------------------------------------------------------------------------ the command


def summary(verdict: PullRequestVerdict) -> str:
    """A plain-text report for the CI log."""
    if verdict.refused:
        lines = [f"FAIL the pull request changes {len(verdict.refused)} path(s) it may not:"]
        lines.extend(f"  refused {r}" for r in verdict.refused)
        lines.append(
            "a pull request of a method changes only its folder submissions/<name>/, and removes"
            " neither the method nor a record"
        )
        return "\n".join(lines)
    v = verdict.submission
    if v is None:
        return "no submission changed: nothing to check"
    if v.removed:
        return f"REMOVED {v.folder}: the pull request deletes it; nothing to check"
    lines = [f"{'PASS' if v.ok else 'FAIL'} {v.folder}"]
    lines.extend(f"  ok   {p}" for p in v.passed)
    for problem in v.problems:
        first, *rest = problem.splitlines()
        lines.append(f"  FAIL {first}")
        lines.extend(f"       {r}" for r in rest)
    lines.append(f"{v.folder}: {len(v.problems)} problem(s)" if v.problems else "all pass")
    return "\n".join(lines)


@contextmanager
def terminal_progress() -> Iterator[Progress | None]:
    """A progress bar per replayed record on stderr when it is a terminal, else nothing (a CI
    log gets the plain lines of ``log``)."""
    if not sys.stderr.isatty():
        yield None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        TaskID,
        TextColumn,
        TimeRemainingColumn,
    )
    from rich.progress import Progress as Bar

    columns = (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn())
    with Bar(*columns, TimeRemainingColumn(), console=Console(stderr=True)) as bar:
        tasks: dict[str, TaskID] = {}

        def advance(label: str, done: int, total: int) -> None:
            if label not in tasks:
                tasks[label] = bar.add_task(f"replaying {label}", total=total)
            bar.update(tasks[label], completed=done, total=total)

        yield advance


def main(argv: Sequence[str] | None = None, repo: Path = PACKAGE_ROOT) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmark.harness.pr_check",
        description="Check the submission a pull request changes, as the CI workflow does.",
    )
    parser.add_argument("--base", required=True, help="The branch merged into, e.g. origin/main.")
    parser.add_argument(
        "--repo", type=Path, default=repo, help="The repository (default: this checkout)."
    )
    parser.add_argument(
        "--dataset", default=None, help="Dataset of the conformance check (default: as check's)."
    )
    args = parser.parse_args(argv)
    try:
        with terminal_progress() as progress:
            verdict = check_pull_request(
                args.base,
                args.repo,
                args.dataset,
                log=lambda m: print(m, file=sys.stderr, flush=True),
                progress=progress,
            )
    except (PRCheckError, DatasetError, SandboxUnavailable) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(summary(verdict))
    return 0 if verdict.ok else 1


if __name__ == "__main__":
    sys.exit(main())
