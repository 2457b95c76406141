"""One test (or a few) per rule of the protocol, on tiny hand-drawn maps with hand-built schedules.

Expected values are worked out by hand in the comments. Maps are drawn as text (``#`` obstacle),
cells are (row, col), and in Bresenham's terms x = col, y = row.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import (
    QUIET,
    grid,
    pair_index,
    play_scripted,
    quiet_schedule,
    run_scripted_episode,
    scan_index,
    step,
)

from benchmark.api.geometry import bresenham, line_cells, offsets, sight_table
from benchmark.api.planning import nearest_frontier
from benchmark.api.policy import Action, Observation, RobotContext
from benchmark.api.protocol import MOVE_NAMES, MOVES, Condition, Rules
from benchmark.sim.episode import EpisodeSpec, run_episode
from benchmark.sim.maps import (
    MapError,
    check_map,
    explorable_mask,
    free_components,
    generate_cluttered,
)
from benchmark.sim.metrics import episode_metrics
from benchmark.sim.schedule import EpisodeKey, make_schedule
from benchmark.sim.world import World

M = {name: i for i, name in enumerate(MOVE_NAMES)}
U = -1  # unknown, in expected local maps
ONE = Rules(n_robots=1, t_max=20)


def solo(the_grid: np.ndarray, start: tuple[int, int], rules: Rules = ONE) -> World:
    return World(the_grid, [start], rules, quiet_schedule(rules))


def known(world: World, robot: int = 0) -> np.ndarray:
    """bool[H, W]: the cells robot ``robot``'s map knows (what its next observation shows)."""
    return world.observe(robot).local_map != U


# ================================================================================ Bresenham


def test_bresenham_follows_the_protocol_pseudo_code() -> None:
    # (0,0) -> (3,1): dx 3, dy -1, err 2.  visit (0,0); e2 4 >= -1: err 1, x 1 (4 > 3: y stays)
    #   visit (1,0); e2 2: err 0, x 2; 2 <= 3: err 3, y 1.  visit (2,1); e2 6: err 2, x 3.  (3,1)
    assert bresenham(0, 0, 3, 1) == [(0, 0), (1, 0), (2, 1), (3, 1)]
    # (0,0) -> (2,1): err 1; e2 2 >= -1 and 2 <= 2: both step -> (1,1), then (2,1).
    assert bresenham(0, 0, 2, 1) == [(0, 0), (1, 1), (2, 1)]
    # (0,0) -> (4,2), ties at every other step: (1,1), (2,1), (3,2), (4,2).
    assert bresenham(0, 0, 4, 2) == [(0, 0), (1, 1), (2, 1), (3, 2), (4, 2)]
    # Steep: (0,0) -> (1,3): dx 1, dy -3, err -2. e2 -4 < -3: only y; e2 -2: both; e2 -6: y.
    assert bresenham(0, 0, 1, 3) == [(0, 0), (0, 1), (1, 2), (1, 3)]
    # Negative octants use the signs only: the point reflection of (0,0) -> (3,1).
    assert bresenham(0, 0, -3, -1) == [(0, 0), (-1, 0), (-2, -1), (-3, -1)]
    assert bresenham(0, 0, 0, -3) == [(0, 0), (0, -1), (0, -2), (0, -3)]
    assert bresenham(0, 0, 3, -3) == [(0, 0), (1, -1), (2, -2), (3, -3)]
    assert bresenham(5, 7, 5, 7) == [(5, 7)]
    # line_cells speaks (row, col): the line from cell (0,0) to cell (1,3) is bresenham(0,0,3,1).
    assert line_cells((0, 0), (1, 3)) == [(0, 0), (0, 1), (1, 2), (1, 3)]


def test_bresenham_is_not_reversible() -> None:
    # (2,1) -> (0,0): dx 2, sx -1, dy -1, sy -1, err 1. e2 2: both step -> (1,0), then (0,0).
    # So the forward line passes (1,1) and the backward line (1,0): direction matters.
    assert bresenham(2, 1, 0, 0) == [(2, 1), (1, 0), (0, 0)]
    assert bresenham(2, 1, 0, 0)[::-1] != bresenham(0, 0, 2, 1)
    # Straight and diagonal lines have no ties, so they are reversible.
    for a, b in ((4, 0), (0, -4), (3, 3), (-2, 2)):
        assert bresenham(a, b, 0, 0)[::-1] == bresenham(0, 0, a, b)


def test_bresenham_properties_in_every_octant() -> None:
    for a in range(-6, 7):
        for b in range(-6, 7):
            line = bresenham(0, 0, a, b)
            assert line[0] == (0, 0) and line[-1] == (a, b)
            assert len(line) == max(abs(a), abs(b)) + 1
            steps = np.diff(np.array(line), axis=0)
            assert (np.abs(steps).max(axis=1, initial=1) == 1).all()  # king moves, never a stay
            # Mirroring an axis mirrors the line (only the signs enter the algorithm) ...
            assert bresenham(0, 0, -a, b) == [(-x, y) for x, y in line]
            assert bresenham(0, 0, a, -b) == [(x, -y) for x, y in line]
            # ... and moving the start moves the line: it depends on the offset only.
            assert bresenham(3, -2, 3 + a, -2 + b) == [(x + 3, y - 2) for x, y in line]


