"""The utility baseline (Burgard et al. 2005): coordination by discounted utility."""

from __future__ import annotations

import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from helpers import QUIET, HandSpec, grid, quiet_schedule

from benchmark.api.geometry import interior_table, line_cells
from benchmark.api.planning import frontier_cells, nearest_frontier
from benchmark.api.policy import Observation
from benchmark.api.protocol import Rules
from benchmark.dataset import load_dataset
from benchmark.harness.submission import load_submission
from benchmark.sim.episode import EpisodeResult, run_episode
from benchmark.sim.metrics import episode_metrics
from benchmark.sim.world import World

BASELINES = Path(__file__).resolve().parents[1] / "baselines"
UTILITY = BASELINES / "utility"
NEAREST = BASELINES / "nearest_frontier"


@pytest.fixture(scope="module")
def usar():
    return load_dataset("usar-v1")


@pytest.fixture(scope="module")
def policy_module() -> ModuleType:
    """The utility submission's policy module, as the loader imported it."""
    factory = load_submission(UTILITY).factory
    return sys.modules[factory.__module__]


@pytest.fixture(scope="module")
def kernels_module(policy_module: ModuleType) -> ModuleType:
    return sys.modules[policy_module.__name__.rsplit(".", 1)[0] + ".kernels"]


# A 3-row hall with a door at column 3: from (1, 6) the door cell (1, 3) is a frontier 3 moves
# away (the cells beside it behind the door posts are hidden), the hall's far end (1, 10) one 4
# moves away, and the two are more than the sensor range apart.
HALL = grid(
    "...#........................",
    "............................",
    "...#........................",
)
TOGETHER = ((1, 6), (1, 6))
TWO = Rules(n_robots=2)


def hall_episode(folder: Path) -> EpisodeResult:
    spec = HandSpec(
        grid=HALL,
        starts=TOGETHER,
        rules=TWO,
        condition=QUIET,
        schedule_seed=np.random.SeedSequence(0),
        policy_seeds=tuple(np.random.SeedSequence(i) for i in range(TWO.n_robots)),
        fixed=quiet_schedule(TWO),
    )
    result = run_episode(load_submission(folder).factory, spec)
    assert result.error is None, result.error
    return result


def test_two_robots_together_split_between_frontiers_where_nearest_frontier_does_not(
    policy_module: ModuleType,
) -> None:
    start = TOGETHER[0]
    first_map = World(HALL, TOGETHER, TWO, quiet_schedule(TWO)).observe(0).local_map
    assert {(1, 3), (1, 10)} <= set(frontier_cells(first_map))
    assert nearest_frontier(first_map, start) == (1, 3)

    # The assignment: robot 0 takes the nearer frontier, whose discount sends robot 1 to the
    # farther one instead of the same place.
    plan = policy_module.assign(first_map, [(0, start), (1, start)], TWO.sensor_range)
    assert plan == {0: (1, 3), 1: (1, 10)}

    nf = hall_episode(NEAREST).trajectory.positions
    ut = hall_episode(UTILITY).trajectory.positions
    # Nearest Frontier: both robots head for the door, step for step.
    assert nf[1].tolist() == [[1, 5], [1, 5]]
    assert nf[3].tolist() == [[1, 3], [1, 3]]
    # Utility: they split at once, one to the door, one down the hall.
    assert ut[1].tolist() == [[1, 5], [1, 7]]
    assert ut[3].tolist() == [[1, 3], [1, 9]]
    assert len(ut) < len(nf)  # and the split team finishes the hall sooner


def test_assignment_ties_go_to_the_smaller_robot_and_target(policy_module: ModuleType) -> None:
    # An open strip seen from its middle: frontiers at both ends, equally far and equally good.
    strip = np.full((1, 11), -1, dtype=np.int8)
    strip[0, 1:10] = 0
    plan = policy_module.assign(strip, [(1, (0, 5)), (0, (0, 5))], 4)
    assert plan == {0: (0, 1), 1: (0, 9)}
    assert policy_module.assign(strip, [(0, (0, 5))], 4) == {0: (0, 1)}
    assert policy_module.assign(np.zeros((3, 3), dtype=np.int8), [(0, (1, 1))], 4) == {}


def test_visibility_between_targets_follows_the_protocols_line_of_sight(
    kernels_module: ModuleType,
) -> None:
    rng = np.random.default_rng(7)
    local = rng.choice(np.array([-1, 0, 1], dtype=np.int8), size=(12, 12), p=[0.3, 0.5, 0.2])
    rows, cols = np.divmod(np.arange(local.size), local.shape[1])
    tables = interior_table(4)
    for source in [(0, 0), (5, 6), (11, 3), (6, 11)]:
        seen = kernels_module.visible_from(local.ravel(), 12, *source, rows, cols, 4, *tables)
        for cell, got in zip(zip(rows.tolist(), cols.tolist(), strict=True), seen, strict=True):
            near = max(abs(cell[0] - source[0]), abs(cell[1] - source[1])) <= 4
            between = line_cells(source, cell)[1:-1]
            clear = all(local[r, c] != 1 for r, c in between)
            assert bool(got) == (near and clear), (source, cell)


def observation(step: int, positions, seen_at) -> Observation:
    local = np.zeros((5, 5), dtype=np.int8)
    return Observation(
        robot=0,
        step=step,
        position=positions[0],
        local_map=local,
        teammate_positions=positions,
        teammate_seen_at=seen_at,
        messages={},
        exchanged_with=(),
        goal_unreachable=False,
    )


def test_the_team_is_this_robot_and_the_teammates_it_has_met(policy_module: ModuleType) -> None:
    obs = observation(9, ((0, 0), None, (3, 3)), (9, -1, 2))
    assert policy_module.known_team(obs) == [(0, (0, 0)), (2, (3, 3))]
    assert policy_module.known_team(obs, max_age=6) == [(0, (0, 0))]
    assert policy_module.known_team(obs, max_age=7) == [(0, (0, 0)), (2, (3, 3))]


def run_keys(usar, keys) -> list:
    factory = load_submission(UTILITY).factory
    out = []
    for key in keys:
        result = run_episode(factory, usar.episode(key))
        assert result.error is None, (key, result.error)
        out.append(episode_metrics(result.trajectory, usar.rules))
    return out


def test_completes_test_episodes_without_communication(usar) -> None:
    keys = [k for k in usar.episode_keys("test") if usar.conditions[k.condition].p_comm == 1.0]
    for metrics in run_keys(usar, keys[::30]):
        assert metrics.completed
        assert metrics.exchanges == 0


def test_completes_a_sample_of_full_communication_test_episodes(usar) -> None:
    keys = [k for k in usar.episode_keys("test") if usar.conditions[k.condition].p_comm == 0.0]
    assert len(keys) == 120
    sample = keys[::6]
    assert len(sample) == 20
    for metrics in run_keys(usar, sample):
        assert metrics.completed
        assert metrics.steps < usar.rules.t_max
