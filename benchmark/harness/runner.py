"""``mre-bench run``: a submission over a dataset's protocol, recorded so nothing is lost.

The run folder is written as episodes finish, always as a prefix of the canonical episode order
(results that finish early wait in memory for their turn), flushed and synced regularly. An
interrupted run therefore leaves a valid prefix, perhaps with one torn last line; running the
same command again drops the torn line and plays only what is missing, so a run in one piece and
a run in many give the same bytes.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from benchmark import PACKAGE_ROOT
from benchmark.api.protocol import PROTOCOL_VERSION
from benchmark.dataset import Dataset, DatasetError, load_dataset
from benchmark.harness.records import (
    EPISODES_FILE,
    TIMINGS_FILE,
    CompactTrajectory,
    DatasetInfo,
    EpisodeLine,
    Machine,
    Provenance,
    RecordError,
    RunOptions,
    Session,
    SubmissionInfo,
    code_digest,
    read_episodes,
    read_provenance,
    write_provenance,
)
from benchmark.harness.submission import MANIFEST_NAME, Submission, load_factory, load_submission
from benchmark.sim.episode import EpisodeResult, EpisodeSpec, ScheduleDriftError, run_episode
from benchmark.sim.metrics import episode_metrics
from benchmark.sim.schedule import EpisodeKey
from benchmark.sim.watchdog import DecisionTimer

SYNC_EVERY_S = 0.5
"""At most this much finished work is lost to a power cut (the file itself stays valid)."""


class RunError(Exception):
    """A run that cannot start or continue; the message says why and what to do."""


# ------------------------------------------------------------------------------ selecting


def select_keys(ds: Dataset, options: RunOptions) -> list[EpisodeKey]:
    """The episodes the options ask for, in the dataset's canonical order."""
    conditions = {ds.condition_index(c) for c in options.conditions}
    starts = {ds.start_index(s) for s in options.starts}
    keys = [
        k
        for k in ds.episode_keys(options.split)
        if k.condition in conditions
        and k.start in starts
        and k.replicate in options.replicates
        and k.map_index in options.maps
    ]
    return keys if options.limit is None else keys[: options.limit]


def default_options(ds: Dataset, split: str = "test", **changes: Any) -> RunOptions:
    """Every condition, start, replicate and map of a split, with ``changes`` applied."""
    base: dict[str, Any] = {
        "dataset": ds.id,
        "split": split,
        "conditions": [c.name for c in ds.conditions],
        "starts": list(ds.manifest.start_corners),
        "replicates": list(range(ds.manifest.replicates)),
        "maps": list(range(ds.split_size(split))),
    }
    base.update({k: v for k, v in changes.items() if v is not None})
    return RunOptions(**base)


def line_key(ds: Dataset, key: EpisodeKey) -> tuple[str, int, str, str, int]:
    return (
        key.split,
        key.map_index,
        ds.conditions[key.condition].name,
        ds.manifest.start_corners[key.start],
        key.replicate,
    )


# ------------------------------------------------------------------------------ one episode


def record_episode(ds: Dataset, key: EpisodeKey, result: EpisodeResult) -> EpisodeLine:
    split, map_index, condition, start, replicate = line_key(ds, key)
    traj = result.trajectory
    # Built from values this code made itself, so pydantic's validation is skipped here; every
    # reader validates the line in full (records.parse_line).
    return EpisodeLine.model_construct(
        split=split,
        map=map_index,
        condition=condition,
        start=start,
        replicate=replicate,
        error=result.error,
        metrics=episode_metrics(traj, ds.rules),
        trajectory=CompactTrajectory.model_construct(None, **traj.to_compact()),
        trajectory_sha256=traj.digest(),
        checksum="",
    )


Played = tuple[str, float, bool]
"""An episode's record line, wall seconds, and whether it failed."""


