"""The planning baseline (DVF, Matignon et al. 2012): its value iteration, its teammate model,
its defining behaviour (a teammate's repulsion sends a robot elsewhere) and its episodes."""

from __future__ import annotations

import dataclasses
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


def graph(local: np.ndarray, h: int, w: int, dvf: ModuleType) -> np.ndarray:
    """The state graph's move table of a flat map."""
    return dvf.state_graph(local, h, w, dvf.MOVE_DR, dvf.MOVE_DC)[2]


def test_value_iteration_on_a_corridor_decays_by_gamma_per_step(dvf_policy) -> None:
    # A 1 x 5 corridor with reward 1 only at its east end and no action failure: the best policy
    # walks east and stays, so V(col) = gamma ** (4 - col) / (1 - gamma).
    dvf = dvf_policy.dvf
    nb = graph(np.zeros(5, dtype=np.int8), 1, 5, dvf)
    reward = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
    for gamma in (0.5, 0.95):
        v, backups = dvf.value_iteration(nb, reward, gamma, 0.0, 1e-12, 1000)
        expected = gamma ** (4 - np.arange(5)) / (1 - gamma)
        np.testing.assert_allclose(v, expected, rtol=1e-9)
        assert backups < 10 * 5  # exact after the values have crossed the corridor once
    # Obstacles are not states: a wall in the middle cuts the reward off.
    nb = graph(np.array([0, 0, 1, 0, 0], dtype=np.int8), 1, 5, dvf)
    v, _ = dvf.value_iteration(nb, np.array([0.0, 0.0, 0.0, 1.0]), 0.5, 0.0, 1e-12, 1000)
    np.testing.assert_allclose(v, [0.0, 0.0, 1.0, 2.0])


def test_value_iteration_models_the_action_failure(dvf_policy) -> None:
    # 1 x 3 corridor, reward 1 at col 2, failure p: a move lands on a uniformly drawn free
    # neighbour. V2 = 1 / (1 - g); col 0 has one neighbour, so V0 = g V1; col 1 moving east:
    # V1 = g ((1 - p) V2 + p (V0 + V2) / 2), hence V1 = g V2 (1 - p / 2) / (1 - g^2 p / 2).
    dvf = dvf_policy.dvf
    nb = graph(np.zeros(3, dtype=np.int8), 1, 3, dvf)
    g, p = 0.9, 0.1
    v, _ = dvf.value_iteration(nb, np.array([0.0, 0.0, 1.0]), g, p, 1e-13, 5000)
    v2 = 1 / (1 - g)
    v1 = g * v2 * (1 - p / 2) / (1 - g * g * p / 2)
    np.testing.assert_allclose(v, [g * v1, v1, v2], rtol=1e-9)
    q = dvf.action_values(1, v, nb, np.array([0.0, 0.0, 1.0]), g, p)
    assert dvf_policy.greedy_move(q) == E


def bellman_residual(dvf: ModuleType, nb, reward, v, gamma: float, p_fail: float) -> float:
    """max over states of |backup(V) - V| / |V|: 0 at the exact solution."""
    q = np.array([dvf.action_values(i, v, nb, reward, gamma, p_fail).max() for i in range(v.size)])
    return float(np.max(np.abs(q - v) / np.maximum(np.abs(v), 1e-300)))


def random_mdp(dvf: ModuleType, rng: np.random.Generator, side: int = 24):
    """A cluttered map's state graph and a reward with gains and a teammate's negative part."""
    local = (rng.random(side * side) < 0.25).astype(np.int8)
    _, states, nb = dvf.state_graph(local, side, side, dvf.MOVE_DR, dvf.MOVE_DC)
    m = states.size
    reward = np.where(rng.random(m) < 0.1, rng.integers(1, 30, m), 0).astype(np.float64)
    reward -= 2.0 * rng.random(m) * (rng.random(m) < 0.2)
    return local, states, nb, reward


