"""What a policy may return, and what the world accepts as a schedule."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import grid, quiet_schedule, scan_index

from benchmark.api.policy import Action, PolicyError, check_action
from benchmark.api.protocol import Rules
from benchmark.sim.world import World

SHAPE = (5, 5)


@pytest.mark.parametrize(
    ("action", "reason"),
    [
        ("N", "not an Action"),
        (Action(move=True), "not an int"),
        (Action(move=9), "not in 0..8"),
        (Action(move=-1), "not in 0..8"),
        (Action(move=1.0), "not an int"),  # type: ignore[arg-type]
        (Action(move=2, goal=(1, 1)), "not both"),
        (Action(goal=(1, True)), "pair of ints"),  # type: ignore[arg-type]
        (Action(goal=[1, 1]), "pair of ints"),  # type: ignore[arg-type]
        (Action(goal=(5, 0)), "outside the 5x5 map"),
        (Action(goal=(0, -1)), "outside the 5x5 map"),
    ],
)
def test_nonsense_actions_are_errors_naming_robot_step_and_reason(action: object, reason: str):
    with pytest.raises(PolicyError, match=reason) as info:
        check_action(action, SHAPE, robot=2, step=7)
    assert str(info.value).startswith("robot 2 at step 7:")


def test_valid_actions_pass_unchanged() -> None:
    for action in (Action(move=0), Action(move=np.int64(8)), Action.to((4, 4)), Action.stay()):
        assert check_action(action, SHAPE, 0, 1) is action


def test_world_refuses_a_schedule_made_for_other_rules() -> None:
    world_map = grid(".....", ".....", ".....")
    starts = ((0, 0), (0, 1), (0, 2))
    with pytest.raises(ValueError, match="scan_fail"):
        World(world_map, starts, Rules(t_max=5), quiet_schedule(Rules(t_max=5, sensor_range=3)))
    with pytest.raises(ValueError, match="act_fail"):
        World(world_map, starts, Rules(t_max=5), quiet_schedule(Rules(t_max=4)))
    with pytest.raises(ValueError, match="act_fail"):
        World(world_map, starts[:2], Rules(t_max=5, n_robots=2), quiet_schedule(Rules(t_max=5)))


def test_own_cell_is_recorded_even_if_a_schedule_fails_it() -> None:
    rules = Rules(t_max=3)
    schedule = quiet_schedule(rules)
    schedule.scan_fail[:, :, :] = True  # every cell fails, the centre included
    assert schedule.scan_fail[0, 0, scan_index(0, 0)]
    world = World(grid("....."), ((0, 0), (0, 2), (0, 4)), rules, schedule)
    # Each robot records only its own cell; the step-0 exchange (all in range) merges the three.
    for robot in range(3):
        obs = world.observe(robot)
        assert len(obs.exchanged_with) == 2
        assert sorted(zip(*np.nonzero(obs.local_map != -1), strict=True)) == [
            (0, 0),
            (0, 2),
            (0, 4),
        ]


def test_large_clutter_fills_enclaves_and_stays_valid() -> None:
    from benchmark.api.protocol import START_CORNERS, corner_starts
    from benchmark.sim.maps import check_map, free_components, generate_cluttered

    keep = [c for corner in START_CORNERS for c in corner_starts(60, 60, corner)]
    rng = np.random.default_rng(3)
    grid_, density, _ = generate_cluttered(rng, (60, 60), (0.3, 0.4), keep, fill_enclaves=True)
    check_map(grid_, keep)
    assert free_components(grid_).max() == 1
    # Filling adds only the few walled-in cells: the density stays close to the one drawn.
    assert density <= grid_.mean() < density + 0.03
