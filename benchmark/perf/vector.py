"""The batched env's agents through Stable-Baselines3's ``VecEnv`` against SuperSuit's
(``mre-bench perf``): team-steps per second of ``SB3VecEnv.step`` over K slots (the batched env's
compiled step, then SB3's packing: one info dict a row, the last observation of an ended row)
beside SuperSuit's ``concat_vec_envs_v1(pettingzoo_env_to_vec_env_v1(env), K,
base_class="stable_baselines3")``, which steps K ParallelEnvs one after the other, on the same
machine in the same run. A team-step is one step of one episode (N robots' rows).

Both play usar-v1 training draws, slot (copy) k seeded ``SEED + k``, ``flat`` observations (the
recipe's), with the same uniformly random moves drawn before the timed steps from one
generator; episodes are cut at :data:`CYCLES` so that every slot ends and is reset within the
timed steps, as in training. Needs the ``marl`` extra (SuperSuit, SB3).
"""

from __future__ import annotations

import statistics

import numpy as np

from benchmark.perf.batched import timed_steps
from benchmark.perf.simulator import Rate

DATASET = "usar-v1"
SEED = 20261224
SLOTS = 64
CYCLES = 100
"""Episode length: each slot ends once or more within the timed steps."""


def sb3_vector_rate(num_envs: int = SLOTS, steps: int = 150, repeats: int = 3) -> Rate:
    """Team-steps per second of ``steps`` steps of the SB3 adapter over ``num_envs`` slots; the
    median of ``repeats`` passes, after a short one that loads the compiled code."""
    from benchmark.envs.batched import BatchedExplorationEnv
    from benchmark.envs.batched_sb3 import SB3VecEnv
    from benchmark.envs.batched_vector import AgentVectorEnv

    batched = BatchedExplorationEnv(num_envs, DATASET, observation_format="flat", max_cycles=CYCLES)
    venv = SB3VecEnv(AgentVectorEnv(batched))
    actions = _moves(steps, venv.num_envs)
    venv.seed(SEED)
    venv.reset()
    timed_steps(venv, actions[:10])
    times = []
    for _ in range(repeats):
        venv.seed(SEED)
        venv.reset()
        times.append(timed_steps(venv, actions))
    label = f"SB3VecEnv(AgentVectorEnv(BatchedExplorationEnv)).step, K={num_envs}, flat"
    return Rate(label, num_envs, steps * num_envs, statistics.median(times))


def supersuit_rate(num_envs: int = SLOTS, steps: int = 150, repeats: int = 3) -> Rate:
    """The same for SuperSuit's SB3 vector env of ``num_envs`` ParallelEnvs."""
    import supersuit as ss

    from benchmark.envs.exploration import ExplorationEnv

    env = ExplorationEnv(DATASET, observation_format="flat", max_cycles=CYCLES)
    vec = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(env), num_envs, num_cpus=0, base_class="stable_baselines3"
    )
    actions = _moves(steps, vec.num_envs)
    vec.venv.reset(seed=SEED)  # SuperSuit's SB3 wrapper passes no seed on
    timed_steps(vec, actions[:10])
    times = []
    for _ in range(repeats):
        vec.venv.reset(seed=SEED)
        times.append(timed_steps(vec, actions))
    label = f"SuperSuit concat_vec_envs_v1 of {num_envs} ExplorationEnvs (SB3), flat"
    return Rate(label, num_envs, steps * num_envs, statistics.median(times))


def vector_rates(quick: bool = False) -> list[Rate]:
    """The SB3 adapter and SuperSuit's at :data:`SLOTS` slots, 150 steps (every slot ends once),
    medians of 3 passes; with ``quick``, one pass of 40 steps (no ends)."""
    steps, repeats = (40, 1) if quick else (150, 3)
    return [sb3_vector_rate(SLOTS, steps, repeats), supersuit_rate(SLOTS, steps, repeats)]


def _moves(steps: int, rows: int) -> np.ndarray:
    from benchmark.api.protocol import MOVES

    return np.random.default_rng(SEED).integers(0, len(MOVES), size=(steps, rows))