def test_value_iteration_from_any_lower_bound_reaches_the_solution(dvf_policy) -> None:
    # Values only rise, so a start below the solution (however far) must end at it, and a
    # worklist with no seeds must leave the start alone.
    dvf = dvf_policy.dvf
    rng = np.random.default_rng(3)
    _, _, nb, reward = random_mdp(dvf, rng)
    m = nb.shape[0]
    cold, _ = dvf.value_iteration(nb, reward, 0.5, 0.1, 1e-9, 500)
    assert bellman_residual(dvf, nb, reward, cold, 0.5, 0.1) < 1e-8
    for v0 in (cold - rng.exponential(50, m), reward / 0.5 - rng.exponential(1e-3, m)):
        warm, backups = dvf.value_iteration_from(
            *dvf.neighbour_lists(nb), reward, v0, np.arange(m), 0.5, 0.1, 1e-9, 500 * m
        )
        assert backups < 500 * m
        np.testing.assert_allclose(warm, cold, rtol=1e-7, atol=1e-12)
    v0 = cold - 1.0
    np.testing.assert_array_equal(
        dvf.value_iteration_from(
            *dvf.neighbour_lists(nb), reward, v0, np.arange(0), 0.5, 0.1, 1e-9, 10
        )[0],
        v0,
    )


def test_the_carried_over_start_is_below_the_new_solution(dvf_policy) -> None:
    # The warm start lowers last step's values by a bound on how far a changed MDP can lower
    # them (rewards fell, new cells joined); it must stay below the new solution, or value
    # iteration, which only rises, would keep the stale excess. Checked over random changes.
    dvf, start = dvf_policy.dvf, dvf_policy.warm_start
    tol = (0.5, 0.1, 1e-9)  # gamma, p_fail, rtol
    rng = np.random.default_rng(11)
    for trial in range(20):
        local, states, nb, reward = random_mdp(dvf, rng)
        n = local.size
        was, old_v, old_r = np.zeros(n, bool), np.zeros(n), np.zeros(n)
        old, _ = dvf.value_iteration(nb, reward, 0.5, 0.1, 1e-9, 500)
        start.remember(states, old, reward, was, old_v, old_r)
        # The next map: a few obstacles become free (new states), gains collected or newly
        # seen, and a teammate's repulsion moved.
        grown = local.copy()
        grown[rng.choice(np.flatnonzero(local == 1), 5, replace=False)] = 0
        _, new_states, new_nb = dvf.state_graph(grown, 24, 24, dvf.MOVE_DR, dvf.MOVE_DC)
        k = new_states.size
        new_reward = old_r[new_states] * (rng.random(k) < 0.7)
        new_reward -= 3.0 * rng.random(k) * (rng.random(k) < 0.1)
        new_reward += rng.integers(1, 40, k) * (rng.random(k) < 0.05)  # newly seen gain
        new_reward[~was[new_states]] = rng.integers(0, 20, int((~was[new_states]).sum()))
        exact, _ = dvf.value_iteration(new_nb, new_reward, 0.5, 0.1, 1e-12, 1000)
        v0, seeds = start.carry_over(new_states, was, old_v, old_r, new_reward, new_nb, *tol)
        assert np.all(v0 <= exact + 1e-7 * np.abs(exact) + 1e-12), trial
        lists = dvf.neighbour_lists(new_nb)
        warm, _ = dvf.value_iteration_from(*lists, new_reward, v0, seeds, 0.5, 0.1, 1e-9, 10**6)
        np.testing.assert_allclose(warm, exact, rtol=1e-6, atol=1e-12)


def test_a_teammate_is_spread_over_the_cells_it_could_have_reached(dvf_policy) -> None:
    dvf = dvf_policy.dvf
    nb = graph(np.zeros(25, dtype=np.int8), 5, 5, dvf)  # 5 x 5, all known free
    p = dvf.occupancy(nb, 2 * 5 + 2, 1).reshape(5, 5)  # seen last step at the centre
    np.testing.assert_allclose(p[1:4, 1:4], 1 / 9)
    assert p.sum() == pytest.approx(1.0) and (p > 0).sum() == 9
    nb = graph(np.zeros(9, dtype=np.int8), 1, 9, dvf)  # 1 x 9: two steps reach 5 cells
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


