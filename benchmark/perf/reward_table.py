"""The return per robot of three fixed policies under every named reward (``mre-bench env
rewards``; the table in ``docs/env.md``), to show which rewards make exploring pay.

The policies play through :class:`~benchmark.envs.exploration.ExplorationEnv`: ``stay``
(action 0 for everyone), ``random`` (uniform moves from the generator passed in) and
``nearest-frontier`` (the bundled ``baselines/nearest_frontier`` itself, one policy per robot,
its protocol ``Action`` goals handed to the env). Each
(policy, episode) is played once and every reward is counted on the same steps, so the rewards
are compared on identical trajectories.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from benchmark import PACKAGE_ROOT
from benchmark.api.policy import Action, Policy, PolicyFactory
from benchmark.api.protocol import MOVES
from benchmark.envs.exploration import ExplorationEnv
from benchmark.envs.rewards import REWARDS, StepChange
from benchmark.harness.submission import load_submission
from benchmark.scoring.stats import Estimate, mean_ci
from benchmark.sim.episode import robot_contexts

DATASET = "usar-v1"
SEEDS = tuple(range(12))
"""Episodes: ``reset(seed=s)`` on the training split for s in 0 .. 11."""
POLICIES = ("stay", "random", "nearest-frontier")


@dataclass(frozen=True)
class Row:
    policy: str
    reward: str
    estimate: Estimate
    """Mean over episodes of the robots' mean return, with its 95 % bootstrap interval."""


class _AllRewards:
    """A reward that counts every named reward on each step and hands the env the default's."""

    name = "all"

    def __init__(self) -> None:
        self.returns = {name: np.zeros(0) for name in REWARDS}

    def start(self, n: int) -> None:
        self.returns = {name: np.zeros(n) for name in REWARDS}

    def __call__(self, change: StepChange) -> list[float]:
        first: list[float] = []
        for name, reward in REWARDS.items():
            values = reward(change)
            self.returns[name] += values
            first = first or values
        return first


Chooser = Callable[[ExplorationEnv], dict[str, int | Action]]


def _stay(env: ExplorationEnv) -> dict[str, int | Action]:
    return dict.fromkeys(env.agents, 0)


def _random(rng: np.random.Generator) -> Chooser:
    def choose(env: ExplorationEnv) -> dict[str, int | Action]:
        moves = rng.integers(0, len(MOVES), size=len(env.agents))
        return {agent: int(m) for agent, m in zip(env.agents, moves, strict=True)}

    return choose


def _submission(factory: PolicyFactory) -> Chooser:
    """A submission's own policies, one per robot, built for the episode at its first step."""
    policies: list[Policy] = []

    def choose(env: ExplorationEnv) -> dict[str, int | Action]:
        if not policies:
            assert env.spec is not None, "reset() first"
            policies.extend(factory(ctx) for ctx in robot_contexts(env.spec))
        return {
            agent: policies[robot].act(env.observe_robot(robot))
            for robot, agent in enumerate(env.possible_agents)
        }

    return choose


def _returns(env: ExplorationEnv, counter: _AllRewards, seed: int, choose: Chooser) -> dict:
    """Every reward's mean return per robot over episode ``seed`` played by ``choose``."""
    env.reset(seed=seed)
    counter.start(len(env.possible_agents))
    while env.agents:
        env.step(choose(env))
    return {name: float(r.mean()) for name, r in counter.returns.items()}


def reward_table(rng: np.random.Generator, seeds: tuple[int, ...] = SEEDS) -> list[Row]:
    """One row per (policy, reward): the mean return per robot over the episodes ``seeds``;
    ``rng`` draws the random policy's moves and the intervals' resamples."""
    counter = _AllRewards()
    env = ExplorationEnv(DATASET, reward=counter)
    nearest = load_submission(PACKAGE_ROOT / "baselines" / "nearest_frontier").factory
    per_episode: dict[tuple[str, str], list[float]] = {}
    for policy in POLICIES:
        for seed in seeds:
            choose: Chooser
            if policy == "stay":
                choose = _stay
            elif policy == "random":
                choose = _random(rng)
            else:
                choose = _submission(nearest)
            for name, value in _returns(env, counter, seed, choose).items():
                per_episode.setdefault((policy, name), []).append(value)
    return [
        Row(policy, name, mean_ci(np.array([values]), rng))
        for (policy, name), values in per_episode.items()
    ]
