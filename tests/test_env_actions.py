"""Actions handed to the environment: every accepted form plays the same move, anything else is
a ValueError naming the agent and the value, and the simulator itself refuses indices its
compiled kernels would read outside their tables."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.api.policy import Action
from benchmark.dataset import load_dataset
from benchmark.envs import ExplorationEnv

DS = load_dataset("usar-v1")
OPTIONS = {"map": 0, "condition": "comm-100", "start": "top-left"}


def _positions_after(action: object, steps: int = 3) -> list[tuple[int, int]]:
    env = ExplorationEnv(DS)
    env.reset(seed=1, options=OPTIONS)
    out = []
    for _ in range(steps):
        obs, *_ = env.step({"robot_0": action})
        out.append(tuple(obs["robot_0"]["position"].tolist()))
    return out


@pytest.mark.parametrize(
    "action",
    [
        np.int64(4),
        np.int32(4),
        np.uint8(4),
        np.array(4),
        np.array([4]),
        np.array([4], np.int8),
        Action(4),
    ],
    ids=["int64", "int32", "uint8", "0-d", "shape-1", "shape-1-int8", "Action"],
)
def test_numpy_integers_arrays_and_protocol_actions_play_the_same_move(action: object) -> None:
    assert _positions_after(action) == _positions_after(4)


def test_a_goal_action_is_routed_by_the_simulator_and_a_left_out_agent_stays() -> None:
    env = ExplorationEnv(DS)
    obs, _ = env.reset(seed=1, options=OPTIONS)
    start = {a: tuple(o["position"].tolist()) for a, o in obs.items()}
    free = np.argwhere(obs["robot_0"]["local_map"] == 0)
    goal = max(free.tolist(), key=lambda cell: cell[0] + cell[1])  # far from the top-left start
    obs, *_ = env.step({"robot_0": Action.to((goal[0], goal[1]))})
    assert tuple(obs["robot_0"]["position"].tolist()) != start["robot_0"]
    assert tuple(obs["robot_1"]["position"].tolist()) == start["robot_1"]


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (9, "robot_1: action 9 is not a move in 0..8"),
        (1000, "robot_1: action 1000 is not a move in 0..8"),
        (-1, "robot_1: action -1 is not a move in 0..8"),
        (np.int64(9), "robot_1: action 9 is not a move in 0..8"),
        (np.array([12]), "robot_1: action 12 is not a move in 0..8"),
        (2.0, r"robot_1: action 2.0 \(float\) is not a move index"),
        (True, r"robot_1: action True \(bool\) is not a move index"),
        ("3", r"robot_1: action '3' \(str\) is not a move index"),
        (None, r"robot_1: action None \(NoneType\) is not a move index"),
        (
            np.array([1, 2]),
            r"robot_1: action array\(\[1, 2\]\) has shape \(2,\), not \(\) or \(1,\)",
        ),
        (np.array([[1]]), r"robot_1: action array\(\[\[1\]\]\) has shape \(1, 1\)"),
        (np.array([1.0]), r"robot_1: action array\(\[1.\]\) has dtype float64, not an integer"),
        (Action(move=9), r"robot_1: action Action\(move=9.*move 9 is not in 0..8"),
        (Action.to((99, 0)), r"robot_1: action Action\(.*goal \(99, 0\) is outside the 20x20 map"),
    ],
)
def test_a_bad_action_is_a_value_error_naming_the_agent_and_the_value(
    action: object, message: str
) -> None:
    env = ExplorationEnv(DS)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step({"robot_0": 1, "robot_1": action})
    assert env._require_world().step == 0  # nothing was played


def test_actions_for_unknown_agents_or_not_by_agent_are_refused() -> None:
    env = ExplorationEnv(DS)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions for unknown agents \['robot_7'\]"):
        env.step({"robot_7": 1})
    with pytest.raises(ValueError, match="actions must be a dict by agent, got list"):
        env.step([1, 2, 3])  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (Action(move=9), "robot 2: move 9 is not in 0..8"),
        (Action(move=-1), "robot 2: move -1 is not in 0..8"),
        (Action(goal=(20, 3)), r"robot 2: goal \(20, 3\) is outside the 20x20 map"),
        (Action(goal=(0, -1)), r"robot 2: goal \(0, -1\) is outside the 20x20 map"),
    ],
)
def test_the_world_refuses_what_its_kernels_would_read_outside_their_tables(
    action: Action, message: str
) -> None:
    """Whoever calls ``World.play`` without checking (the env always checks first)."""
    env = ExplorationEnv(DS)
    env.reset(seed=0)
    world = env._require_world()
    before = world.positions()
    with pytest.raises(ValueError, match=message):
        world.play([Action(3), Action(3), action], [None] * 3)
    assert world.step == 0 and (world.positions() == before).all()
