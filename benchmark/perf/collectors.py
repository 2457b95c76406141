"""Team-steps per second through TorchRL's ``SyncDataCollector`` (``mre-bench perf``): what a
TorchRL or BenchMARL learner collects per second before it learns anything.

Each environment is collected by the same collector with its own random policy (uniform over
the action spec: moves, or directions, a masked one going where the environment sends it), in
flat observations on usar-v1 training draws: (a) one ``ExplorationEnv`` in TorchRL's
``PettingZooWrapper`` (the BenchMARL task's ``pettingzoo`` backend), (b) the batched env's
TorchRL ``EnvBase`` with K slots (:mod:`benchmark.envs.batched_torchrl`) in each of
:data:`SETTINGS`: the collector's defaults (as BenchMARL builds it), :data:`FAST`, and that
without ``state`` (half the bytes), and, where VMAS is installed, (c) VMAS's
``simple_spread`` (3 agents) batched in the same number of CPU environments, for scale. A frame
is one team-step (one step of one episode) in all of them. Torch runs on one intra-op thread
throughout (:func:`torch_threads`): its default, one a core, ran these collectors up to 12
times slower on a busy 2-core machine (``docs/env.md``). The first batch loads compiled code
and is not timed; the rate is the median of ``repeats`` passes over ``batches`` batches. The
machine's other load counts: compare rates of one run.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import partial
from typing import Any

from benchmark.perf.simulator import Rate

DATASET = "usar-v1"
SEED = 20261223
SLOTS = (64, 256)
FAST = {"return_same_td": True}
"""The collector's one setting that speeds the batched env up (2 to 3 times with moves, up to
2.4 times with directions, here): it yields its own buffer instead of a fresh copy of it, whose
hundreds of megabytes the system hands out page by page at every batch. For a learner that is
done with a batch (extended a replay buffer, computed its advantages) before it asks for the
next one."""

SETTINGS: tuple[tuple[str, dict[str, Any], bool], ...] = (
    ("defaults", {}, True),
    ("return_same_td", FAST, True),
    ("return_same_td, return_state=False", FAST, False),
)
"""The batched env's rows: the collector's keywords and the env's ``return_state``."""


@contextmanager
def torch_threads(threads: int | None) -> Iterator[None]:
    """Torch's intra-op threads set to ``threads`` inside the block (``None``: as they are)."""
    import torch

    before = torch.get_num_threads()
    if threads is not None:
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"threads must be a positive number of threads, got {threads!r}")
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def collector_rate(
    label: str, make_env: Callable[[], Any], frames_per_batch: int, batches: int = 3,
    repeats: int = 1, **collector_kwargs: Any,
) -> Rate:  # fmt: skip
    """Team-steps per second of ``batches`` batches of ``frames_per_batch`` frames collected
    from ``make_env()`` with the collector's random policy (``collector_kwargs``: the
    collector's other settings); the median of ``repeats`` passes (episodes: the episode ends
    collected in one pass)."""
    from torchrl.collectors import SyncDataCollector

    env = make_env()
    total = frames_per_batch * (1 + batches * repeats)
    collector = SyncDataCollector(
        env, None, frames_per_batch=frames_per_batch, total_frames=total, **collector_kwargs
    )
    batches_out = iter(collector)
    next(batches_out)  # loads the compiled code
    times, ended = [], 0
    try:
        for _ in range(repeats):
            ended, start = 0, time.perf_counter()
            for _ in range(batches):
                ended += int(next(batches_out)["next", "done"].sum())
            times.append(time.perf_counter() - start)
    finally:
        collector.shutdown()
    return Rate(label, ended, frames_per_batch * batches, statistics.median(times))


def _wrapped(action_format: str) -> Any:
    from torchrl.envs import PettingZooWrapper

    from benchmark.envs.exploration import ExplorationEnv

    env = ExplorationEnv(DATASET, observation_format="flat", action_format=action_format)
    return PettingZooWrapper(env, categorical_actions=True, return_state=True, seed=SEED)


def _batched(num_envs: int, action_format: str, return_state: bool = True) -> Any:
    from benchmark.envs.batched_torchrl import make_env

    return make_env(num_envs, seed=SEED, return_state=return_state, dataset=DATASET,
                    observation_format="flat", action_format=action_format)  # fmt: skip


def _vmas(num_envs: int) -> Any:
    from torchrl.envs.libs.vmas import VmasEnv

    return VmasEnv("simple_spread", num_envs=num_envs, n_agents=3, continuous_actions=False,
                   categorical_actions=True, device="cpu", seed=SEED)  # fmt: skip


def vmas_installed() -> bool:
    try:
        import vmas  # noqa: F401
    except ImportError:
        return False
    return True


def collector_rates(quick: bool = False, threads: int | None = 1) -> list[Rate]:
    """(a) the wrapped ParallelEnv, (b) the batched EnvBase at each of :data:`SLOTS` (the first
    only with ``quick``) in each of :data:`SETTINGS`, moves and
    directions, with the batched env's own ``step()`` beside it
    (:func:`benchmark.perf.batched.batched_rate`, as many steps), and (c) VMAS at the same K,
    if installed; torch on ``threads`` intra-op threads (``None``: as it is). 400 steps a slot
    cross one episode end (t_max 300), so resets are counted."""
    from benchmark.perf.batched import batched_rate

    slots = SLOTS[:1] if quick else SLOTS
    steps, batches = (20, 1) if quick else (100, 4)
    rates = []
    with torch_threads(threads):
        for action_format in ("moves", "directions"):
            rates.append(collector_rate(
                f"PettingZooWrapper(ExplorationEnv), flat + {action_format}",
                partial(_wrapped, action_format), steps, batches,
            ))  # fmt: skip
            for k in slots:
                for settings, kwargs, state in SETTINGS:
                    rates.append(collector_rate(
                        f"BatchedTorchRLEnv, K={k}, flat + {action_format}, {settings}",
                        partial(_batched, k, action_format, state), k * steps, batches, **kwargs,
                    ))  # fmt: skip
                rates.append(batched_rate(k, action_format, steps=steps * batches, repeats=1))
        if vmas_installed():
            for k in slots:
                rates.append(collector_rate(
                    f"VMAS simple_spread (3 agents), K={k}, CPU", partial(_vmas, k), k * steps,
                    batches,
                ))  # fmt: skip
    return rates
