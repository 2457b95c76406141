"""The planning baseline (DVF, Matignon et al. 2012): its value iteration, its teammate model,
its defining behaviour (a teammate's repulsion sends a robot elsewhere) and its episodes."""

from __future__ import annotations

import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from helpers import QUIET, HandSpec, grid, quiet_schedule

from benchmark.api.policy import Action, Observation, RobotContext
from benchmark.api.protocol import MOVE_NAMES, Rules
from benchmark.dataset import load_dataset
from benchmark.harness.submission import load_submission
from benchmark.sim.episode import run_episode
from benchmark.sim.metrics import episode_metrics

BASELINES = Path(__file__).resolve().parents[1] / "baselines"
W, E = MOVE_NAMES.index("W"), MOVE_NAMES.index("E")


@pytest.fixture(scope="module")
def dvf_policy() -> ModuleType:
    """The baseline's policy module, imported the way the benchmark imports it."""
    return sys.modules[load_submission(BASELINES / "planning").factory.__module__]


@pytest.fixture(scope="module")
def usar():
    return load_dataset("usar-v1")


def context(robot: int, n_robots: int, shape: tuple[int, int]) -> RobotContext:
    return RobotContext(robot, n_robots, shape, 4, 4, 300, np.random.default_rng(0))


def observe(local_map: np.ndarray, robot: int, cells: list[tuple[int, int] | None], step: int):
    """Robot ``robot``'s observation at ``step``, every other robot met in the last step."""
    seen = tuple(
        -1 if c is None else (step if i == robot else step - 1) for i, c in enumerate(cells)
    )
    return Observation(
        robot=robot,
        step=step,
        position=cells[robot],  # type: ignore[arg-type]
        local_map=local_map,
        teammate_positions=tuple(cells),
        teammate_seen_at=seen,
        messages={},
        exchanged_with=(),
        goal_unreachable=False,
    )


# ---------------------------------------------------------------- value iteration, by hand


def test_value_iteration_on_a_corridor_decays_by_gamma_per_step(dvf_policy) -> None:
    # A 1 x 5 corridor with reward 1 only at its east end and no action failure: the best policy
    # walks east and stays, so V(col) = gamma ** (4 - col) / (1 - gamma).
    dvf = dvf_policy.dvf
    local = np.zeros(5, dtype=np.int8)
    nb = dvf.neighbour_table(local, 1, 5, dvf.MOVE_DR, dvf.MOVE_DC)
    reward = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
    for gamma in (0.5, 0.95):
        v, sweeps = dvf.value_iteration(nb, reward, gamma, 0.0, 1e-12, 1000)
        expected = gamma ** (4 - np.arange(5)) / (1 - gamma)
        np.testing.assert_allclose(v, expected, rtol=1e-9)
        assert sweeps < 10  # exact after the values have crossed the corridor once
    # Obstacles are not states: a wall in the middle cuts the reward off.
    walled = np.array([0, 0, 1, 0, 0], dtype=np.int8)
    nb = dvf.neighbour_table(walled, 1, 5, dvf.MOVE_DR, dvf.MOVE_DC)
    v, _ = dvf.value_iteration(nb, reward, 0.5, 0.0, 1e-12, 1000)
    np.testing.assert_allclose(v, [0.0, 0.0, 0.0, 1.0, 2.0])


def test_value_iteration_models_the_action_failure(dvf_policy) -> None:
    # 1 x 3 corridor, reward 1 at col 2, failure p: a move lands on a uniformly drawn free
    # neighbour. V2 = 1 / (1 - g); col 0 has one neighbour, so V0 = g V1; col 1 moving east:
    # V1 = g ((1 - p) V2 + p (V0 + V2) / 2), hence V1 = g V2 (1 - p / 2) / (1 - g^2 p / 2).
    dvf = dvf_policy.dvf
    nb = dvf.neighbour_table(np.zeros(3, dtype=np.int8), 1, 3, dvf.MOVE_DR, dvf.MOVE_DC)
    g, p = 0.9, 0.1
    v, _ = dvf.value_iteration(nb, np.array([0.0, 0.0, 1.0]), g, p, 1e-13, 5000)
    v2 = 1 / (1 - g)
    v1 = g * v2 * (1 - p / 2) / (1 - g * g * p / 2)
    np.testing.assert_allclose(v, [g * v1, v1, v2], rtol=1e-9)
    q = dvf.action_values(1, v, nb, np.array([0.0, 0.0, 1.0]), g, p)
    assert dvf_policy.greedy_move(q) == E


def test_a_teammate_is_spread_over_the_cells_it_could_have_reached(dvf_policy) -> None:
    dvf = dvf_policy.dvf
    open_map = np.zeros(25, dtype=np.int8)  # 5 x 5, all known free
    nb = dvf.neighbour_table(open_map, 5, 5, dvf.MOVE_DR, dvf.MOVE_DC)
    p = dvf.occupancy(nb, 2 * 5 + 2, 1).reshape(5, 5)  # seen last step at the centre
    np.testing.assert_allclose(p[1:4, 1:4], 1 / 9)
    assert p.sum() == pytest.approx(1.0) and (p > 0).sum() == 9
    corridor = np.zeros(9, dtype=np.int8)  # 1 x 9: two steps reach 5 cells
    nb = dvf.neighbour_table(corridor, 1, 9, dvf.MOVE_DR, dvf.MOVE_DC)
    np.testing.assert_allclose(dvf.occupancy(nb, 4, 2), [0, 0, 0.2, 0.2, 0.2, 0.2, 0.2, 0, 0])


# ---------------------------------------------------------------- the defining behaviour


