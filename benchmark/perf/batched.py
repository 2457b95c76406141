"""The batched environment's speed (``mre-bench perf --env``): team-steps per second of
:meth:`BatchedExplorationEnv.step` with K slots, every part of a step included (actions checked,
the compiled step on every thread, rewards, observations, infos, resets of the slots that
ended), beside the ParallelEnv's ``step()`` on the same machine in the same run.

Random actions are drawn before the timed steps from one generator: uniform moves, or uniform
directions (a masked one goes where the environment's rule sends it). Usar-v1 training draws;
the numbers are medians of passes, after one pass that loads the compiled code.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from benchmark.perf.simulator import Rate

DATASET = "usar-v1"
SEED = 20261223
SLOTS = (64, 256)


def batched_rate(
    num_envs: int,
    action_format: str = "moves",
    observation_format: str = "flat",
    steps: int = 300,
    repeats: int = 3,
    threads: int = 1,
) -> Rate:
    """Team-steps per second of ``steps`` batched steps of ``num_envs`` slots on ``threads``
    threads (fewer if the machine has fewer cores); the median of ``repeats`` passes."""
    from benchmark.api.protocol import MOVES
    from benchmark.api.sectors import N_DIRECTIONS
    from benchmark.envs.batched import BatchedExplorationEnv, max_threads

    threads = min(threads, max_threads())
    env = BatchedExplorationEnv(num_envs, DATASET, observation_format=observation_format,
                                action_format=action_format, threads=threads)  # fmt: skip
    size = N_DIRECTIONS if action_format == "directions" else len(MOVES)
    rng = np.random.default_rng(SEED)
    actions = rng.integers(0, size, size=(steps, num_envs, env.n_robots))
    env.reset(seed=SEED)
    timed_steps(env, actions[: min(steps, 20)])  # loads the compiled code
    times = []
    for _ in range(repeats):
        env.reset(seed=SEED)
        times.append(timed_steps(env, actions))
    label = (f"BatchedExplorationEnv.step, K={num_envs}, {observation_format} + {action_format}, "
             f"{threads} thread{'s' if threads > 1 else ''}")  # fmt: skip
    return Rate(label, num_envs, steps * num_envs, statistics.median(times))


def timed_steps(env: object, actions: np.ndarray) -> float:
    """Seconds of ``env.step(row)`` for every row of ``actions``, in order."""
    step = env.step  # type: ignore[attr-defined]
    start = time.perf_counter()
    for row in actions:
        step(row)
    return time.perf_counter() - start


def processes_rate(
    processes: int, num_envs: int, action_format: str = "moves", steps: int = 300
) -> Rate:
    """Team-steps per second of ``processes`` processes stepping a batched env of ``num_envs``
    slots each, on one thread each, all at once: the machine's cores used without numba's
    threads (whose every step waits for the slowest). Each process times one pass after its
    warm-up, started together at a barrier; the rate is all their team-steps over the longest
    pass."""
    import multiprocessing

    context = multiprocessing.get_context("spawn")  # no numba or torch state inherited
    barrier = context.Manager().Barrier(processes)
    with context.Pool(processes) as pool:
        seconds = pool.starmap(
            _one_pass, [(num_envs, action_format, steps, barrier, i) for i in range(processes)]
        )
    label = (f"BatchedExplorationEnv.step, {processes} processes x K={num_envs}, flat + "
             f"{action_format}, 1 thread each")  # fmt: skip
    return Rate(label, processes * num_envs, processes * num_envs * steps, max(seconds))


def _one_pass(num_envs: int, action_format: str, steps: int, barrier: object, i: int) -> float:
    from benchmark.api.protocol import MOVES
    from benchmark.api.sectors import N_DIRECTIONS
    from benchmark.envs.batched import BatchedExplorationEnv

    env = BatchedExplorationEnv(num_envs, DATASET, observation_format="flat",
                                action_format=action_format)  # fmt: skip
    size = N_DIRECTIONS if action_format == "directions" else len(MOVES)
    actions = np.random.default_rng(SEED + i).integers(0, size, (steps, num_envs, env.n_robots))
    env.reset(seed=SEED + i * num_envs)
    timed_steps(env, actions[:20])  # loads the compiled code
    env.reset(seed=SEED + i * num_envs)
    barrier.wait()  # type: ignore[attr-defined]
    return timed_steps(env, actions)


def batched_rates(quick: bool = False) -> list[Rate]:
    """The batched env with moves and directions at each of :data:`SLOTS`, on one thread and on
    two, and as two processes of half the slots (the first K only, one short pass, with
    ``quick``)."""
    slots = SLOTS[:1] if quick else SLOTS
    steps, repeats = (60, 1) if quick else (300, 3)
    rates = []
    for action_format in ("moves", "directions"):
        for k in slots:
            for threads in (1, 2):
                rates.append(batched_rate(k, action_format, steps=steps, repeats=repeats,
                                          threads=threads))  # fmt: skip
            rates.append(processes_rate(2, k // 2, action_format, steps))
    return rates
