"""Running methods on a held-out round: which methods, where their records go, in what sandbox.

Every method with a public test record of the track under ``submissions/`` runs the round's
full protocol, from the submission folder its public record names, into
``<records>/<name>/runs/<round>-test`` (outside the repository, like the round's maps). A
contributed method always runs sandboxed (``isolated``); a bundled baseline may run in process.

:func:`run_bounded` runs one method in a child process of its own process group, under a
wall-clock budget: past it the child is asked to stop (``SIGINT``: the record is closed as
interrupted) and, :data:`STOP_GRACE_S` later, the whole group is killed. Whatever the method
does, the caller gets a :class:`MethodOutcome` (its record is kept and a rerun resumes it), so
one method's failure never stops a loop over the others; only a Ctrl-C of the caller does.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time
from dataclasses import dataclass
from multiprocessing import get_context
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

from benchmark import PACKAGE_ROOT
from benchmark.dataset import Dataset
from benchmark.dataset.store import ENV_EXTRA
from benchmark.harness.records import PROVENANCE_FILE, RecordError, RunOptions, read_provenance
from benchmark.harness.run_plan import default_options
from benchmark.harness.runner import RunSummary, run_submission
from benchmark.harness.submission import read_manifest
from benchmark.harness.verify import resolve_submission

BASELINES = PACKAGE_ROOT / "baselines"


def use_dataset_root(folder: Path) -> None:
    """Make the datasets in ``folder`` loadable by id, here and in every worker started later
    (they inherit the environment): ``$MRE_BENCH_EXTRA_DATASETS`` gains ``folder``."""
    roots = [p for p in os.environ.get(ENV_EXTRA, "").split(os.pathsep) if p]
    resolved = str(folder.expanduser().resolve())
    if resolved not in roots:
        os.environ[ENV_EXTRA] = os.pathsep.join([*roots, resolved])


def is_bundled(folder: Path) -> bool:
    """Whether ``folder`` is one of the baselines this repository ships (trusted code)."""
    return folder.resolve().parent == BASELINES.resolve()


def public_methods(track: str, submissions: Path) -> list[Path]:
    """The submission folder of every method with a public test record of ``track``."""
    folders: dict[str, Path] = {}
    for path in sorted(submissions.glob(f"*/runs/{track}-test/{PROVENANCE_FILE}")):
        try:
            provenance = read_provenance(path.parent)
        except (RecordError, ValueError) as exc:
            raise RecordError(f"{path}: {exc}") from None
        folders.setdefault(provenance.submission.name, resolve_submission(provenance, None))
    return [folders[name] for name in sorted(folders)]


def record_of(folder: Path, ds: Dataset, records: Path) -> tuple[str, Path]:
    """The method's name (its manifest's) and the folder its record of round ``ds`` goes to."""
    name = read_manifest(folder).name
    return name, records / name / "runs" / f"{ds.id}-test"


def run_heldout(
    folder: Path, ds: Dataset, records: Path, isolated: bool, workers: int = 1
) -> RunSummary:
    """Run one method over the round's full test protocol; a contributed one always isolated."""
    _, out = record_of(folder, ds, records)
    return run_submission(folder, _options(folder, ds, isolated), out, workers=workers)


def _options(folder: Path, ds: Dataset, isolated: bool) -> RunOptions:
    return default_options(ds, "test", isolated=isolated or not is_bundled(folder))


# ------------------------------------------------------------------------ bounded in time

EPISODE_BUDGET_S = 30.0
"""Default wall-clock seconds a method may spend per episode of the round, over its workers
(:func:`default_budget`). The bundled methods take 0.01-0.3 s an episode in process, a sandboxed
one a few seconds more; a method that needs more than this is stopped and reported."""
STOP_GRACE_S = 10.0
"""Seconds a method asked to stop (over budget, or a Ctrl-C) has to close its record before its
process group is killed."""
_MESSAGE_CHARS = 1000
"""A failure's text is cut to this: every message from the child fits one atomic pipe write."""