class EpisodePlayer:
    """Plays episodes of one submission on one dataset, as the options say (in-process or
    isolated); one per worker process, reused for every episode it is given."""

    def __init__(
        self, folder: Path, entry_point: str, dataset: str | Dataset, options: RunOptions
    ) -> None:
        self.ds = dataset if isinstance(dataset, Dataset) else load_dataset(dataset)
        self.options = options
        self.folder, self.entry_point = folder, entry_point
        self._isolated: Any = None
        self._factory: Any = None
        self._timer: DecisionTimer | None = None

    def play(self, key: EpisodeKey) -> Played:
        """The sealed record line of one episode, its wall time, and whether it failed."""
        spec = self.ds.episode(key)
        began = time.perf_counter()
        result = self._run(spec)
        wall = time.perf_counter() - began
        return record_episode(self.ds, key, result).to_line(), wall, result.error is not None

    def _run(self, spec: EpisodeSpec) -> EpisodeResult:
        if self.options.isolated:
            if self._isolated is None:
                from benchmark.harness.isolation import IsolatedRunner

                memory = None if self.options.memory_mb is None else self.options.memory_mb << 20
                self._isolated = IsolatedRunner(
                    self.folder, self.entry_point, self.options.decision_timeout, memory
                )
            return self._isolated.run(spec)
        if self._factory is None:
            self._factory = load_factory(self.folder, self.entry_point)
            self._timer = DecisionTimer(self.options.decision_timeout).__enter__()
        return run_episode(self._factory, spec, timer=self._timer)

    def close(self) -> None:
        if self._isolated is not None:
            self._isolated.close()
        if self._timer is not None:
            self._timer.__exit__(None, None, None)


_PLAYER: EpisodePlayer | None = None
_FORKED_DATASET: Dataset | None = None
"""The parent's loaded dataset, which forked workers inherit instead of parsing it again."""


def _die_with_parent(parent: int) -> None:
    """A worker whose run was killed (kill -9) must not linger, waiting for work forever."""
    import signal

    if sys.platform.startswith("linux"):
        import ctypes

        pr_set_pdeathsig = 1
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)
    else:
        import threading

        def watch() -> None:
            while os.getppid() == parent:
                time.sleep(1.0)
            os._exit(1)

        threading.Thread(target=watch, daemon=True).start()
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)


def _init_worker(
    folder: str, entry_point: str, dataset: str, options_json: str, parent: int
) -> None:
    import signal

    _die_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides how a Ctrl-C ends
    global _PLAYER
    inherited = _FORKED_DATASET
    source: str | Dataset = (
        inherited if inherited is not None and inherited.id == dataset else dataset
    )
    _PLAYER = EpisodePlayer(
        Path(folder), entry_point, source, RunOptions.model_validate_json(options_json)
    )


def _play_in_worker(key: EpisodeKey) -> Played:
    assert _PLAYER is not None
    return _PLAYER.play(key)


# ------------------------------------------------------------------------------ executors

Results = Iterator[tuple[int, Played]]
"""(index into the pending keys, what was played), in completion order."""


