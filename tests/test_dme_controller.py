"""DME-DRL's decision loop and networks, and the defects of the original code, each fixed."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from benchmark.api.geometry import sight_table
from benchmark.api.planning import is_frontier
from benchmark.api.policy import Action, Observation, PolicyError
from benchmark.dataset import load_dataset
from benchmark.dme_drl.controller import DMEController, n_extras
from benchmark.dme_drl.features import HISTORY, SELF, DecisionInputs, frame
from benchmark.dme_drl.model import Actor, initialise, to_planes
from benchmark.dme_drl.sectors import sector_targets
from benchmark.envs.exploration import ExplorationEnv
from benchmark.sim.episode import make_world


def _obs(local: np.ndarray, position=(5, 5), step=1, exchanged=(), unreachable=False,
         teammates=None) -> Observation:  # fmt: skip
    return Observation(
        robot=0, step=step, position=position, local_map=local,
        teammate_positions=teammates or (position, None, None),
        teammate_seen_at=(step, -1, -1), messages={}, exchanged_with=tuple(exchanged),
        goal_unreachable=unreachable,
    )  # fmt: skip


def _room() -> np.ndarray:
    m = np.full((11, 11), -1, dtype=np.int8)
    m[2:9, 2:9] = 0
    return m


class Recorder:
    """A chooser that takes the first allowed direction and records every call."""

    def __init__(self) -> None:
        self.calls: list[DecisionInputs] = []

    def __call__(self, inputs: DecisionInputs) -> int:
        self.calls.append(inputs)
        return int(np.flatnonzero(inputs.mask)[0])


def test_the_robot_holds_its_target_until_a_reason_to_decide_again() -> None:
    choose = Recorder()
    robot = DMEController((11, 11), choose)
    local = _room()
    first = robot.act(_obs(local))
    assert len(choose.calls) == 1 and first.goal is not None
    target = first.goal
    targets, _ = sector_targets(local, (5, 5))
    assert target == targets[int(np.flatnonzero(choose.calls[0].mask)[0])]
    # Same map, robot moved one cell: it holds.
    assert robot.act(_obs(local, (5, 4), step=2)).goal == target
    assert len(choose.calls) == 1
    # Unreachable: decide again.
    robot.act(_obs(local, (5, 4), step=3, unreachable=True))
    assert len(choose.calls) == 2
    # The target stops being a frontier (its neighbours become known): decide again.
    held = robot.target
    assert held is not None
    known = local.copy()
    known[max(held[0] - 1, 0) : held[0] + 2, max(held[1] - 1, 0) : held[1] + 2] = 0
    assert not is_frontier(known, held)
    robot.act(_obs(known, (5, 4), step=4))
    assert len(choose.calls) == 3
    # Reached: decide again.
    robot.act(_obs(known, robot.target, step=5))
    assert len(choose.calls) == 4


def test_meeting_a_new_teammate_triggers_a_decision_but_staying_together_does_not() -> None:
    choose = Recorder()
    robot = DMEController((11, 11), choose)
    local = _room()
    robot.act(_obs(local))
    robot.act(_obs(local, (5, 4), step=2, exchanged=(1,)))
    assert len(choose.calls) == 2
    # Still exchanging with robot 1 every step: no new decision for it.
    robot.act(_obs(local, (5, 3), step=3, exchanged=(1,)))
    assert len(choose.calls) == 2
    # Robot 2 appears: a new teammate since the last decision.
    robot.act(_obs(local, (5, 3), step=4, exchanged=(1, 2)))
    assert len(choose.calls) == 3


def test_the_history_holds_the_last_six_decision_frames() -> None:
    choose = Recorder()
    robot = DMEController((11, 11), choose)
    local = _room()
    for step in range(1, 9):
        robot.act(_obs(local, (5, 5), step=step, unreachable=True))
    first, last = choose.calls[0], choose.calls[-1]
    assert first.frames.shape == (HISTORY, 11, 11)
    assert (first.frames[:-1] == -1).all()  # before six decisions: all-unknown frames
    assert (last.frames != -1).any(axis=(1, 2)).all()
    assert last.frames[-1][5, 5] == SELF


def test_a_chooser_that_picks_a_masked_direction_is_an_error() -> None:
    local = np.zeros((9, 9), dtype=np.int8)
    local[0, :] = -1
    robot = DMEController((9, 9), lambda inputs: 4)  # south: nothing there
    with pytest.raises(ValueError, match="allowed"):
        robot.act(_obs(local, (8, 4)))


def test_nothing_to_explore_on_its_own_map_is_a_stay_and_a_new_decision_next_step() -> None:
    choose = Recorder()
    robot = DMEController((9, 9), choose)
    known = np.zeros((9, 9), dtype=np.int8)
    assert robot.act(_obs(known, (4, 4))) == Action.stay()
    assert choose.calls == [] and robot.target is None


# ---------------------------------------------------------------- the original code's defects


def test_inputs_are_normalised_planes_not_raw_cell_codes() -> None:
    local = _room()
    local[3, 3] = 1
    f = frame(_obs(local))
    planes = to_planes(torch.from_numpy(f))
    assert set(torch.unique(planes).tolist()) <= {0.0, 1.0}
    free, obstacle, own = planes
    assert obstacle[3, 3] == 1 and free[3, 3] == 0
    assert own[5, 5] == 1 and own.sum() == 1 and free[5, 5] == 1
    assert (planes[:, 0, 0] == 0).all()  # unknown: no plane set


def test_the_lstm_starts_from_the_same_state_on_every_forward_pass() -> None:
    g = torch.Generator().manual_seed(3)
    actor = Actor(n_extras(3, True), 32)
    initialise(actor, g)
    frames = torch.randint(-1, 3, (4, HISTORY, 20, 20), generator=g).to(torch.int8)
    extras = torch.rand((4, n_extras(3, True)), generator=g)
    first = actor(frames, extras)
    torch.manual_seed(12345)  # the global generator must play no part
    torch.rand(100)
    assert torch.equal(first, actor(frames, extras))


def test_initial_weights_come_from_the_generator_passed_in() -> None:
    def weights(seed: int) -> list[torch.Tensor]:
        actor = Actor(6, 16)
        initialise(actor, torch.Generator().manual_seed(seed))
        return [p.detach().clone() for p in actor.parameters()]

    torch.manual_seed(0)
    a = weights(1)
    torch.manual_seed(99)
    assert all(torch.equal(x, y) for x, y in zip(a, weights(1), strict=True))
    assert not all(torch.equal(x, y) for x, y in zip(a, weights(2), strict=True))


def test_robots_maps_stay_separate_arrays_after_exchanging() -> None:
    env = ExplorationEnv("usar-v1", conditions=["comm-100"])
    env.reset(seed=4, options={"map": 0, "start": "top-left"})
    world = env._require_world()
    exchanged_once = False
    while env.agents:
        env.step({a: int(np.random.default_rng(env._require_world().step).integers(9))
                  for a in env.agents})  # fmt: skip
        maps = world._maps
        exchanged_once |= bool(world.trajectory().exchanged[-1])
        for i in range(len(maps)):
            for j in range(i + 1, len(maps)):
                assert not np.shares_memory(maps[i], maps[j])
        if world.step > 60:
            break
    assert exchanged_once


def test_targets_come_from_the_robots_own_map_not_the_ground_truth() -> None:
    """Two worlds that differ only where no robot has looked give the same decisions."""
    ds = load_dataset("usar-v1")
    key = ds.episode_keys("train")[40]
    spec = ds.episode(key)
    world = make_world(spec)
    unseen = np.ones(spec.grid.shape, dtype=bool)
    for robot in range(ds.rules.n_robots):
        unseen &= world.observe(robot).local_map == -1
    altered = spec.grid.copy()
    altered[unseen] = 0  # every cell no robot knows becomes free
    assert not np.array_equal(altered, spec.grid)
    other = dataclasses.replace(
        spec, grid=altered, sight=sight_table(altered, ds.rules.sensor_range),
        schedule_digest=None,
    )  # fmt: skip
    decisions = []
    for s in (spec, other):
        w = make_world(s)
        chooser = Recorder()
        robot = DMEController(spec.grid.shape, chooser)
        goal = robot.act(w.observe(0)).goal
        decisions.append((goal, chooser.calls[0].mask.tolist(), chooser.calls[0].frames.tobytes()))
    assert decisions[0] == decisions[1]


def test_the_env_routes_protocol_goal_actions_and_checks_them() -> None:
    env = ExplorationEnv("usar-v1", conditions=["comm-100"])
    env.reset(seed=2, options={"map": 1, "start": "top-left"})
    start = env.observe_robot(0).position
    goal = (start[0] + 1, start[1] + 1)
    env.step({"robot_0": Action.to(goal), "robot_1": 0, "robot_2": 0})
    moved = env.observe_robot(0).position
    assert moved != start or env.observe_robot(0).goal_unreachable
    with pytest.raises(PolicyError, match="outside"):
        env.step({"robot_0": Action.to((500, 0))})
