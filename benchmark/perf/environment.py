"""The PettingZoo environment's speed against the simulator it wraps (``mre-bench perf``).

Both play the same episodes (usar-v1 training draws) with the same uniformly random moves, in
this process, episode by episode in turn so that both see the same machine: the environment
through ``step()`` (checking actions, observations, rewards, infos), the simulator as
``World.play`` with one ``World.observe`` per robot and step, the least any loop over it pays.
Only the steps are timed (not the resets).
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from benchmark.api.policy import Action
from benchmark.api.protocol import MOVES
from benchmark.envs.exploration import ExplorationEnv
from benchmark.perf.simulator import Rate
from benchmark.sim.world import World

DATASET = "usar-v1"
EPISODES = 12
"""Training draws of seeds 0 .. 11: random moves never finish a map, so 3,600 team-steps."""
SEED = 20261216


def env_rates(quick: bool = False, repeats: int = 3) -> tuple[Rate, Rate]:
    """Team-steps per second of the environment and of the bare simulator on the same episodes
    and moves (a quarter of them with ``quick``, timed once); each the median of ``repeats``."""
    env = ExplorationEnv(DATASET)
    n, t_max = len(env.possible_agents), env.ds.rules.t_max
    seeds = range(EPISODES // 4 if quick else EPISODES)
    rng = np.random.default_rng(SEED)
    moves = [rng.integers(0, len(MOVES), size=(t_max, n)).tolist() for _ in seeds]
    _time_env(env, 0, moves[0])  # loads the compiled code
    env_times, sim_times = [], []
    steps = 0
    for _ in range(1 if quick else repeats):
        env_s = sim_s = 0.0
        steps = 0
        for seed, episode in zip(seeds, moves, strict=True):
            seconds, played = _time_env(env, seed, episode)
            env_s += seconds
            sim_s += _time_world(env, episode[:played])
            steps += played
        env_times.append(env_s)
        sim_times.append(sim_s)
    env_median, sim_median = statistics.median(env_times), statistics.median(sim_times)
    return (
        Rate("ExplorationEnv.step, random moves", len(seeds), steps, env_median),
        Rate("World.play + observe, same moves", len(seeds), steps, sim_median),
    )


def _time_env(env: ExplorationEnv, seed: int, moves: list[list[int]]) -> tuple[float, int]:
    """Seconds of the steps of episode ``seed`` played with ``moves``, and how many."""
    env.reset(seed=seed)
    agents = env.possible_agents
    start = time.perf_counter()
    played = 0
    while env.agents:
        env.step(dict(zip(agents, moves[played], strict=True)))
        played += 1
    return time.perf_counter() - start, played


def _time_world(env: ExplorationEnv, moves: list[list[int]]) -> float:
    """Seconds of the same episode's steps on a bare world (the env's last episode)."""
    spec = env.spec
    assert spec is not None
    world = World(spec.grid, spec.starts, spec.rules, spec.schedule(), spec.sight)
    actions = [Action(m) for m in range(len(MOVES))]
    robots = range(spec.rules.n_robots)
    silent = [None] * spec.rules.n_robots
    start = time.perf_counter()
    for row in moves:
        for robot in robots:
            world.observe(robot)
        world.play([actions[m] for m in row], silent)
    return time.perf_counter() - start


FORMAT_EPISODES = 4
"""Training draws of seeds 0 .. 3 per format (docs/env.md's table)."""


def format_rates(quick: bool = False, repeats: int = 3) -> list[Rate]:
    """Team-steps per second of ``step()`` in every observation and action format, with random
    actions: uniform moves, or a uniform choice among the open sectors of each robot's
    ``action_mask``, drawn from one generator outside the timed steps. The same seeds for every
    format; each the median of ``repeats`` passes (one with ``quick``, over one episode)."""
    from benchmark.envs.arrays import FORMATS
    from benchmark.envs.exploration import ACTION_FORMATS

    seeds = range(1 if quick else FORMAT_EPISODES)
    rates = []
    for action_format in ACTION_FORMATS:
        for observation_format in FORMATS:
            env = ExplorationEnv(DATASET, observation_format=observation_format,
                                 action_format=action_format)  # fmt: skip
            _time_random(env, 0, np.random.default_rng(SEED))  # loads the compiled code
            times, steps = [], 0
            for _ in range(1 if quick else repeats):
                rng = np.random.default_rng(SEED)
                timed = [_time_random(env, seed, rng) for seed in seeds]
                times.append(sum(t for t, _ in timed))
                steps = sum(s for _, s in timed)
            label = f"ExplorationEnv.step, {observation_format} + {action_format}"
            rates.append(Rate(label, len(seeds), steps, statistics.median(times)))
    return rates


def _time_random(env: ExplorationEnv, seed: int, rng: np.random.Generator) -> tuple[float, int]:
    """Seconds of the steps of episode ``seed`` under random actions, and how many."""
    observations, _ = env.reset(seed=seed)
    agents = env.possible_agents
    directions = env.action_format == "directions"
    seconds, played = 0.0, 0
    while env.agents:
        if directions:
            masks = [observations[a]["action_mask"] for a in agents]
            actions = {a: int(rng.choice(np.flatnonzero(m))) if m.any() else 0
                       for a, m in zip(agents, masks, strict=True)}  # fmt: skip
        else:
            actions = dict(zip(agents, rng.integers(0, len(MOVES), size=len(agents)).tolist(),
                               strict=True))  # fmt: skip
        start = time.perf_counter()
        observations, *_ = env.step(actions)
        seconds += time.perf_counter() - start
        played += 1
    return seconds, played