def default_budget(episodes: int, workers: int) -> float:
    """The default budget of one method: :data:`EPISODE_BUDGET_S` per episode, over its workers."""
    return EPISODE_BUDGET_S * episodes / max(1, workers)


@dataclass(frozen=True)
class MethodOutcome:
    """What became of one method's held-out run."""

    folder: Path
    name: str
    """The submission's name, or its folder's when its manifest could not be read."""
    record: Path | None
    """Where its record is (complete or partial); None when it failed before naming one."""
    summary: RunSummary | None
    """The run's summary when the run returned (also when it was stopped and closed its record)."""
    failure: str | None
    """What went wrong, one line; None when the run completed."""
    cause: str
    """A short label: ``ok``, ``over budget``, an exception's type, ``killed by signal 9``."""
    elapsed_s: float

    @property
    def ok(self) -> bool:
        return self.failure is None


def run_bounded(
    folder: Path, ds: Dataset, records: Path, isolated: bool, workers: int, budget_s: float
) -> MethodOutcome:
    """Run one method as :func:`run_heldout` does, in a child process stopped after
    ``budget_s`` seconds; any failure of the method is returned, never raised. A
    ``KeyboardInterrupt`` of this process stops the child (its record closed as interrupted)
    and is raised again."""
    started = time.monotonic()
    if not hasattr(os, "fork"):
        return _run_here(folder, ds, records, isolated, workers, budget_s, started)
    context = get_context("fork")
    receiver, sender = context.Pipe(duplex=False)
    child = context.Process(target=_child, args=(sender, folder, ds, records, isolated, workers),
                            name=f"heldout {folder.name}")  # fmt: skip
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    news: dict[str, Any] = {}
    finished = False
    try:
        child.start()
        sender.close()
        assert child.pid is not None
        with contextlib.suppress(OSError):  # the child does it too; whichever comes first
            os.setpgid(child.pid, child.pid)
        finished = _listen(receiver, child.sentinel, started + budget_s, news)
        if not finished:
            _stop(child.pid, receiver, child.sentinel, news)
    except KeyboardInterrupt:
        if child.pid is not None:
            _stop(child.pid, receiver, child.sentinel, news)
        raise
    finally:
        if child.pid is not None:
            # Waiting on the sentinel does not reap the child, so its pid (the group's id) stays
            # its own until the group is killed.
            wait([child.sentinel], STOP_GRACE_S if finished else 0)
            _kill_group(child.pid)
            child.join()
        sender.close()
        receiver.close()
    elapsed = time.monotonic() - started
    name, record = news.get("record", (folder.name, None))
    summary = news.get("done")
    if not finished:
        failure = f"over its budget of {budget_s:g} s: stopped"
        if summary is not None:
            failure += f" after {summary.already_done + summary.ran} of {summary.total} episodes"
        return MethodOutcome(folder, name, record, summary, failure, "over budget", elapsed)
    if "failed" in news:
        cause, failure = news["failed"]
        return MethodOutcome(folder, name, record, summary, failure, cause, elapsed)
    if summary is None:
        code = child.exitcode or 0
        cause = f"killed by signal {-code}" if code < 0 else f"exit code {code}"
        failure = f"its run process ended without a result ({cause})"
        return MethodOutcome(folder, name, record, None, failure, cause, elapsed)
    return _finished(folder, name, record, summary, elapsed)


def _finished(
    folder: Path, name: str, record: Path | None, summary: RunSummary, elapsed: float
) -> MethodOutcome:
    if summary.interrupted:
        failure = (
            f"interrupted after {summary.already_done + summary.ran} of {summary.total} episodes"
        )
        return MethodOutcome(folder, name, record, summary, failure, "interrupted", elapsed)
    return MethodOutcome(folder, name, record, summary, None, "ok", elapsed)