def test_a_teammate_out_of_contact_for_over_forget_steps_no_longer_repels(dvf_policy) -> None:
    # The corridor above, robot 0 last seen at col 8 some steps ago. Within FORGET steps its
    # spread lowers robot 1's rewards (met a step ago, it turns robot 1 east); a step later it
    # is forgotten: the rewards are the gains, and robot 1 plans as if alone.
    local = corridor_map()
    forget = dvf_policy.FORGET
    assert forget == 10

    def decide(steps_ago: int) -> tuple[Action, bool]:
        robot = dvf_policy.make_policy(context(1, 2, local.shape))
        obs = observe(local, 1, [(1, 8), (1, 9)], 20)
        obs = dataclasses.replace(obs, teammate_seen_at=(20 - steps_ago, 20))
        remembered = [k for _, k in robot.teammates(obs)]
        assert remembered == ([steps_ago] if steps_ago <= forget else [])
        action = robot.act(obs)
        plan = robot.last_plan
        return action, bool((plan.state_reward < plan.state_gain).any())

    assert decide(1) == (Action(move=E), True)
    assert decide(forget)[1] and not decide(forget + 1)[1]
    alone = dvf_policy.make_policy(context(1, 2, local.shape))
    assert decide(forget + 1)[0] == alone.act(observe(local, 1, [None, (1, 9)], 20))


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


# ---------------------------------------------------------------- carried between decisions


def test_what_a_robot_carries_between_decisions_matches_a_solve_from_scratch(
    dvf_policy, monkeypatch
) -> None:
    # Each robot updates its gains only near cells that changed and starts value iteration from
    # its last values. Along real episodes (40x40 floor plans, with failures, teammates met
    # and lost), every decision's gains must equal a from-scratch information gain exactly and
    # its values a cold solve's within a small multiple of the solver's tolerance (1e-6): the
    # teammates' values enter the reward, so their errors add up.
    from benchmark.api.planning import information_gain

    solve, dvf = dvf_policy.solve, dvf_policy.dvf
    checked = {"decisions": 0, "mates": 0}

    def checking_solve(local_map, position, teammates, params, sensor_range, misses, gains, warm):
        plan = solve(local_map, position, teammates, params, sensor_range, misses, gains, warm)
        cells = [(int(s // local_map.shape[1]), int(s % local_map.shape[1])) for s in plan.states]
        np.testing.assert_array_equal(gains.gain[plan.states], information_gain(local_map, cells))
        cold = solve(local_map, position, teammates, params, sensor_range, misses)
        np.testing.assert_array_equal(cold.state_gain, plan.state_gain)
        # Relative to the size of the backup's terms (reward, neighbours' values): where a
        # teammate's negative repulsion nearly cancels them, a value is tiny, its error not.
        flat = np.ascontiguousarray(local_map, dtype=np.int8).ravel()
        nb = dvf.state_graph(flat, *local_map.shape, dvf.MOVE_DR, dvf.MOVE_DC)[2]
        size = np.abs(cold.state_value)
        near = np.where(nb >= 0, size[nb], 0.0).max(axis=1)
        scale = size + np.abs(cold.state_reward) + near + 1e-12
        assert np.all(np.abs(plan.state_value - cold.state_value) <= 1e-4 * scale)
        checked["decisions"] += 1
        checked["mates"] += bool(teammates)
        return plan

    monkeypatch.setattr(dvf_policy, "solve", checking_solve)
    floorplan = load_dataset("floorplan-v1")
    for key in floorplan.episode_keys("test")[7::151]:
        assert run_episode(dvf_policy.make_policy, floorplan.episode(key)).error is None
    assert checked["decisions"] > 1000 and checked["mates"] > 100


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