def test_sight_table_matches_a_brute_force_line_check() -> None:
    rng = np.random.default_rng(20240611)
    truth = (rng.random((7, 9)) < 0.35).astype(np.int8)
    h, w = truth.shape
    for radius in (4, 2):
        table = sight_table(truth, radius)
        expected = np.zeros_like(table)
        for r in range(h):
            for c in range(w):
                for k, (dr, dc) in enumerate(offsets(radius)):
                    rr, cc = r + int(dr), c + int(dc)
                    if not (0 <= rr < h and 0 <= cc < w):
                        continue
                    between = line_cells((r, c), (rr, cc))[1:-1]
                    expected[r * w + c, k] = all(truth[y, x] == 0 for y, x in between)
        np.testing.assert_array_equal(table, expected)


def test_sight_is_drawn_from_the_robot_to_the_cell() -> None:
    # .#.    From (0,0) the line to (1,2) passes (1,1), free: seen.
    # ...    From (1,2) the line to (0,0) passes (0,1), the obstacle: not seen.
    table = sight_table(grid(".#.", "..."), 4)
    assert table[0 * 3 + 0, scan_index(1, 2)]
    assert not table[1 * 3 + 2, scan_index(-1, -2)]


# ================================================================================ sensing


def test_sensing_range_is_chebyshev_four() -> None:
    # A 6x6 empty room, robot in the corner: every cell with max(row, col) <= 4 is seen,
    # row 5 and column 5 (distance 5) are not, the corner (4,4) is.
    world = solo(grid(*["......"] * 6), (0, 0))
    rows, cols = np.indices((6, 6))
    np.testing.assert_array_equal(known(world), np.maximum(rows, cols) <= 4)
    # In a corridor: col 4 seen, col 5 never, even after waiting.
    world = solo(grid("......."), (0, 0))
    step(world, M["stay"])
    assert known(world)[0].tolist() == [True] * 5 + [False] * 2


def test_line_of_sight_and_obstacle_endpoints() -> None:
    # .....   Robot at (1,0). The obstacle (1,2) is seen (nothing strictly between) and recorded
    # ..#..   as an obstacle; (1,3) and (1,4) lie behind it on row 1. The rows above and below:
    # .....   the line to (0,4) is (1,0) (1,1) (0,2) (0,3) (0,4), clear; row 2 is its mirror.
    world = solo(grid(".....", "..#..", "....."), (1, 0))
    assert world.observe(0).local_map.tolist() == [
        [0, 0, 0, 0, 0],
        [0, 0, 1, U, U],
        [0, 0, 0, 0, 0],
    ]


def test_own_cell_is_always_observed() -> None:
    # With p_scan = 1 every other cell fails, every step; the robot's own cell never does, so
    # the robot knows exactly the cells it has stood on: (1,2), then (1,1), then (1,0).
    blind = Condition("blind", p_comm=0.0, p_scan=1.0, p_act=0.0)
    rules = Rules(n_robots=1, t_max=5)
    schedule = make_schedule(np.random.SeedSequence(3), rules, blind)
    world = World(grid("....", "...."), [(1, 2)], rules, schedule)
    visited = np.zeros((2, 4), dtype=bool)
    for _ in range(3):
        visited[world.observe(0).position] = True
        np.testing.assert_array_equal(known(world), visited)
        step(world, M["W"])


def test_scan_failure_hides_one_cell_for_one_step() -> None:
    # A 3x5 room, all within range of (1,1). Offset (0,+2), cell (1,3), fails at step 0 only:
    # exactly that cell is unknown after step 0, and known after step 1's scan.
    # Offset (0,-1), cell (1,0), fails at step 1: it was known already and is not forgotten.
    schedule = quiet_schedule(ONE)
    schedule.scan_fail[0, 0, scan_index(0, 2)] = True
    schedule.scan_fail[1, 0, scan_index(0, -1)] = True
    world = World(grid(".....", ".....", "....."), [(1, 1)], ONE, schedule)
    expected = np.ones((3, 5), dtype=bool)
    expected[1, 3] = False
    np.testing.assert_array_equal(known(world), expected)
    assert world.trajectory().known.tolist() == [14]
    step(world, M["stay"])
    assert known(world).all()
    assert world.trajectory().known.tolist() == [14, 15]


