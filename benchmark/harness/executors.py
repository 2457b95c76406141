"""The executors that play a run's pending episodes: in this process, in a pool of forked worker
processes, or on Ray actors; each yields results in completion order."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from benchmark.dataset import Dataset
from benchmark.harness.episode_player import EpisodePlayer, Played
from benchmark.harness.records import RunOptions
from benchmark.harness.run_plan import RunError
from benchmark.sim.schedule import EpisodeKey

EXECUTORS = ("local", "ray")

PlayerArgs = tuple[str, str, str, str]
"""What builds an :class:`EpisodePlayer` anywhere: folder, entry point, dataset id, options
as JSON."""

Results = Iterator[tuple[int, Played]]
"""(index into the pending keys, what was played), in completion order."""


def check_executor(executor: str) -> None:
    """Refuse an unknown executor, or Ray where it is not installed, before anything runs."""
    if executor not in EXECUTORS:
        raise RunError(f"--executor must be local or ray, not {executor!r}")
    if executor == "ray":
        _import_ray()


def play_all(
    executor: str,
    player_args: PlayerArgs,
    keys: list[EpisodeKey],
    workers: int,
    ds: Dataset,
    address: str | None,
) -> Results:
    """Play ``keys`` on the named executor (``ds`` is the loaded dataset, ``address`` Ray's)."""
    if executor == "local":
        return _local(player_args, keys, workers, ds)
    return _ray(player_args, keys, workers, address)


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise RunError("--executor ray needs Ray: pip install -e '.[ray]'") from None
    return ray


# ------------------------------------------------------------------------------ worker processes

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


def load_kernels(ds: Dataset, key: EpisodeKey) -> None:
    """Load numba's compiled kernels (the simulator's and the planning helpers policies call)
    in this process, so that forked workers inherit them: loaded once before the fork instead of
    once in every worker's first episode. Runs no policy code: the robots of ``key``'s world
    ask to stay where they are for one step.
    """
    from benchmark.api import planning, sectors
    from benchmark.api.policy import Action
    from benchmark.sim.episode import make_world

    try:
        spec = ds.episode(key)
        world = make_world(spec)
        world.play([Action.to(cell) for cell in spec.starts], [None] * len(spec.starts))
        local_map, cell = world.observe(0).local_map, spec.starts[0]
    except Exception:  # whatever it is, the episode itself reports it, as before
        return
    planning.nearest_frontier(local_map, cell)
    planning.path_distances(local_map, cell)
    planning.information_gain(local_map, [cell])
    planning.is_frontier(local_map, cell)
    sectors.sector_targets(local_map, cell)


# ------------------------------------------------------------------------------ executors


def _local(player_args: PlayerArgs, keys: list[EpisodeKey], workers: int, ds: Dataset) -> Results:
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
    forking = hasattr(os, "fork")
    if forking:
        load_kernels(ds, keys[0])
    context = get_context("fork" if forking else "spawn")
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
    player_args: PlayerArgs,
    keys: list[EpisodeKey],
    workers: int,
    address: str | None,
) -> Results:
    ray = _import_ray()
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
                ref = a.play.remote(keys[next_index])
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
