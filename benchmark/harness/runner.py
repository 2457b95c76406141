"""``mre-bench run``: a submission over a dataset's protocol, recorded so nothing is lost.

The run folder is written as episodes finish, always as a prefix of the canonical episode order
(results that finish early wait in memory for their turn), flushed and synced regularly. An
interrupted run therefore leaves a valid prefix, perhaps with one torn last line; running the
same command again drops the torn line and plays only what is missing, so a run in one piece and
a run in many give the same bytes.

The parts live beside it: ``run_plan`` (options and the episodes they select), ``episode_player``
(one episode into its record line), ``executors`` (in process, worker pool, Ray) and
``run_folder`` (provenance and resuming); their public names are re-exported here.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from benchmark.dataset import Dataset
from benchmark.harness.episode_player import EpisodePlayer, Played, record_episode
from benchmark.harness.executors import Results, check_executor, play_all
from benchmark.harness.records import EPISODES_FILE, TIMINGS_FILE, RunOptions, write_provenance
from benchmark.harness.run_folder import (
    OUTPUT_LOG,
    close_session,
    identity_differences,
    locked,
    make_provenance,
    new_session,
    open_record,
    portable_path,
    sync,
)
from benchmark.harness.run_plan import RunError, default_options, line_key, plan_run, select_keys
from benchmark.sim.episode import ScheduleDriftError
from benchmark.sim.schedule import EpisodeKey

__all__ = [
    "SYNC_EVERY_S",
    "EpisodePlayer",
    "Played",
    "ProgressHook",
    "RunError",
    "RunSummary",
    "default_options",
    "identity_differences",
    "line_key",
    "make_provenance",
    "new_session",
    "portable_path",
    "record_episode",
    "run_submission",
    "select_keys",
]

SYNC_EVERY_S = 0.5
"""At most this much finished work is lost to a power cut (the file itself stays valid)."""


@dataclass
class RunSummary:
    out: Path
    total: int
    already_done: int
    ran: int
    failed: int
    """Episodes recorded with an error (over the whole record, not only this session)."""
    interrupted: bool


ProgressHook = Callable[[int, int, int], None]
"""progress(done, total, failed), called after each episode is written."""


def run_submission(
    folder: Path,
    options: RunOptions,
    out: Path,
    workers: int = 1,
    executor: str = "local",
    address: str | None = None,
    progress: ProgressHook | None = None,
    on_start: Callable[[int, int], None] | None = None,
) -> RunSummary:
    """Run (or resume) a submission's episodes into ``out``; see the module docstring.

    Raises :class:`SubmissionError`, :class:`DatasetError`, :class:`RecordError` or
    :class:`RunError` before writing anything when the submission, the dataset or an existing
    record is wrong. ``on_start(total, already_done)`` is called once the plan is known.
    """
    check_executor(executor)
    sub, ds, keys = plan_run(folder, options)
    session = new_session(executor, workers)
    provenance = make_provenance(sub, portable_path(folder), ds, options, len(keys), session)
    with locked(out):
        provenance, done_keys, failed = open_record(out, ds, keys, provenance, session)
        todo = [k for k in keys if line_key(ds, k) not in done_keys]
        already = len(keys) - len(todo)
        if on_start is not None:
            on_start(len(keys), already)
        if not todo:  # a complete record stays exactly as it is
            return RunSummary(out, len(keys), already, 0, failed, False)
        write_provenance(out, provenance)
        player_args = (str(sub.root), sub.manifest.entry_point, options.dataset,
                       options.model_dump_json())  # fmt: skip
        results = play_all(executor, player_args, todo, workers, ds, address)
        ran, failed, interrupted = _record_in_order(
            out, ds, todo, results, already, len(keys), failed, progress
        )
        close_session(out, provenance, interrupted, ran)
    return RunSummary(out, len(keys), already, ran, failed, interrupted)


def _record_in_order(
    out: Path,
    ds: Dataset,
    todo: list[EpisodeKey],
    results: Results,
    already: int,
    total: int,
    failed: int,
    progress: ProgressHook | None,
) -> tuple[int, int, bool]:
    """Append results to the record in the order of ``todo``, holding early ones back; returns
    (episodes written, failed over the whole record, whether a Ctrl-C ended it)."""
    ran, interrupted = 0, False
    buffer: dict[int, Played] = {}
    next_to_write = 0
    last_sync = time.monotonic()
    with (out / EPISODES_FILE).open("ab") as episodes, (out / TIMINGS_FILE).open("a") as timings:
        try:
            for index, played in results:
                buffer[index] = played
                while next_to_write in buffer:
                    line, wall, cpu, broke, printed = buffer.pop(next_to_write)
                    key = line_key(ds, todo[next_to_write])
                    timing: dict = {"episode": key, "wall_s": round(wall, 6)}
                    if cpu is not None:
                        timing["cpu_s"] = round(cpu, 6)
                    # The timing reaches the OS before its episode, so a kill -9 can lose an
                    # episode (redone on resume) but never the timing of a recorded one.
                    timings.write(json.dumps(timing) + "\n")
                    timings.flush()
                    episodes.write(line.encode())
                    episodes.flush()
                    if printed:
                        with (out / OUTPUT_LOG).open("a", encoding="utf-8") as log:
                            log.write(printed)
                    next_to_write += 1
                    ran += 1
                    failed += broke
                    if progress is not None:
                        progress(already + ran, total, failed)
                if time.monotonic() - last_sync > SYNC_EVERY_S:
                    sync(episodes, timings)
                    last_sync = time.monotonic()
        except KeyboardInterrupt:
            interrupted = True
        except ScheduleDriftError as exc:
            raise RunError(f"{exc}; the episodes recorded so far in {out} stay valid") from None
        except OSError as exc:  # a full disk, a folder gone read-only: say so, keep the prefix
            raise RunError(
                f"{out}: writing the record failed ({exc.strerror or exc}); the episodes "
                "recorded so far stay valid, and the same command resumes"
            ) from None
        finally:
            failing = sys.exc_info()[1] is not None
            try:
                sync(episodes, timings)
            except OSError:
                if not failing:  # else the error already on its way says it better
                    raise
    return ran, failed, interrupted
