"""The return per robot of fixed policies under every named reward (``mre-bench env
rewards``; the table in ``docs/env.md``), to show which rewards make exploring, and exploring
sooner, pay.

The policies play through :class:`~benchmark.envs.exploration.ExplorationEnv`: ``stay``
(action 0 for everyone), ``random`` (uniform moves from the generator passed in) and
``nearest-frontier`` (the bundled ``baselines/nearest_frontier`` itself, one policy per robot,
its protocol ``Action`` goals handed to the env); then the same team slowed down, each robot
idling (a stay instead of its action) with probability 0.3 or 0.6 a step, drawn from the
generator, or ``robot_2`` idling the whole episode (2 active robots + 1 idle). Each (policy,
episode) is played once and every reward is counted on the same steps, so the rewards are
compared on identical trajectories.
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
IDLING: dict[str, tuple[float, tuple[int, ...]]] = {
    "nearest-frontier": (0.0, ()),
    "nearest-frontier-idle-0.3": (0.3, ()),
    "nearest-frontier-idle-0.6": (0.6, ()),
    "nearest-frontier-robot_2-idle": (0.0, (2,)),
}
"""Nearest Frontier's team and its slowed copies: each robot's probability of idling a step, and
the robots that idle every step."""
POLICIES = ("stay", "random", *IDLING)


@dataclass(frozen=True)
class Row:
    policy: str
    reward: str
    estimate: Estimate
    """Mean over episodes of the robots' mean return, with its 95 % bootstrap interval."""
    steps: Estimate
    """Mean over the same episodes of the steps played (the policy's, whatever the reward)."""


class _AllRewards:
    """A reward that counts every named reward on each step and hands the env the default's."""

    name = "all"

    def __init__(self) -> None:
        self.returns = {name: np.zeros(0) for name in REWARDS}

    def start(self, n: int) -> None:
        self.returns = {name: np.zeros(n) for name in REWARDS}

    def __call__(self, change: StepChange) -> np.ndarray:
        first = None
        for name, reward in REWARDS.items():
            values = np.asarray(reward(change), dtype=np.float64)
            self.returns[name] += values
            first = values if first is None else first
        assert first is not None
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


def _idling(choose: Chooser, p: float, idle: tuple[int, ...], rng: np.random.Generator) -> Chooser:
    """``choose``'s team with each robot idling a step with probability ``p`` (drawn from
    ``rng``) and the robots ``idle`` idling every step; the policies still see every step."""

    def slowed(env: ExplorationEnv) -> dict[str, int | Action]:
        actions, n = choose(env), len(env.possible_agents)
        stays = rng.random(n) < p if p > 0 else np.zeros(n, dtype=bool)
        stays[list(idle)] = True
        for robot in np.flatnonzero(stays).tolist():
            actions[env.possible_agents[robot]] = 0
        return actions

    return slowed


def _returns(
    env: ExplorationEnv, counter: _AllRewards, seed: int, choose: Chooser
) -> tuple[dict[str, float], int]:
    """Every reward's mean return per robot over episode ``seed`` played by ``choose``, and the
    steps played."""
    env.reset(seed=seed)
    counter.start(len(env.possible_agents))
    steps = 0
    while env.agents:
        env.step(choose(env))
        steps += 1
    return {name: float(r.mean()) for name, r in counter.returns.items()}, steps


def reward_table(
    rng: np.random.Generator,
    seeds: tuple[int, ...] = SEEDS,
    policies: tuple[str, ...] = POLICIES,
) -> list[Row]:
    """One row per (policy, reward): the mean return per robot over the episodes ``seeds``;
    ``rng`` draws the random policy's moves, the idling and the intervals' resamples."""
    unknown = [p for p in policies if p not in POLICIES]
    if unknown:
        raise ValueError(f"policies {unknown} are not among {list(POLICIES)}")
    counter = _AllRewards()
    env = ExplorationEnv(DATASET, reward=counter)
    nearest = load_submission(PACKAGE_ROOT / "baselines" / "nearest_frontier").factory
    per_episode: dict[tuple[str, str], list[float]] = {}
    steps: dict[str, list[int]] = {}
    for policy in policies:
        for seed in seeds:
            choose: Chooser
            if policy == "stay":
                choose = _stay
            elif policy == "random":
                choose = _random(rng)
            else:
                choose = _idling(_submission(nearest), *IDLING[policy], rng)
            returns, played = _returns(env, counter, seed, choose)
            steps.setdefault(policy, []).append(played)
            for name, value in returns.items():
                per_episode.setdefault((policy, name), []).append(value)
    mean_steps = {p: mean_ci(np.array([s], dtype=np.float64), rng) for p, s in steps.items()}
    return [
        Row(policy, name, mean_ci(np.array([values]), rng), mean_steps[policy])
        for (policy, name), values in per_episode.items()
    ]