def _child(
    sender: Connection, folder: Path, ds: Dataset, records: Path, isolated: bool, workers: int
) -> None:
    """The method's run, in the child: tells the parent its record, then its summary or failure."""
    with contextlib.suppress(OSError):
        os.setpgid(0, 0)  # a group of its own: a terminal's Ctrl-C reaches the parent only
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        try:
            name, out = record_of(folder, ds, records)
            sender.send(("record", (name, out)))
            options = _options(folder, ds, isolated)
            sender.send(("done", run_submission(folder, options, out, workers=workers)))
        except BaseException as exc:  # every failure is the method's, reported
            sender.send(("failed", describe(exc)))
    except BaseException:  # the parent is gone: nobody is left to tell
        os._exit(1)


def describe(exc: BaseException) -> tuple[str, str]:
    """(the exception's type, one printable line of at most :data:`_MESSAGE_CHARS` saying it)."""
    cause = type(exc).__name__
    try:
        text = f"{cause}: {exc}" if str(exc) else cause
    except BaseException:  # a MemoryError, or a hostile __str__
        text = cause
    text = "".join(c if c.isprintable() else ascii(c)[1:-1] for c in text)
    if len(text) > _MESSAGE_CHARS:
        text = text[: _MESSAGE_CHARS - 3] + "..."
    return cause, text


def _listen(receiver: Connection, sentinel: int, deadline: float, news: dict[str, Any]) -> bool:
    """Collect the child's messages into ``news`` until it has reported its end or exited
    (True), or ``deadline`` has passed (False)."""
    waiting: list[Any] = [receiver, sentinel]
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return False
        ready = wait(waiting, remaining)
        if receiver in ready:
            try:
                kind, value = receiver.recv()
            except (EOFError, OSError):
                waiting.remove(receiver)
                continue
            news[kind] = value
            if kind in ("done", "failed"):
                return True
        elif sentinel in ready:
            while receiver in waiting and receiver.poll(0):
                try:
                    kind, value = receiver.recv()
                except (EOFError, OSError):
                    break
                news[kind] = value
            return True


def _stop(pid: int, receiver: Connection, sentinel: int, news: dict[str, Any]) -> None:
    """Ask the child to stop (``SIGINT``: it closes its record) and give it :data:`STOP_GRACE_S`."""
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGINT)
    _listen(receiver, sentinel, time.monotonic() + STOP_GRACE_S, news)


def _kill_group(pid: int) -> None:
    """Kill the child and whatever it started in its group (its workers; its sandboxes die with
    their parents)."""
    for kill in (os.killpg, os.kill):
        with contextlib.suppress(ProcessLookupError, PermissionError):
            kill(pid, signal.SIGKILL)


class _OverBudget(Exception):
    pass


def _run_here(
    folder: Path,
    ds: Dataset,
    records: Path,
    isolated: bool,
    workers: int,
    budget_s: float,
    started: float,
) -> MethodOutcome:
    """Where there is no fork: the run in this process, stopped after the first episode that
    ends past the budget (one episode is bounded by the run's timeouts)."""
    name, record = folder.name, None

    def check(done: int, total: int, failed: int) -> None:
        if time.monotonic() - started > budget_s:
            raise _OverBudget(
                f"over its budget of {budget_s:g} s: stopped after {done} of {total} episodes"
            )

    try:
        name, record = record_of(folder, ds, records)
        options = _options(folder, ds, isolated)
        summary = run_submission(folder, options, record, workers=workers, progress=check)
    except _OverBudget as exc:
        elapsed = time.monotonic() - started
        return MethodOutcome(folder, name, record, None, str(exc), "over budget", elapsed)
    except Exception as exc:  # every failure is the method's, reported
        cause, failure = describe(exc)
        return MethodOutcome(folder, name, record, None, failure, cause, time.monotonic() - started)
    if summary.interrupted:  # the run caught a Ctrl-C of this process: it stops the loop too
        raise KeyboardInterrupt
    return _finished(folder, name, record, summary, time.monotonic() - started)