def _local(
    player_args: tuple[str, str, str, str], keys: list[EpisodeKey], workers: int, ds: Dataset
) -> Results:
    if workers == 1:
        folder, entry_point, _, options = player_args
        player = EpisodePlayer(
            Path(folder), entry_point, ds, RunOptions.model_validate_json(options)
        )
        try:
            for i, key in enumerate(keys):
                yield i, player.play(key)
        finally:
            player.close()
        return
    # fork: workers start with the parent's imports, compiled kernels and dataset, in
    # milliseconds (spawn, where fork is missing, loads them again).
    global _FORKED_DATASET
    _FORKED_DATASET = ds
    context = get_context("fork" if hasattr(os, "fork") else "spawn")
    pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker,
                               initargs=(*player_args, os.getpid()))  # fmt: skip
    try:
        # A bounded window of tasks in flight keeps the reorder buffer small.
        window = workers * 4
        pending: dict[Future, int] = {}
        next_index = 0
        while next_index < len(keys) or pending:
            while next_index < len(keys) and len(pending) < window:
                pending[pool.submit(_play_in_worker, keys[next_index])] = next_index
                next_index += 1
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield pending.pop(future), future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _ray(
    player_args: tuple[str, str, str, str],
    keys: list[EpisodeKey],
    workers: int,
    address: str | None,
) -> Results:
    try:
        import ray
    except ImportError:
        raise RunError("--executor ray needs Ray: pip install -e '.[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        actor = ray.remote(num_cpus=1)(_RayPlayer)
        actors = [actor.remote(*player_args) for _ in range(workers)]
        pending: dict[Any, int] = {}
        next_index = 0
        free = list(actors)
        busy: dict[Any, Any] = {}
        while next_index < len(keys) or pending:
            while free and next_index < len(keys):
                a = free.pop()
                ref = a.play.remote(keys[next_index])  # type: ignore[attr-defined]
                pending[ref], busy[ref] = next_index, a
                next_index += 1
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                free.append(busy.pop(ref))
                yield pending.pop(ref), tuple(ray.get(ref))
    finally:
        if started_here:
            ray.shutdown()


class _RayPlayer:
    """A Ray actor holding one :class:`EpisodePlayer`."""

    def __init__(self, folder: str, entry_point: str, dataset: str, options_json: str) -> None:
        self.player = EpisodePlayer(
            Path(folder), entry_point, dataset, RunOptions.model_validate_json(options_json)
        )

    def play(self, key: EpisodeKey) -> Played:
        return self.player.play(key)


# ------------------------------------------------------------------------------ provenance


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", *args], cwd=PACKAGE_ROOT, capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def _libraries() -> dict[str, str]:
    found = {}
    for name in ("mre-bench", "numpy", "numba", "pydantic", "typer", "ray", "torch"):
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return found


def new_session(executor: str, workers: int) -> Session:
    status = _git("status", "--porcelain")
    return Session(
        started=_now(),
        git_commit=_git("rev-parse", "HEAD"),
        git_dirty=None if status is None else bool(status),
        machine=Machine(
            platform=platform.platform(),
            processor=platform.processor() or platform.machine(),
            cpus=os.cpu_count() or 1,
            python=platform.python_version(),
        ),
        libraries=_libraries(),
        executor=executor,
        workers=workers,
    )


def make_provenance(sub: Submission, folder_arg: str, ds: Dataset, options: RunOptions,
                    n_episodes: int, session: Session) -> Provenance:  # fmt: skip
    return Provenance(
        package_version=metadata.version("mre-bench"),
        protocol_version=PROTOCOL_VERSION,
        submission=SubmissionInfo(
            name=sub.manifest.name,
            version=sub.manifest.version,
            folder=folder_arg,
            manifest=sub.manifest,
            code_sha256=code_digest(sub.root),
        ),
        dataset=DatasetInfo(
            id=ds.id, version=ds.manifest.version, manifest_sha256=ds.manifest_sha256()
        ),
        options=options,
        episodes=n_episodes,
        sessions=[session],
    )


def portable_path(folder: Path) -> str:
    """A folder inside the repository as a path relative to its root (the same on every
    clone); any other folder as an absolute path."""
    resolved = folder.resolve()
    try:
        return resolved.relative_to(PACKAGE_ROOT).as_posix()
    except ValueError:
        return resolved.as_posix()


def identity_differences(old: Provenance, new: Provenance) -> list[str]:
    a, b = old.identity(), new.identity()
    return [f"{k}: recorded {a[k]!r}, now {b[k]!r}" for k in a if a[k] != b[k]]


# ------------------------------------------------------------------------------ the run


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
    if executor not in ("local", "ray"):
        raise RunError(f"--executor must be local or ray, not {executor!r}")
    if executor == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise RunError("--executor ray needs Ray: pip install -e '.[ray]'") from None
    sub = load_submission(folder)
    sub.manifest.check_dataset(options.dataset, folder / MANIFEST_NAME)
    ds = load_dataset(options.dataset)
    ds.verify_files()  # a tampered dataset is refused before any episode runs
    keys = select_keys(ds, options)
    if not keys:
        raise RunError("the options select no episode")
    try:
        # Drift of the generator or of numpy shows in every schedule: one check refuses the run
        # before anything is written (each episode still checks its own as it is drawn).
        ds.episode(keys[0]).schedule()
    except ScheduleDriftError as exc:
        raise DatasetError(str(exc)) from None
    session = new_session(executor, workers)
    provenance = make_provenance(sub, portable_path(folder), ds, options, len(keys), session)

    done_keys: set[tuple] = set()
    if (out / "provenance.json").exists():
        old = read_provenance(out)
        differences = identity_differences(old, provenance)
        if differences:
            raise RunError(
                f"{out} holds a run with other options or code; use another --out, or delete "
                "the folder to start over. Differences:\n  " + "\n  ".join(differences)
            )
        recorded, valid_bytes = read_episodes(out, allow_torn_tail=True)
        wanted = {line_key(ds, k) for k in keys}
        for old_line in recorded:
            if old_line.key not in wanted:
                raise RecordError(
                    f"{out / EPISODES_FILE}: episode {old_line.key} is not in this run"
                )
        expected = [line_key(ds, k) for k in keys[: len(recorded)]]
        if [old_line.key for old_line in recorded] != expected:
            raise RecordError(f"{out / EPISODES_FILE}: episodes are out of the canonical order")
        _truncate(out / EPISODES_FILE, valid_bytes)
        _keep_lines(out / TIMINGS_FILE, len(recorded))
        done_keys = {old_line.key for old_line in recorded}
        failed = sum(old_line.error is not None for old_line in recorded)
        provenance = old.model_copy(update={"sessions": [*old.sessions, session]})
    else:
        out.mkdir(parents=True, exist_ok=True)
        failed = 0
    write_provenance(out, provenance)

    todo = [k for k in keys if line_key(ds, k) not in done_keys]
    already = len(keys) - len(todo)
    if on_start is not None:
        on_start(len(keys), already)
    player_args = (str(sub.root), sub.manifest.entry_point, options.dataset,
                   options.model_dump_json())  # fmt: skip
    if executor == "local":
        results = _local(player_args, todo, workers, ds)
    else:
        results = _ray(player_args, todo, workers, address)

    ran, interrupted = 0, False
    buffer: dict[int, Played] = {}
    next_to_write = 0
    last_sync = time.monotonic()
    with (out / EPISODES_FILE).open("ab") as episodes, (out / TIMINGS_FILE).open("a") as timings:
        try:
            for index, played in results:
                buffer[index] = played
                while next_to_write in buffer:
                    line, wall, broke = buffer.pop(next_to_write)
                    episodes.write(line.encode())
                    key = line_key(ds, todo[next_to_write])
                    timings.write(json.dumps({"episode": key, "wall_s": round(wall, 6)}) + "\n")
                    next_to_write += 1
                    ran += 1
                    failed += broke
                    if progress is not None:
                        progress(already + ran, len(keys), failed)
                if time.monotonic() - last_sync > SYNC_EVERY_S:
                    _sync(episodes, timings)
                    last_sync = time.monotonic()
        except KeyboardInterrupt:
            interrupted = True
        except ScheduleDriftError as exc:
            raise RunError(f"{exc}; the episodes recorded so far in {out} stay valid") from None
        finally:
            _sync(episodes, timings)
    final = provenance.sessions[-1].model_copy(
        update={"finished": _now(), "interrupted": interrupted, "episodes_run": ran}
    )
    sessions = [*provenance.sessions[:-1], final]
    write_provenance(out, provenance.model_copy(update={"sessions": sessions}))
    return RunSummary(out, len(keys), already, ran, failed, interrupted)


def _sync(*files: Any) -> None:
    for f in files:
        f.flush()
        os.fsync(f.fileno())


def _keep_lines(path: Path, n: int) -> None:
    """Keep the first ``n`` lines of a side file (timings of episodes that were redone go)."""
    if not path.exists():
        return
    lines = path.read_bytes().splitlines(keepends=True)
    kept = [line for line in lines[:n] if line.endswith(b"\n")]
    if len(kept) != len(lines):
        path.write_bytes(b"".join(kept))


def _truncate(path: Path, size: int) -> None:
    if path.exists() and path.stat().st_size != size:
        with path.open("r+b") as f:
            f.truncate(size)
            os.fsync(f.fileno())
