"""The interface a method implements: one policy per robot, seeing only that robot's observation.

A submission provides a factory ``make_policy(ctx: RobotContext) -> Policy``. The simulator calls
it once per robot at the start of an episode, then calls ``policy.act(obs)`` every step. Nothing a
policy receives refers to the world, the ground truth or another robot: maps are fresh read-only
copies, messages are decoded anew for each receiver, and the context holds plain values.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from benchmark.api.protocol import MOVES
from benchmark.api.text import printable

__all__ = [
    "Action",
    "Cell",
    "Observation",
    "Policy",
    "PolicyError",
    "PolicyFactory",
    "RobotContext",
    "check_action",
    "describe",
    "encode_message",
]

Cell = tuple[int, int]


@dataclass(frozen=True, slots=True)
class RobotContext:
    """What a robot knows before the episode starts."""

    robot: int
    """This robot's id, 0 .. n_robots - 1."""
    n_robots: int
    shape: tuple[int, int]
    """Map height and width."""
    sensor_range: int
    comm_range: int
    t_max: int
    rng: np.random.Generator
    """The robot's own generator, seeded from the episode: use it for every random choice."""
    dataset: str | None = None
    """The frozen dataset's id (e.g. ``usar-v1``), so a trained method can take the weights it
    trained for that track; None for an episode from no dataset."""
    training_run: int | None = None
    """Which of a submission's independent training runs plays (the seed it was trained with,
    as its ``submission.toml`` declares under ``training_runs``); None: its default weights,
    all a method with one run ever sees."""


@dataclass(frozen=True, slots=True)
class Observation:
    """What one robot sees at the start of a step."""

    robot: int
    step: int
    """The step about to be played (1, 2, ...)."""
    position: Cell
    local_map: np.ndarray
    """int8[H, W], read-only copy of the robot's map: -1 unknown, 0 free, 1 obstacle."""
    teammate_positions: tuple[Cell | None, ...]
    """Last known position of each robot by id (own entry: current position; None: never met)."""
    teammate_seen_at: tuple[int, ...]
    """Step of each teammate's last known position (-1: never met; own entry: current step)."""
    messages: Mapping[int, Any]
    """Messages received in the last step's exchanges, by sender id."""
    exchanged_with: tuple[int, ...]
    """Teammates this robot exchanged maps with in the last step."""
    goal_unreachable: bool
    """The goal asked for in the last step had no path over this robot's known free cells."""


@dataclass(frozen=True, slots=True)
class Action:
    """A move (index into :data:`benchmark.api.protocol.MOVES`) or a goal cell, and a message.

    With a goal, the simulator moves the robot one cell along a shortest path over the cells its
    own map knows to be free; an unreachable goal is a stay, reported in the next observation.
    """

    move: int = 0
    goal: Cell | None = None
    message: Any = None
    """JSON-serialisable, at most 1 KiB encoded; delivered only through successful exchanges."""

    @staticmethod
    def stay(message: Any = None) -> Action:
        return Action(0, None, message)

    @staticmethod
    def to(goal: Cell, message: Any = None) -> Action:
        return Action(0, (int(goal[0]), int(goal[1])), message)


class Policy(Protocol):
    def act(self, obs: Observation) -> Action: ...


PolicyFactory = Callable[[RobotContext], Policy]


class PolicyError(RuntimeError):
    """A policy broke the interface: raised, returned a bad action, or sent a bad message.

    The reason is kept :func:`~benchmark.api.text.printable` on one line, so a record never
    holds a policy's terminal escapes."""

    def __init__(self, robot: int, step: int, reason: str) -> None:
        reason = printable(reason)
        super().__init__(f"robot {robot} at step {step}: {reason}")
        self.robot, self.step, self.reason = robot, step, reason


def describe(value: object, limit: int = 2000) -> str:
    """``repr`` of what a policy handed over, for an error message: never raises (a hostile
    object may raise from its own ``__repr__``), never runs long, and is
    :func:`~benchmark.api.text.printable` (a ``__repr__`` may return terminal escapes)."""
    try:
        text = printable(repr(value))
    except BaseException:  # whatever its repr raises, the message must still be built
        return f"<{printable(type(value).__name__)} whose repr raised>"
    return text if len(text) <= limit else f"{text[: limit - 3]}..."


def encode_message(message: Any, limit: int, robot: int, step: int) -> str | None:
    """Compact JSON of a message, or a :class:`PolicyError` if it is not JSON or is too long."""
    if message is None:
        return None
    try:
        text = json.dumps(message, separators=(",", ":"), sort_keys=True, allow_nan=False)
    except RecursionError:
        raise PolicyError(robot, step, "message is nested too deeply to encode") from None
    except Exception as exc:  # anything a hostile __str__, key or default may raise
        try:
            detail = printable(str(exc))
        except BaseException:
            detail = describe(exc)
        raise PolicyError(robot, step, f"message is not JSON-serialisable: {detail}") from None
    size = len(text.encode())
    if size > limit:
        raise PolicyError(robot, step, f"message is {size} bytes, over the {limit}-byte limit")
    return text


def check_action(action: object, shape: tuple[int, int], robot: int, step: int) -> Action:
    """Validate a policy's return value, so nonsense is an error that names what was wrong."""
    if not isinstance(action, Action):
        raise PolicyError(robot, step, f"act() returned {type(action).__name__}, not an Action")
    if action.goal is None:
        move = action.move
        if isinstance(move, bool) or not isinstance(move, int | np.integer):
            raise PolicyError(robot, step, f"move {describe(move)} is not an int")
        if not 0 <= move < len(MOVES):
            raise PolicyError(robot, step, f"move {action.move!r} is not in 0..{len(MOVES) - 1}")
        return action
    goal = action.goal
    if action.move != 0:
        raise PolicyError(robot, step, "an action has a move or a goal, not both")
    if (
        not isinstance(goal, tuple)
        or len(goal) != 2
        or not all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in goal)
    ):
        raise PolicyError(robot, step, f"goal {describe(goal)} is not a (row, col) pair of ints")
    if not (0 <= goal[0] < shape[0] and 0 <= goal[1] < shape[1]):
        raise PolicyError(robot, step, f"goal {goal} is outside the {shape[0]}x{shape[1]} map")
    return action
