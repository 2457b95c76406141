"""Episode metrics on hand-built trajectories and on tiny scripted episodes, worked out by hand."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import (
    grid,
    pair_index,
    play_scripted,
    quiet_schedule,
    run_scripted_episode,
    trajectory,
)

from benchmark.api.policy import Action
from benchmark.api.protocol import MOVE_NAMES, Rules
from benchmark.sim.metrics import EpisodeMetrics, episode_metrics, metrics_dict
from benchmark.sim.world import World

M = {name: i for i, name in enumerate(MOVE_NAMES)}
SQRT2 = math.sqrt(2.0)
ONE = Rules(n_robots=1)
TWO = Rules(n_robots=2)
THREE = Rules(n_robots=3)


# ------------------------------------------------------------------------------------ distance


def test_distance_counts_cardinal_one_and_diagonal_sqrt2() -> None:
    # Robot 0: E (0,0)->(0,1) = 1, SE (0,1)->(1,2) = sqrt 2, stay = 0.
    # Robot 1: stays all along (a collision leaves it in place): 0.
    traj = trajectory(
        [[(0, 0), (3, 3)], [(0, 1), (3, 3)], [(1, 2), (3, 3)], [(1, 2), (3, 3)]],
        known=[1, 2, 3, 4],
        n_explorable=10,
        collisions=[[0, 0], [0, 1], [0, 0], [0, 0]],
    )
    m = episode_metrics(traj, TWO)
    assert m.distance_per_robot == (1 + SQRT2, 0.0)
    assert m.distance == 1 + SQRT2
    assert m.collisions == 1
    assert m.collisions_per_robot == (0, 1)
    assert m.steps == 3


def test_distance_rejects_jumps_of_more_than_one_cell() -> None:
    traj = trajectory([[(0, 0)], [(0, 2)]], known=[1, 2], n_explorable=5)
    with pytest.raises(ValueError, match="more than one cell"):
        episode_metrics(traj, ONE)


def test_rules_must_match_the_team() -> None:
    traj = trajectory([[(0, 0)], [(0, 1)]], known=[1, 2], n_explorable=5)
    with pytest.raises(ValueError, match="robots"):
        episode_metrics(traj, THREE)


# ------------------------------------------------------------------- interactions and contacts


def test_local_interactions_and_contact_steps_from_bitmasks() -> None:
    # Three robots, pairs (0,1) bit 0, (0,2) bit 1, (1,2) bit 2.
    #   step 0: 0b001 -> pair (0,1) in range at step 0 counts once          new: 1
    #   step 1: 0b011 -> (0,1) still in range, (0,2) comes into range       new: 1
    #   step 2: 0b010 -> (0,1) leaves, (0,2) stays                          new: 0
    #   step 3: 0b000 -> nobody                                             new: 0
    #   step 4: 0b101 -> (0,1) comes back, (1,2) comes into range           new: 2
    # local interactions = 1 + 1 + 0 + 0 + 2 = 4; contact steps = 1 + 2 + 1 + 0 + 2 = 6.
    stay = [(0, 0)] * 3
    traj = trajectory(
        [stay] * 5,
        known=[1] * 5,
        n_explorable=5,
        in_range=[0b001, 0b011, 0b010, 0b000, 0b101],
        exchanged=[0b001, 0b011, 0b000, 0b000, 0b100],
        attempt_failed=[0b000, 0b000, 0b010, 0b000, 0b001],
        messages=[0, 2, 0, 0, 1],
    )
    m = episode_metrics(traj, THREE)
    assert m.local_interactions == 4
    assert m.contact_steps == 6
    # exchanges: popcounts 1 + 2 + 0 + 0 + 1 = 4; failed attempts 0 + 0 + 1 + 0 + 1 = 2
    assert m.exchanges == 4
    assert m.exchanges_failed == 2
    assert m.messages == 3


def test_a_pair_in_range_throughout_interacts_once() -> None:
    traj = trajectory([[(0, 0), (0, 1)]] * 4, known=[1] * 4, n_explorable=5, in_range=[1] * 4)
    m = episode_metrics(traj, TWO)
    assert (m.local_interactions, m.contact_steps) == (1, 4)


def test_bits_beyond_the_pairs_are_rejected() -> None:
    # Two robots have one pair (bit 0): bit 1 cannot be set.
    traj = trajectory([[(0, 0), (0, 1)]], known=[1], n_explorable=5, in_range=[0b10])
    with pytest.raises(ValueError, match="beyond"):
        episode_metrics(traj, TWO)


# ------------------------------------------------------------------------------------ objective


def test_objective_of_a_one_step_episode() -> None:
    # known 2 then 4 of 10 cells: E = 20 %, 40 %; one E move: D = 0, 1.
    # linspace(1, 1, 9000) puts all 9000 points at t = 1: 9000 * 40 / 1 = 360000.
    traj = trajectory([[(0, 0)], [(0, 1)]], known=[2, 4], n_explorable=10)
    assert episode_metrics(traj, ONE).objective == pytest.approx(360_000.0, rel=1e-12)


def test_objective_of_a_two_step_episode_in_closed_form() -> None:
    # E = 20, 40, 100 %; moves E then SE: D = 0, 1, 1 + sqrt 2.
    # On [1, 2], with s = t - 1 in [0, 1]: E = 40 + 60 s, D = 1 + sqrt2 s (>= 1, floor inactive).
    traj = trajectory([[(0, 0)], [(0, 1)], [(1, 2)]], known=[2, 4, 10], n_explorable=10)
    s = np.linspace(0.0, 1.0, 9000)
    expected = np.sum((40 + 60 * s) / (1 + SQRT2 * s))
    assert episode_metrics(traj, ONE).objective == pytest.approx(expected, rel=1e-12)


def test_objective_floors_the_interpolated_distance_at_one() -> None:
    # Two robots stay at step 1 and both move at step 2: D = 0, 0, 2; E = 10, 30, 50 %.
    # On [1, 2] (s = t - 1): D(t) = 2 s, floored at 1 -> max(2 s, 1); E = 30 + 20 s.
    # (Flooring the integer-step values first, D = 1, 1, 2, would give 1 + s instead.)
    traj = trajectory(
        [[(0, 0), (5, 5)], [(0, 0), (5, 5)], [(0, 1), (5, 4)]], known=[1, 3, 5], n_explorable=10
    )
    s = np.linspace(0.0, 1.0, 9000)
    expected = np.sum((30 + 20 * s) / np.maximum(2 * s, 1))
    assert episode_metrics(traj, TWO).objective == pytest.approx(expected, rel=1e-12)


def test_objective_without_any_move_divides_by_one() -> None:
    # Never moving: D = 0 everywhere, floored to 1. E = 50 % at t = 1: 9000 * 50 = 450000.
    traj = trajectory([[(2, 2)], [(2, 2)]], known=[5, 5], n_explorable=10)
    assert episode_metrics(traj, ONE).objective == pytest.approx(450_000.0, rel=1e-12)


def test_objective_of_an_episode_over_at_placement() -> None:
    # Done at step 0 (coverage 1 at once): the 9000 points sit at t = 0: 9000 * 100 / 1.
    traj = trajectory([[(0, 0)]], known=[4], n_explorable=4)
    m = episode_metrics(traj, ONE)
    assert (m.steps, m.completed, m.distance) == (0, True, 0.0)
    assert m.objective == pytest.approx(900_000.0, rel=1e-12)


# ------------------------------------------------------------------------ coverage and time_to


def test_time_to_at_exact_boundaries() -> None:
    # 10 explorable cells; known per step 1, 2, 2, 3, 5, 9, 10.
    #   0.2 needs 2 cells -> step 1 (2 of 10 is exactly 0.2)
    #   0.3 needs 3 -> step 3;  0.4 needs 4 -> step 4 (5);  0.5 needs 5 -> step 4
    #   0.6 .. 0.9 need 6 .. 9 -> step 5 (9);  1.0 needs 10 -> step 6
    known = [1, 2, 2, 3, 5, 9, 10]
    traj = trajectory([[(0, 0)]] * 7, known=known, n_explorable=10)
    m = episode_metrics(traj, ONE)
    assert m.time_to == {
        0.2: 1,
        0.3: 3,
        0.4: 4,
        0.5: 4,
        0.6: 5,
        0.7: 5,
        0.8: 5,
        0.9: 5,
        1.0: 6,
    }
    assert m.coverage_curve == (0.1, 0.2, 0.2, 0.3, 0.5, 0.9, 1.0)
    assert (m.completed, m.coverage, m.steps) == (True, 1.0, 6)


def test_time_to_levels_never_reached_are_none() -> None:
    # 7 of 30 cells at most: 0.2 needs 6 (reached at step 1), 0.3 needs 9 (never).
    traj = trajectory([[(0, 0)]] * 3, known=[5, 6, 7], n_explorable=30)
    m = episode_metrics(traj, ONE)
    assert m.time_to[0.2] == 1
    assert all(m.time_to[k / 10] is None for k in range(3, 11))
    assert not m.completed
    assert m.coverage == 7 / 30


def test_time_to_one_cell_short_of_a_level() -> None:
    # 239 explorable cells: 0.7 needs 7 * 239 / 10 = 167.3, so 168 cells; 167 is one short.
    traj = trajectory([[(0, 0)]] * 3, known=[143, 167, 168], n_explorable=239)
    m = episode_metrics(traj, ONE)
    # 0.6 needs 143.4 -> 144 cells: step 1 (167), not step 0 (143).
    assert (m.time_to[0.6], m.time_to[0.7], m.time_to[0.8]) == (1, 2, None)


# ----------------------------------------------------------------------------- the other counts


def test_failure_and_goal_counts_are_team_totals() -> None:
    traj = trajectory(
        [[(0, 0), (0, 0)]] * 3,
        known=[1, 1, 1],
        n_explorable=5,
        act_failed=[[0, 0], [1, 1], [0, 1]],
        goal_unreachable=[[0, 0], [1, 0], [1, 0]],
    )
    m = episode_metrics(traj, TWO)
    assert (m.action_failures, m.unreachable_goals) == (3, 2)


def test_metrics_dict_is_plain_json() -> None:
    traj = trajectory([[(0, 0)], [(1, 1)]], known=[2, 3], n_explorable=10)
    m = episode_metrics(traj, ONE)
    d = metrics_dict(m)
    assert set(d) == set(EpisodeMetrics.__dataclass_fields__)
    assert list(d["time_to"]) == ["0.2", "0.3", "0.4", "0.5", "0.6", "0.7", "0.8", "0.9", "1.0"]
    assert d["time_to"]["0.2"] == 0 and d["time_to"]["0.3"] == 1 and d["time_to"]["0.4"] is None
    assert d["coverage_curve"] == [0.2, 0.3]
    assert d["distance_per_robot"] == [SQRT2]
    assert type(d["steps"]) is int and type(d["objective"]) is float
    assert type(d["completed"]) is bool
    assert json.loads(json.dumps(d, allow_nan=False)) == d


# --------------------------------------------------------------------------- scripted episodes


def test_corridor_episode_metrics() -> None:
    # A 1x8 corridor, one robot at (0,0) moving E. Sensor range 4, nothing blocks the view:
    #   step 0 at col 0 sees cols 0..4 -> 5 of 8; step 1 col 1 -> 0..5 = 6; step 2 -> 7;
    #   step 3 at col 3 sees 0..7 -> 8 of 8: complete at step 3, after 3 cardinal moves.
    rules = Rules(n_robots=1, t_max=10)
    result, _ = run_scripted_episode(grid("........"), [(0, 0)], rules, [[M["E"]] * 5])
    assert result.error is None
    m = episode_metrics(result.trajectory, rules)
    assert (m.steps, m.completed, m.coverage, m.distance) == (3, True, 1.0, 3.0)
    assert m.coverage_curve == (5 / 8, 6 / 8, 7 / 8, 1.0)
    # 0.2 .. 0.6 at step 0 (5/8 = 0.625); 0.7 at 1 (0.75); 0.8 at 2 (0.875); 0.9, 1.0 at 3.
    assert m.time_to == {
        0.2: 0,
        0.3: 0,
        0.4: 0,
        0.5: 0,
        0.6: 0,
        0.7: 1,
        0.8: 2,
        0.9: 3,
        1.0: 3,
    }
    # E = 62.5, 75, 87.5, 100 % and D = 0, 1, 2, 3: on [1, 3] E(t) = 62.5 + 12.5 t, D(t) = t.
    t = np.linspace(1.0, 3.0, 9000)
    assert m.objective == pytest.approx(np.sum(62.5 / t + 12.5), rel=1e-12)
    assert (m.collisions, m.exchanges, m.local_interactions, m.contact_steps) == (0, 0, 0, 0)


def test_three_robot_corridor_episode() -> None:
    # A 1x14 corridor. Robots 0 at col 0, 1 at col 1, 2 at col 13; all failures off.
    #   step 0: robot 1 sees 0..5, robot 2 sees 9..13 -> 11 of 14 known (6, 7, 8 unknown).
    #           pair (0,1) at distance 1 is in range; (0,2), (1,2) at 13 and 12 are not.
    #   step 1: robot 0 W off the map (collision, stays), robot 1 E to col 2 (sees up to 6),
    #           robot 2 W to col 12 (sees 8..13) -> 13 known (7 unknown). (0,1) at distance 2.
    #   step 2: robot 0 stays, robot 1 E to col 3 (sees 7) -> 14 known: complete at step 2.
    #           robot 2 W to col 11. (0,1) at distance 3; (1,2) at 8, still out of range.
    # Robots 0 and 1 send a message each step; they exchange at steps 0, 1, 2, so the messages
    # of steps 1 and 2 are delivered: 2 receivers x 2 steps = 4 (step 0 carries no message).
    rules = Rules(t_max=20)
    scripts = [
        [Action(M["W"], message="a"), Action(M["stay"], message="a")],
        [Action(M["E"], message={"b": 1}), Action(M["E"], message={"b": 2})],
        [M["W"], M["W"]],
    ]
    result, _ = run_scripted_episode(
        grid(".............."), [(0, 0), (0, 1), (0, 13)], rules, scripts
    )
    m = episode_metrics(result.trajectory, rules)
    assert (m.steps, m.completed) == (2, True)
    assert m.coverage_curve == (11 / 14, 13 / 14, 1.0)
    assert m.distance_per_robot == (0.0, 2.0, 2.0)
    assert m.distance == 4.0
    assert (m.collisions, m.collisions_per_robot) == (1, (1, 0, 0))
    assert (m.local_interactions, m.contact_steps) == (1, 3)
    assert (m.exchanges, m.exchanges_failed, m.messages) == (3, 0, 4)
    # E = 11/14, 13/14, 1 (x100) and D = 0, 2, 4 (robots 1 and 2 each move 1 a step).
    # On [1, 2], s = t - 1: E = 100 (13 + s) / 14, D = 2 + 2 s.
    s = np.linspace(0.0, 1.0, 9000)
    assert m.objective == pytest.approx(np.sum(100 * (13 + s) / 14 / (2 + 2 * s)), rel=1e-12)


def test_room_episode_with_diagonals_and_an_action_failure() -> None:
    # A 3x9 empty room, one robot at (1,0); it sees every row of cols c-4 .. c+4.
    #   step 0 at col 0: cols 0..4 -> 15 of 27
    #   step 1 SE to (2,1): cols 0..5 -> 18           (sqrt 2)
    #   step 2 NE to (1,2): cols 0..6 -> 21           (sqrt 2)
    #   step 3 E, but the action fails with u = 0.2: all 8 neighbours of (1,2) are free, so
    #          MOVES[1 + floor(0.2 * 8)] = MOVES[2] = NE -> (0,3): cols 0..7 -> 24   (sqrt 2)
    #   step 4 E to (0,4): cols 0..8 -> 27: complete  (1)
    rules = Rules(n_robots=1, t_max=10)
    schedule = quiet_schedule(rules)
    schedule.act_fail[3, 0] = True
    schedule.act_choice[3, 0] = 0.2
    room = grid(".........", ".........", ".........")
    world = World(room, [(1, 0)], rules, schedule)
    traj, error, _ = play_scripted(world, [M["SE"], M["NE"], M["E"], M["E"]])
    assert error is None
    assert [tuple(p) for p in traj.positions[:, 0]] == [(1, 0), (2, 1), (1, 2), (0, 3), (0, 4)]
    m = episode_metrics(traj, rules)
    assert m.distance == pytest.approx(3 * SQRT2 + 1, rel=1e-15)
    assert (m.steps, m.completed, m.action_failures, m.collisions) == (4, True, 1, 0)
    assert m.coverage_curve == tuple(k / 27 for k in (15, 18, 21, 24, 27))
    # 0.2 .. 0.5 at step 0 (15/27 = 0.56); 0.6 at 1 (0.67); 0.7 at 2 (0.78); 0.8 at 3 (0.89);
    # 0.9 and 1.0 at step 4.
    assert [m.time_to[k / 10] for k in range(2, 11)] == [0, 0, 0, 0, 1, 2, 3, 4, 4]


def test_metrics_of_a_radio_outage() -> None:
    # Two robots side by side in a 1x12 corridor, staying; pair (0,1) fails at step 2, so both
    # radios are down at steps 2..8 and the pair exchanges again from step 9. T_max = 10.
    #   exchanges at steps 0, 1, 9, 10 = 4; one failed attempt; in range at all 11 steps.
    rules = Rules(n_robots=2, t_max=10)
    schedule = quiet_schedule(rules)
    schedule.comm_fail[2, pair_index(rules, 0, 1)] = True
    schedule.comm_fail[5, pair_index(rules, 0, 1)] = True  # radios down: never drawn
    world = World(grid("............"), [(0, 0), (0, 1)], rules, schedule)
    traj, _, _ = play_scripted(world, [], [])
    m = episode_metrics(traj, rules)
    assert (m.steps, m.completed) == (10, False)
    assert (m.exchanges, m.exchanges_failed) == (4, 1)
    assert (m.local_interactions, m.contact_steps) == (1, 11)
    assert m.coverage == 6 / 12 and m.distance == 0.0