def test_scan_failure_is_per_robot() -> None:
    # Two robots on (0,0) of a 1x9 corridor; only robot 0's scan of (0,1) fails at step 0.
    # The exchange at step 0 fails too, so each map shows its own scan.
    rules = Rules(n_robots=2, t_max=5)
    schedule = quiet_schedule(rules)
    schedule.scan_fail[0, 0, scan_index(0, 1)] = True
    schedule.comm_fail[0, 0] = True
    world = World(grid("........."), [(0, 0), (0, 0)], rules, schedule)
    assert world.observe(0).local_map.tolist()[0] == [0, U, 0, 0, 0, U, U, U, U]
    assert world.observe(1).local_map.tolist()[0] == [0, 0, 0, 0, 0, U, U, U, U]


def test_merging_fills_a_cell_missed_by_a_scan_failure() -> None:
    # As above, but the exchange succeeds: robot 0's missing (0,1) comes from robot 1's map,
    # and the obstacle robot 1 saw at (0,3) arrives as an obstacle.
    rules = Rules(n_robots=2, t_max=5)
    schedule = quiet_schedule(rules)
    schedule.scan_fail[0, 0, scan_index(0, 1)] = True
    schedule.scan_fail[0, 0, scan_index(0, 3)] = True
    world = World(grid("...#.....", "........."), [(0, 0), (0, 0)], rules, schedule)
    assert world.observe(0).local_map.tolist()[0] == [0, 0, 0, 1, U, U, U, U, U]


# ================================================================================ moves


def test_every_move_goes_to_its_neighbour() -> None:
    # A 3x11 room, robot at (1,1): all 8 neighbours are free; the room is too long to be seen
    # at once, so the episode goes on. Cardinal moves cost 1, diagonal sqrt 2.
    room = grid(*["..........."] * 3)
    for m, (dr, dc) in enumerate(MOVES):
        world = solo(room, (1, 1))
        step(world, m)
        traj = world.trajectory()
        assert tuple(traj.positions[1, 0]) == (1 + dr, 1 + dc), MOVE_NAMES[m]
        assert not traj.collisions[1, 0]


def test_diagonal_move_between_two_diagonal_obstacles_is_allowed() -> None:
    # .#........   (0,0) -> SE -> (1,1) squeezes between (0,1) and (1,0).
    # #.........
    world = solo(grid(".#........", "#........."), (0, 0))
    step(world, M["SE"])
    traj = world.trajectory()
    assert tuple(traj.positions[1, 0]) == (1, 1)
    assert not traj.collisions[1, 0]


@pytest.mark.parametrize("move", ["E", "S", "N", "W", "NW", "NE", "SW"])
def test_move_into_an_obstacle_or_off_the_map_is_a_collision(move: str) -> None:
    # From (0,0): E and S are obstacles, N, W, NW, NE, SW leave the map. The robot stays.
    world = solo(grid(".#........", "#........."), (0, 0))
    step(world, M[move])
    traj = world.trajectory()
    assert tuple(traj.positions[1, 0]) == (0, 0)
    assert traj.collisions[1, 0]
    assert not traj.act_failed[1, 0]
    assert episode_metrics(traj, ONE).distance == 0.0


def test_stay_is_not_a_collision() -> None:
    world = solo(grid(".#........", "#........."), (0, 0))
    step(world, M["stay"])
    traj = world.trajectory()
    assert tuple(traj.positions[1, 0]) == (0, 0) and not traj.collisions[1, 0]


# ================================================================================ action failure

# #.......   Robot at (1,1). Its neighbours in MOVES order (N NE E SE S SW W NW):
# ........   (0,1) free, (0,2) free, (1,2) free, (2,2) free, (2,1) #, (2,0) #, (1,0) free, (0,0) #.
# ##......   The free ones, in that order: N, NE, E, SE, W (5 of them).
FAIL_MAP = ("#.......", "........", "##......")


@pytest.mark.parametrize(
    ("u", "landing"),
    [
        (0.0, (0, 1)),  # floor(0.0 * 5) = 0 -> N
        (0.2, (0, 2)),  # floor(1.0) = 1 -> NE (an exact boundary)
        (0.5, (1, 2)),  # floor(2.5) = 2 -> E
        (0.7999, (2, 2)),  # floor(3.9995) = 3 -> SE
        (0.8, (1, 0)),  # floor(4.0) = 4 -> W
        (0.999999, (1, 0)),  # floor(4.999995) = 4 -> W
    ],
)
def test_action_failure_picks_the_free_neighbour_floor_u_times_n(
    u: float, landing: tuple[int, int]
) -> None:
    # The intended move is S, into an obstacle: replaced, so it is no collision.
    schedule = quiet_schedule(ONE)
    schedule.act_fail[1, 0] = True
    schedule.act_choice[1, 0] = u
    world = World(grid(*FAIL_MAP), [(1, 1)], ONE, schedule)
    step(world, M["S"])
    traj = world.trajectory()
    assert tuple(traj.positions[1, 0]) == landing
    assert traj.act_failed[1, 0] and not traj.collisions[1, 0]


