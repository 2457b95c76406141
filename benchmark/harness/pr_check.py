"""The pull-request check: the one submission folder a pull request changes passes the
conformance check, every run record it carries replays identically in the sandbox, and nothing
outside the folder changes.

Run by ``.github/workflows/submissions.yml`` as ``mre-bench pr-check --base origin/main --repo
PR_CHECKOUT`` (:mod:`benchmark.cli.pr_check`), from the base branch's own checkout, so the code
that judges is never the pull request's; a contributor runs the same command in their clone
before pushing. It judges ``base...HEAD`` and refuses to run while the working tree differs from
``HEAD`` (:mod:`benchmark.harness.pr_tree`), so on a contributor's machine it judges exactly what
the pull request will hold.

The submission's code never runs in this process: the conformance check runs in its untrusted
mode (every episode through :class:`~benchmark.harness.isolation.IsolatedRunner`) and returns its
verdict here as a Python value, and every record is replayed once, isolated, by the replay
``mre-bench verify`` runs (:func:`benchmark.harness.verify.verify_run`), on ``workers``
processes. Nothing the code prints, patches or leaves behind reaches the verdict. What a pull
request may change is the business of :mod:`benchmark.harness.pr_scope`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from benchmark import PACKAGE_ROOT
from benchmark.dataset import DatasetError
from benchmark.harness.conformance import check_submission
from benchmark.harness.pr_scope import (
    baseline_name_taken,
    bundled_baselines,
    changes,
    code_folder,
    pull_request_scope,
)
from benchmark.harness.pr_tree import tree_differences
from benchmark.harness.records import RecordError
from benchmark.harness.submission import SubmissionError
from benchmark.harness.verify import verify_run

Log = Callable[[str], None]
Progress = Callable[[str, int, int], None]
"""``(label, done, total)``, after each replayed episode."""
Before = Callable[[Path, Path], list[tuple[bool, str]]]
"""``(repo, folder) -> [(passed, detail)]``: checks that read the folder without running its
code (lint, types), made before the conformance check; any failure stops the check there."""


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
    uncommitted: list[str] = field(default_factory=list)
    """Paths where the working tree differs from ``HEAD``, each with what to do
    (:func:`~benchmark.harness.pr_tree.tree_differences`); any stops the check unchecked."""

    @property
    def ok(self) -> bool:
        if self.refused or self.uncommitted:
            return False
        return self.submission is None or self.submission.ok


# ------------------------------------------------------------------------------ checking


def check_changed(
    folder: Path,
    repo: Path = PACKAGE_ROOT,
    dataset: str | None = None,
    log: Log | None = None,
    progress: Progress | None = None,
    workers: int = 1,
    before: Before | None = None,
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

    for passed, detail in before(repo, folder) if before is not None else []:
        (verdict.passed if passed else verdict.problems).append(detail)
    if verdict.problems:
        verdict.problems.append(
            "fix the above first: the record pins the code's digest, so the run is made again "
            "after any change to the code"
        )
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
        _replay(run.relative_to(repo), repo, code, verdict, say, progress, workers)
    return verdict


def _replay(
    rel: Path,
    repo: Path,
    code: Path,
    verdict: SubmissionVerdict,
    say: Log,
    progress: Progress | None,
    workers: int,
) -> None:
    """Replay every episode of one record, isolated, into the verdict."""
    say(f"replaying every episode of {rel}, each policy sandboxed, on {workers} worker(s)")
    advance = None if progress is None else (lambda done, total: progress(str(rel), done, total))
    try:
        # The record must replay with the code of this pull request: the folder is given, so the
        # path recorded on the contributor's machine does not matter (the manifest and the code
        # digest still must match).
        result = verify_run(
            repo / rel, sample=None, isolated=True, submission=code, progress=advance,
            workers=workers,
        )  # fmt: skip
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
    workers: int = 1,
    before: Before | None = None,
) -> PullRequestVerdict:
    """Check the pull request from ``base`` to ``HEAD`` in ``repo``: that the working tree is
    ``HEAD``, the pull request's scope, then its folder."""
    repo = repo.resolve()
    # A bundled baseline's name is reserved whether the checker's tree or the pull request's has it.
    scope = pull_request_scope(changes(base, repo), bundled_baselines(PACKAGE_ROOT, repo))
    verdict = PullRequestVerdict(uncommitted=tree_differences(repo, scope.folder))
    if verdict.uncommitted:
        return verdict
    verdict.refused = scope.refused
    if scope.folder is not None and not scope.refused:
        verdict.submission = check_changed(
            scope.folder, repo, dataset, log, progress, workers, before
        )
    return verdict


def summary(verdict: PullRequestVerdict) -> str:
    """A plain-text report for the CI log."""
    if verdict.uncommitted:
        lines = [f"NOT CHECKED the working tree differs from HEAD in {len(verdict.uncommitted)}"
                 " path(s), so the check would not judge what the pull request holds:"]  # fmt: skip
        lines.extend(f"  {line}" for line in verdict.uncommitted)
        lines.append(
            "commit what belongs to the method's folder and remove the rest (`git status`), "
            "then run the check again"
        )
        return "\n".join(lines)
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