def corridor_map() -> np.ndarray:
    """Robot 1's map: a corridor (row 1) known from col 5 to col 15, unknown beyond."""
    local = np.full((3, 21), -1, dtype=np.int8)
    local[1, 5:16] = 0
    local[0, 4:17] = local[2, 4:17] = 1
    return local


def test_repulsion_sends_the_second_robot_away_from_the_first(dvf_policy) -> None:
    # Two robots close together in a corridor, both nearer the west end: robot 0 at col 8 heads
    # west; robot 1 at col 9 met it in the last step. DVF's repulsion turns robot 1 east, to the
    # region robot 0 is not in; with the repulsion weight at 0 it follows robot 0 west.
    local = corridor_map()
    cells: list[tuple[int, int] | None] = [(1, 8), (1, 9)]
    dvf = dvf_policy.make_policy(context(1, 2, local.shape))
    plain = dvf_policy.make_policy_with(repulsion=0.0)(context(1, 2, local.shape))
    lead = dvf_policy.make_policy(context(0, 2, local.shape))
    assert lead.act(observe(local, 0, cells, 5)) == Action(move=W)
    assert dvf.act(observe(local, 1, cells, 5)) == Action(move=E)
    assert plain.act(observe(local, 1, cells, 5)) == Action(move=W)
    # The same robot with no teammate in sight goes west too: the teammate made the difference.
    alone = dvf_policy.make_policy(context(1, 2, local.shape))
    assert alone.act(observe(local, 1, [None, (1, 9)], 5)) == Action(move=W)
    # Nearest Frontier sees no teammate at all: robot 1 heads for the west frontier either way.
    nf = load_submission(BASELINES / "nearest_frontier").factory
    for mates in (cells, [None, (1, 9)]):
        assert nf(context(1, 2, local.shape)).act(observe(local, 1, mates, 5)) == Action.to((1, 5))


def open_field_spec() -> HandSpec:
    """An open 17 x 25 field, no failure; two robots side by side in the middle of its west edge."""
    rules = Rules(n_robots=2)
    return HandSpec(
        grid=grid(*["." * 25] * 17),
        starts=((8, 0), (8, 1)),
        rules=rules,
        condition=QUIET,
        schedule_seed=np.random.SeedSequence(0),
        policy_seeds=(np.random.SeedSequence(0), np.random.SeedSequence(1)),
        fixed=quiet_schedule(rules),
    )


def test_the_repulsion_splits_a_team_that_would_otherwise_explore_together(dvf_policy) -> None:
    # Side by side, the two robots see the same field and would sweep it together. With DVF's
    # repulsion one turns back to the south-west at step 8 while the other goes on east: they
    # part beyond communication range and finish sooner. Without it (weight 0) they walk as one,
    # on the same cells; Nearest Frontier keeps them within a few cells of each other.
    spec = open_field_spec()
    nf = load_submission(BASELINES / "nearest_frontier").factory
    runs = {
        "dvf": run_episode(dvf_policy.make_policy, spec),
        "no repulsion": run_episode(dvf_policy.make_policy_with(repulsion=0.0), spec),
        "nearest frontier": run_episode(nf, spec),
    }
    apart, steps = {}, {}
    for name, result in runs.items():
        assert result.error is None
        pos = result.trajectory.positions[:20].astype(int)
        apart[name] = int(np.abs(pos[:, 0] - pos[:, 1]).max())
        metrics = episode_metrics(result.trajectory, spec.rules)
        assert metrics.completed
        steps[name] = metrics.steps
    assert apart["dvf"] > 2 * spec.rules.comm_range
    assert apart["no repulsion"] == 1 and apart["nearest frontier"] <= 5
    assert steps["dvf"] < min(steps["no repulsion"], steps["nearest frontier"])


# ---------------------------------------------------------------- what the robot cannot see


def test_a_cell_hidden_behind_an_unknown_obstacle_leaves_the_gain_after_misses(dvf_policy) -> None:
    # From (1, 0) the gain counts (0, 3): its Bresenham line passes (1, 1) and (0, 2), the latter
    # unknown. If (0, 2) is an obstacle, (0, 3) is never seen from (1, 0) (and (0, 2) itself is
    # hidden behind the known obstacle (0, 1)): the robot must not wait there forever.
    local = np.array([[1, 1, -1, -1, 1], [0, 0, 0, 0, 0]], dtype=np.int8)
    robot = dvf_policy.make_policy(context(0, 1, local.shape))
    gains = []
    for step in range(1, 5):
        robot.act(observe(local, 0, [(1, 0)], step))
        gains.append(robot.last_plan.gain[1, 0])
    assert gains == [1, 1, 0, 0]  # left out after MISSES = 3 scans from the cell
    assert robot.last_plan.gain[1, 1] == 2  # other cells still count both unknown cells


# ---------------------------------------------------------------- usar-v1 episodes


def test_it_completes_test_episodes_without_communication(usar) -> None:
    factory = load_submission(BASELINES / "planning").factory
    keys = [k for k in usar.episode_keys("test") if usar.conditions[k.condition].p_comm == 1.0]
    for key in keys[::40]:
        result = run_episode(factory, usar.episode(key))
        assert result.error is None
        assert episode_metrics(result.trajectory, usar.rules).completed, key


def test_it_completes_a_sample_of_test_episodes_with_full_communication(usar) -> None:
    factory = load_submission(BASELINES / "planning").factory
    keys = [k for k in usar.episode_keys("test") if usar.conditions[k.condition].p_comm == 0.0]
    assert len(keys) == 120
    for key in keys[::6]:
        result = run_episode(factory, usar.episode(key))
        assert result.error is None
        assert episode_metrics(result.trajectory, usar.rules).completed, key