def test_stay_is_never_replaced() -> None:
    schedule = quiet_schedule(ONE)
    schedule.act_fail[1, 0] = True
    schedule.act_choice[1, 0] = 0.5
    world = World(grid(*FAIL_MAP), [(1, 1)], ONE, schedule)
    step(world, M["stay"])
    traj = world.trajectory()
    assert tuple(traj.positions[1, 0]) == (1, 1)
    assert not traj.act_failed[1, 0]


def test_a_goal_move_can_be_replaced_too() -> None:
    # Goal (1,3): the planned first move is E; the failure with u = 0 sends the robot N instead.
    schedule = quiet_schedule(ONE)
    schedule.act_fail[1, 0] = True
    world = World(grid(*FAIL_MAP), [(1, 1)], ONE, schedule)
    step(world, Action.to((1, 3)))
    assert tuple(world.trajectory().positions[1, 0]) == (0, 1)


def test_action_failure_without_a_free_neighbour_stays() -> None:
    # ###   The only free cell has no free neighbour. All 9 cells are explorable and all are
    # #.#   seen at once, so a scan failure of (0,1) at step 0 keeps the episode going.
    # ###   At step 1 the intended E fails: there is nowhere to go, the robot stays; no
    #       collision (the move E itself would have been one).
    schedule = quiet_schedule(ONE)
    schedule.scan_fail[0, 0, scan_index(-1, 0)] = True
    schedule.act_fail[1, 0] = True
    world = World(grid("###", "#.#", "###"), [(1, 1)], ONE, schedule)
    assert world.trajectory().known.tolist() == [8] and not world.done
    step(world, M["E"])
    traj = world.trajectory()
    assert tuple(traj.positions[1, 0]) == (1, 1)
    assert traj.act_failed[1, 0] and not traj.collisions[1, 0]
    assert world.done and traj.known.tolist() == [8, 9]


def test_action_failure_row_zero_is_unused() -> None:
    # Nothing moves at step 0: a failure drawn in row 0 changes nothing.
    schedule = quiet_schedule(ONE)
    schedule.act_fail[0, 0] = True
    world = World(grid(*FAIL_MAP), [(1, 1)], ONE, schedule)
    traj = world.trajectory()
    assert tuple(traj.positions[0, 0]) == (1, 1) and not traj.act_failed[0, 0]


# ================================================================================ goal actions


def test_goal_path_uses_only_cells_the_robot_knows_free() -> None:
    # A 3x9 room, robot at (1,0), goal (1,2). The ground-truth shortest path is E, E.
    room = grid(*["........."] * 3)
    world = solo(room, (1, 0))
    step(world, Action.to((1, 2)))
    assert tuple(world.trajectory().positions[1, 0]) == (1, 1)
    # Now (1,1) is hidden by a scan failure at step 0: the shortcut through an unknown cell is
    # not taken; the robot goes round, NE to (0,1) or SE to (2,1) (2 sqrt 2 > 2 but known).
    schedule = quiet_schedule(ONE)
    schedule.scan_fail[0, 0, scan_index(0, 1)] = True
    world = World(room, [(1, 0)], ONE, schedule)
    assert world.observe(0).local_map[1, 1] == U
    step(world, Action.to((1, 2)))
    assert tuple(world.trajectory().positions[1, 0]) in {(0, 1), (2, 1)}
    assert not world.observe(0).goal_unreachable


def test_unknown_goal_is_an_unreachable_stay() -> None:
    # 1x7 corridor from (0,0): cols 5 and 6 are unknown. The flag lasts one observation.
    world = solo(grid("......."), (0, 0))
    assert not world.observe(0).goal_unreachable
    step(world, Action.to((0, 6)))
    traj = world.trajectory()
    assert tuple(traj.positions[1, 0]) == (0, 0) and traj.goal_unreachable[1, 0]
    obs = world.observe(0)
    assert obs.step == 2 and obs.goal_unreachable
    step(world, M["E"])
    assert not world.observe(0).goal_unreachable


def test_obstacle_goal_is_an_unreachable_stay() -> None:
    # ...#...   The obstacle (0,3) is seen from (0,0) and known to be an obstacle.
    # .......
    world = solo(grid("...#...", "......."), (0, 0))
    assert world.observe(0).local_map[0, 3] == 1
    step(world, Action.to((0, 3)))
    assert tuple(world.trajectory().positions[1, 0]) == (0, 0)
    assert world.observe(0).goal_unreachable


def test_goal_without_a_known_free_path_is_an_unreachable_stay() -> None:
    # 1x7 corridor; (0,2) is missed at step 0, so the known-free goal (0,4) is cut off.
    # At step 1 the robot stays and scans (0,2); at step 2 the same goal is reachable.
    schedule = quiet_schedule(ONE)
    schedule.scan_fail[0, 0, scan_index(0, 2)] = True
    world = World(grid("......."), [(0, 0)], ONE, schedule)
    assert world.observe(0).local_map[0].tolist() == [0, 0, U, 0, 0, U, U]
    step(world, Action.to((0, 4)))
    assert tuple(world.trajectory().positions[1, 0]) == (0, 0)
    assert world.observe(0).goal_unreachable
    step(world, Action.to((0, 4)))
    assert tuple(world.trajectory().positions[2, 0]) == (0, 1)
    assert not world.observe(0).goal_unreachable
    assert world.trajectory().goal_unreachable[:, 0].tolist() == [False, True, False]


