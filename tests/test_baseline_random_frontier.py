"""Random Frontier: a reachable frontier drawn from the robot's own generator, kept until done."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import QUIET, HandSpec, grid, quiet_schedule

from benchmark.api.planning import frontier_cells, path_distances
from benchmark.api.policy import Action, Cell, Observation, PolicyFactory, RobotContext
from benchmark.api.protocol import Rules
from benchmark.dataset import load_dataset
from benchmark.harness.submission import load_submission
from benchmark.sim.episode import run_episode
from benchmark.sim.metrics import episode_metrics

BASELINES = Path(__file__).resolve().parents[1] / "baselines"

ROOM = grid(
    "..............",
    "..............",
    "....#.........",
    "..............",
    "..........#...",
    "..............",
    "......##......",
    "..............",
    "..#...........",
    "..............",
    "..............",
    ".........#....",
    "..............",
    "..............",
)
STARTS = ((6, 4), (7, 4), (6, 5))


@pytest.fixture(scope="module")
def usar():
    return load_dataset("usar-v1")


def factory(name: str) -> PolicyFactory:
    return load_submission(BASELINES / name).factory


def first_decisions(name: str, seed: int) -> tuple[list[Cell | None], list[Observation], bool]:
    """Play the room with policy seeds from ``seed``: robot 0's goals and observations, and
    whether the episode completed."""
    inner = factory(name)
    goals: list[Cell | None] = []
    seen: list[Observation] = []

    def recording(ctx: RobotContext):
        policy = inner(ctx)
        if ctx.robot != 0:
            return policy

        class Recording:
            def act(self, obs: Observation) -> Action:
                action = policy.act(obs)
                goals.append(action.goal)
                seen.append(obs)
                return action

        return Recording()

    rules = Rules()
    spec = HandSpec(
        grid=ROOM,
        starts=STARTS,
        rules=rules,
        condition=QUIET,
        schedule_seed=np.random.SeedSequence(0),
        policy_seeds=tuple(np.random.SeedSequence([seed, i]) for i in range(3)),
        fixed=quiet_schedule(rules),
    )
    result = run_episode(recording, spec)
    assert result.error is None, result.error
    return goals, seen, episode_metrics(result.trajectory, rules).completed


def test_different_seeds_pick_different_reachable_frontiers_and_keep_them() -> None:
    firsts = set()
    for seed in range(8):
        goals, seen, completed = first_decisions("random_frontier", seed)
        assert completed
        first = goals[0]
        assert first is not None
        local = seen[0].local_map
        assert first in frontier_cells(local) and np.isfinite(
            path_distances(local, STARTS[0])[first]
        )
        firsts.add(first)
        # Kept while it stays a frontier and is not reached.
        for goal, obs in zip(goals[1:], seen[1:], strict=False):
            if obs.position == first or first not in frontier_cells(obs.local_map):
                break
            assert goal == first
    assert len(firsts) >= 4
    # Nearest Frontier on the same room does not depend on the seed.
    nf = {first_decisions("nearest_frontier", seed)[0][0] for seed in range(3)}
    assert len(nf) == 1


def test_random_frontier_completes_test_episodes_without_communication(usar) -> None:
    comm0 = [c.name for c in usar.conditions].index("comm-0")
    keys = [k for k in usar.episode_keys("test") if k.condition == comm0][::30]
    policy = factory("random_frontier")
    completed = 0
    for key in keys:
        metrics = episode_metrics(run_episode(policy, usar.episode(key)).trajectory, usar.rules)
        assert metrics.exchanges == 0
        assert metrics.coverage > 0.95, key
        completed += metrics.completed
    # A floor, not a method: without communication each robot must cover the whole map alone,
    # in random order, and 94 of the 120 comm-0 test episodes finish within T_max (README).
    assert completed >= len(keys) - 1


def test_random_frontier_completes_a_sample_of_comm_100_test_episodes(usar) -> None:
    comm100 = [c.name for c in usar.conditions].index("comm-100")
    keys = [k for k in usar.episode_keys("test") if k.condition == comm100]
    assert len(keys) == 120
    policy = factory("random_frontier")
    for key in keys[::6]:
        metrics = episode_metrics(run_episode(policy, usar.episode(key)).trajectory, usar.rules)
        assert metrics.completed, key