def test_goal_on_own_cell_is_a_stay() -> None:
    world = solo(grid("......."), (0, 0))
    step(world, Action.to((0, 0)))
    traj = world.trajectory()
    assert tuple(traj.positions[1, 0]) == (0, 0)
    assert not traj.goal_unreachable[1, 0] and not traj.collisions[1, 0]
    assert not world.observe(0).goal_unreachable


# ================================================================================ communication

TWO = Rules(n_robots=2, t_max=20)


def in_range_at_placement(the_grid: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    world = World(the_grid, [a, b], TWO, quiet_schedule(TWO))
    return bool(world.trajectory().in_range[0] & 1)


def test_communication_range_is_chebyshev_four() -> None:
    corridor = grid("..........")
    assert in_range_at_placement(corridor, (0, 0), (0, 4))
    assert not in_range_at_placement(corridor, (0, 0), (0, 5))
    room = grid(*["......"] * 6)
    assert in_range_at_placement(room, (0, 0), (4, 4))
    assert not in_range_at_placement(room, (0, 0), (4, 5))
    assert in_range_at_placement(room, (2, 2), (2, 2))  # robots may share a cell


def test_communication_needs_line_of_sight() -> None:
    # ..#..   (0,0)-(0,4) along row 0 passes the obstacle (0,2): not in range.
    # .....   (0,0)-(1,4): the line is (0,0) (0,1) (1,2) (1,3) (1,4), clear: in range.
    walled = grid("..#..", ".....")
    assert not in_range_at_placement(walled, (0, 0), (0, 4))
    assert in_range_at_placement(walled, (0, 0), (1, 4))
    # Out of range means no exchange: robot 1 at (0,4) never learns robot 0's cell (0,0) ...
    world = World(walled, [(0, 0), (0, 4)], TWO, quiet_schedule(TWO))
    assert world.trajectory().exchanged[0] == 0
    assert world.observe(1).teammate_positions[0] is None
    # (robot 1 cannot see (0,0) itself: the line from (0,4) passes (0,2).)
    assert world.observe(1).local_map[0, 0] == U


def test_communication_line_goes_from_the_lower_id_to_the_higher() -> None:
    # .#.   The line (0,0) -> (1,2) passes (1,1), free; the line (1,2) -> (0,0) passes (0,1),
    # ...   the obstacle. So the pair is in range exactly when robot 0 is the one at (0,0).
    g = grid(".#.", "...")
    assert in_range_at_placement(g, (0, 0), (1, 2))
    assert not in_range_at_placement(g, (1, 2), (0, 0))


def test_failed_attempt_takes_both_radios_down_for_seven_steps() -> None:
    # Four robots side by side in a 1x12 corridor (all pairs in range), staying.
    # Pair (0,1) fails at step 2: robots 0 and 1 are down at steps 2..8 (2 and the next 6)
    # and exchange with nobody; pair (2,3) goes on; from step 9 everyone exchanges again.
    # A failure drawn for pair (0,2) at step 4 is never drawn: robot 0's radio is down.
    rules = Rules(n_robots=4, t_max=12)
    schedule = quiet_schedule(rules)
    schedule.comm_fail[2, pair_index(rules, 0, 1)] = True
    schedule.comm_fail[4, pair_index(rules, 0, 2)] = True
    world = World(grid("............"), [(0, 0), (0, 1), (0, 2), (0, 3)], rules, schedule)
    traj, _, scripted = play_scripted(world, [], [], [], [])
    everyone, only_23 = 0b111111, 1 << pair_index(rules, 2, 3)
    assert traj.in_range.tolist() == [everyone] * 13
    assert traj.exchanged.tolist() == [everyone] * 2 + [only_23] * 7 + [everyone] * 4
    assert traj.attempt_failed.tolist() == [0, 0, 1 << pair_index(rules, 0, 1)] + [0] * 10
    # Observation of step 3 shows step 2's exchanges.
    obs3 = [p.seen[2] for p in scripted.policies]
    assert [o.exchanged_with for o in obs3] == [(), (), (3,), (2,)]
    assert scripted.policies[0].seen[9].exchanged_with == (1, 2, 3)  # step 9's, seen at 10


def test_failure_at_placement_counts_from_step_zero() -> None:
    # Pair (0,1) fails at step 0: radios down at steps 0..6, the first exchange is at step 7.
    rules = Rules(n_robots=2, t_max=9)
    schedule = quiet_schedule(rules)
    schedule.comm_fail[0, 0] = True
    world = World(grid("..........."), [(0, 0), (0, 1)], rules, schedule)
    traj, _, _ = play_scripted(world, [], [])
    assert traj.exchanged.tolist() == [0] * 7 + [1] * 3
    assert traj.attempt_failed.tolist() == [1] + [0] * 9


def test_exchange_is_single_hop_and_teammates_learn_positions() -> None:
    # A 1x16 corridor, robots A=0 at col 0, B=1 at col 4, C=2 at col 8.
    # Step 0 scans: A 0..4, B 0..8, C 4..12. Pairs (A,B) and (B,C) at distance 4 are in
    # range, (A,C) at 8 is not. A gets B's pre-exchange map, 0..8, but not C's 9..12.
    rules = Rules(n_robots=3, t_max=10)
    world = World(grid("................"), [(0, 0), (0, 4), (0, 8)], rules, quiet_schedule(rules))
    cols = np.arange(16)
    assert (known(world, 0)[0] == (cols <= 8)).all()
    assert (known(world, 1)[0] == (cols <= 12)).all()
    assert (known(world, 2)[0] == (cols <= 12)).all()
    a = world.observe(0)
    assert a.teammate_positions == ((0, 0), (0, 4), None)
    assert a.teammate_seen_at == (0, 0, -1)
    assert world.observe(1).teammate_positions == ((0, 0), (0, 4), (0, 8))
    # Step 1, everyone stays: A now gets B's map, which holds C's cells since step 0.
    step(world, M["stay"], M["stay"], M["stay"])
    assert (known(world, 0)[0] == (cols <= 12)).all()
    # Step 2: B moves E to col 5; A-B at distance 5 is out of range, B-C at 3 in range.
    step(world, M["stay"], M["E"], M["stay"])
    a, c = world.observe(0), world.observe(2)
    assert a.teammate_positions[1] == (0, 4) and a.teammate_seen_at[1] == 1  # last known
    assert c.teammate_positions[1] == (0, 5) and c.teammate_seen_at[1] == 2
    # Positions are not relayed: C never exchanged with A, so it does not know where A is.
    assert c.teammate_positions[0] is None and c.teammate_seen_at[0] == -1
    assert a.teammate_seen_at[0] == 2  # own entry: the current step


def test_messages_go_through_successful_exchanges_only() -> None:
    # The same chain A-B-C. At step 1 everyone sends; the step's exchanges are (A,B) and (B,C).
    rules = Rules(n_robots=3, t_max=10)
    schedule = quiet_schedule(rules)
    schedule.comm_fail[2, pair_index(rules, 0, 1)] = True
    world = World(grid("................"), [(0, 0), (0, 4), (0, 8)], rules, schedule)
    step(
        world,
        Action.stay({"from": 0}),
        Action.stay({"list": [1, 2]}),
        Action.stay({"from": 2}),
    )
    a, b, c = (world.observe(i) for i in range(3))
    assert dict(a.messages) == {1: {"list": [1, 2]}}  # single hop: nothing from C
    assert dict(b.messages) == {0: {"from": 0}, 2: {"from": 2}}
    assert dict(c.messages) == {1: {"list": [1, 2]}}
    assert (a.exchanged_with, b.exchanged_with, c.exchanged_with) == ((1,), (0, 2), (1,))
    assert world.trajectory().messages.tolist() == [0, 4]
    # Decoded separately for each receiver: A's copy is A's alone.
    a.messages[1]["list"].append(99)
    assert c.messages[1] == {"list": [1, 2]}
    assert world.observe(2).messages[1] == {"list": [1, 2]}
    with pytest.raises(TypeError):
        a.messages[5] = "forged"  # type: ignore[index]
    # Step 2: pair (A,B) fails, so A and B are down and exchange with nobody: no message at all.
    step(world, Action.stay("a"), Action.stay("b"), Action.stay("c"))
    assert all(not world.observe(i).messages for i in range(3))
    assert world.trajectory().messages.tolist() == [0, 4, 0]


CHAIN = ("................", [(0, 0), (0, 4), (0, 8)])


@pytest.mark.parametrize(
    ("message", "reason"),
    [
        ("a" * 1023, "1025 bytes, over the 1024-byte limit"),  # '"' + 1023 + '"'
        ({1, 2}, "not JSON-serialisable"),
        (float("nan"), "not JSON-serialisable"),
    ],
)
def test_bad_message_ends_the_episode_naming_robot_and_step(message: object, reason: str) -> None:
    rules = Rules(n_robots=3, t_max=10)
    scripts = [[], [M["stay"], Action.stay(message)], []]
    result, _ = run_scripted_episode(grid(CHAIN[0]), CHAIN[1], rules, scripts)
    assert result.error is not None
    assert "robot 1 at step 2" in result.error and reason in result.error
    assert result.trajectory.steps == 1  # step 2 was never played


def test_message_of_exactly_one_kib_is_delivered() -> None:
    rules = Rules(n_robots=3, t_max=3)
    text = "a" * 1022  # JSON '"aaa...a"' is 1024 bytes
    scripts = [[], [Action.stay(text)], []]
    result, team = run_scripted_episode(grid(CHAIN[0]), CHAIN[1], rules, scripts)
    assert result.error is None
    assert team.policies[0].seen[1].messages == {1: text}


# ================================================================================ coverage


def test_explorable_cells_are_free_cells_and_obstacles_next_to_them() -> None:
    # .....   The centre (2,2) is an obstacle with only obstacles around it: not explorable.
    # .###.   Every other obstacle touches the free ring, at least diagonally.
    # .###.
    # .###.
    # .....
    ring = grid(".....", ".###.", ".###.", ".###.", ".....")
    expected = np.ones((5, 5), dtype=bool)
    expected[2, 2] = False
    np.testing.assert_array_equal(explorable_mask(ring), expected)
    # ##.     (0,0) touches only obstacles; (1,1) touches the free (2,2) diagonally.
    # ##.
    # ...
    corner = grid("##.", "##.", "...")
    assert explorable_mask(corner).tolist() == [
        [False, True, True],
        [True, True, True],
        [True, True, True],
    ]


def test_episode_ends_when_every_explorable_cell_is_known() -> None:
    # The ring map, one robot walking round it. The centre is never seen (every line to it
    # crosses the block), yet coverage reaches 1: it is not explorable. The walk passes next to
    # every other block cell, so the episode ends within 16 steps, at the first step the team
    # knows all 24 explorable cells.
    ring = grid(".....", ".###.", ".###.", ".###.", ".....")
    rules = Rules(n_robots=1, t_max=30)
    world = World(ring, [(0, 0)], rules, quiet_schedule(rules))
    assert world.n_explorable == 24
    walk = [M["E"]] * 4 + [M["S"]] * 4 + [M["W"]] * 4 + [M["N"]] * 4
    traj, error, _ = play_scripted(world, walk)
    assert error is None and world.done
    assert traj.steps <= 16
    assert traj.known[-1] == 24 and traj.known[-2] < 24
    assert world.coverage == 1.0
    assert world.observe(0).local_map[2, 2] == U


def test_episode_at_t_max_is_incomplete() -> None:
    rules = Rules(n_robots=1, t_max=3)
    world = World(grid("............"), [(0, 0)], rules, quiet_schedule(rules))
    traj, error, _ = play_scripted(world, [])
    assert error is None and world.done
    assert traj.steps == 3 and traj.known[-1] == 5 < world.n_explorable == 12
    with pytest.raises(RuntimeError, match="over"):
        step(world, M["stay"])


# ================================================================================ step 0


def test_step_zero_places_scans_and_exchanges_before_any_action() -> None:
    # Two robots in a 1x12 corridor at cols 0 and 3: robot 0 sees 0..4, robot 1 sees 0..7;
    # they exchange at step 0, so the first observation (step 1) already shows 0..7 for both.
    rules = Rules(n_robots=2, t_max=5)
    world = World(grid("............"), [(0, 0), (0, 3)], rules, quiet_schedule(rules))
    assert world.step == 0
    traj = world.trajectory()
    assert traj.steps == 0
    assert traj.positions[0].tolist() == [[0, 0], [0, 3]]
    assert traj.known.tolist() == [8]
    assert (traj.in_range[0], traj.exchanged[0]) == (1, 1)
    obs = world.observe(0)
    assert obs.step == 1 and obs.position == (0, 0)
    assert known(world, 0)[0].tolist() == [True] * 8 + [False] * 4
    assert obs.teammate_positions == ((0, 0), (0, 3)) and obs.teammate_seen_at == (0, 0)
    assert obs.exchanged_with == (1,) and not obs.messages
    _, _, team = play_scripted(world, [], [])
    assert [o.step for o in team.policies[0].seen] == [1, 2, 3, 4, 5]


# ================================================================================ maps


def test_check_map_rejects_what_the_protocol_forbids() -> None:
    with pytest.raises(MapError, match="one 8-connected component, found 2"):
        check_map(grid("..#.."))
    with pytest.raises(MapError, match="is an obstacle"):
        check_map(grid("....", ".#.."), [(1, 1)])
    with pytest.raises(MapError, match="outside"):
        check_map(grid("...."), [(1, 0)])
    with pytest.raises(MapError, match="only 0"):
        check_map(np.array([[0, 2], [0, 0]]))
    with pytest.raises(MapError, match="found 0"):
        check_map(grid("##", "##"))
    with pytest.raises(MapError):
        World(grid("..#.."), [(0, 0)], ONE, quiet_schedule(ONE))


def test_diagonal_gap_connects() -> None:
    # .#   (0,0) and (1,1) touch diagonally: one component, and a valid map.
    # #.
    diagonal = grid(".#", "#.")
    check_map(diagonal, [(0, 0), (1, 1)])
    assert free_components(diagonal).max() == 1


# ================================================================================ schedules

RULES = Rules(t_max=30)
COND = Condition("test", p_comm=0.3, p_scan=0.2, p_act=0.2)


def test_schedule_is_a_function_of_its_seed() -> None:
    key = EpisodeKey("test", 2, 1, 3, 0)
    seed = key.schedule_seed(11)
    first = make_schedule(seed, RULES, COND).digest()
    # The same seed object again (a reused spec), and a fresh copy of it: the same schedule.
    assert make_schedule(seed, RULES, COND).digest() == first
    assert make_schedule(key.schedule_seed(11), RULES, COND).digest() == first


def test_schedules_of_different_episodes_differ() -> None:
    base = EpisodeKey("test", 2, 1, 3, 0)
    keys = [
        base,
        EpisodeKey("train", 2, 1, 3, 0),
        EpisodeKey("test", 3, 1, 3, 0),
        EpisodeKey("test", 2, 2, 3, 0),
        EpisodeKey("test", 2, 1, 0, 0),
        EpisodeKey("test", 2, 1, 3, 1),
    ]
    digests = {make_schedule(k.schedule_seed(11), RULES, COND).digest() for k in keys}
    digests.add(make_schedule(base.schedule_seed(12), RULES, COND).digest())
    assert len(digests) == len(keys) + 1


def test_schedule_draws_do_not_depend_on_t_max() -> None:
    # Row t of every array is the same whether the schedule covers 50 steps or 300.
    seed = EpisodeKey("test", 0, 0, 0, 0).schedule_seed(5)
    short = make_schedule(seed, Rules(), COND, t_max=50)
    long = make_schedule(seed, Rules(), COND, t_max=300)
    for name in ("act_fail", "act_choice", "scan_fail", "comm_fail"):
        a, b = getattr(short, name), getattr(long, name)
        assert len(a) == 51 and len(b) == 301
        np.testing.assert_array_equal(a, b[:51], err_msg=name)


def test_schedule_shapes_and_exemptions() -> None:
    rules = Rules(t_max=40)
    always = Condition("always", p_comm=1.0, p_scan=1.0, p_act=1.0)
    s = make_schedule(np.random.SeedSequence(1), rules, always)
    k = (2 * rules.sensor_range + 1) ** 2
    assert s.act_fail.shape == (41, 3) and s.act_choice.shape == (41, 3)
    assert s.scan_fail.shape == (41, 3, k) and s.comm_fail.shape == (41, 3)
    assert not s.act_fail[0].any() and s.act_fail[1:].all()  # row 0: nothing moves
    assert not s.scan_fail[:, :, scan_index(0, 0)].any()  # the centre never fails
    assert s.scan_fail.sum() == 41 * 3 * (k - 1) and s.comm_fail.all()
    assert ((s.act_choice >= 0) & (s.act_choice < 1)).all()
    never = make_schedule(np.random.SeedSequence(1), rules, QUIET)
    assert not (never.act_fail.any() or never.scan_fail.any() or never.comm_fail.any())


# ================================================================================ determinism


class Wanderer:
    """A policy with every source of variation: its own generator, goals, moves and messages."""

    def __init__(self, ctx: RobotContext) -> None:
        self.rng = ctx.rng

    def act(self, obs: Observation) -> Action:
        note = {"t": obs.step, "heard": sorted(obs.messages)}
        if self.rng.random() < 0.5:
            target = nearest_frontier(obs.local_map, obs.position)
            if target is not None:
                return Action.to(target, note)
        return Action(move=int(self.rng.integers(9)), message=note)


def test_the_same_episode_twice_is_identical() -> None:
    rng = np.random.default_rng(7)
    starts = ((0, 0), (1, 0), (0, 1))
    the_grid, _, _ = generate_cluttered(rng, (10, 10), (0.3, 0.35), starts)
    key = EpisodeKey("test", 0, 2, 0, 0)
    spec = EpisodeSpec(
        grid=the_grid,
        starts=starts,
        rules=Rules(t_max=60),
        condition=Condition("comm-50", p_comm=0.5),
        schedule_seed=key.schedule_seed(1),
        policy_seeds=tuple(key.policy_seed(1, i) for i in range(3)),
    )
    first = run_episode(Wanderer, spec)
    again = run_episode(Wanderer, spec)  # the same spec object, run again
    assert first.error is None
    assert first.trajectory.digest() == again.trajectory.digest()
    fresh = EpisodeSpec(
        grid=the_grid.copy(),
        starts=starts,
        rules=Rules(t_max=60),
        condition=Condition("comm-50", p_comm=0.5),
        schedule_seed=key.schedule_seed(1),
        policy_seeds=tuple(key.policy_seed(1, i) for i in range(3)),
    )
    assert run_episode(Wanderer, fresh).trajectory.digest() == first.trajectory.digest()
    # Something did happen: moves, failures and exchanges.
    traj = first.trajectory
    assert traj.positions[:, :, :].std() > 0 and traj.attempt_failed.any() and traj.exchanged.any()
