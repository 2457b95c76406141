"""What an agent may hand the environment as its action, checked before the simulator sees it.

A move index (``Discrete(9)``: 0 stay, then N, NE, ..., NW) as a Python or numpy integer, a
0-d or shape-(1,) integer array, or a protocol :class:`~benchmark.api.policy.Action` (a move
or a goal cell, checked as a policy's). Anything else is a ``ValueError`` naming the agent and
the value, so a library's mistake never reaches the compiled kernels.
"""

from __future__ import annotations

import numpy as np

from benchmark.api.policy import Action, PolicyError, check_action, describe
from benchmark.api.protocol import MOVES

_MOVE_ACTIONS = tuple(Action(m) for m in range(len(MOVES)))
"""One shared, immutable Action per move: a step builds none."""


class ActionError(PolicyError, ValueError):
    """A bad protocol :class:`Action`: a ``ValueError`` naming the agent and the value, like any
    bad action here, and still the ``PolicyError`` a policy gets for the same mistake."""

    def __init__(self, agent: str, robot: int, step: int, reason: str) -> None:
        super().__init__(robot, step, reason)
        self.args = (f"{agent}: {reason}",)


def move_index(agent: str, value: object, n: int = len(MOVES), what: str = "move") -> int:
    """The index in ``0 .. n - 1`` that ``value`` stands for (a ``what``: a move, or a direction
    for ``directions`` actions), or a ``ValueError`` naming ``agent`` and ``value``."""
    if type(value) is int and 0 <= value < n:  # the common case, checked first
        return value
    if isinstance(value, np.ndarray):
        if value.shape not in ((), (1,)):
            raise ValueError(
                f"{agent}: action {describe(value, 200)} has shape {value.shape}, "
                f"not () or (1,) (one {what} index)"
            )
        if value.dtype.kind not in "iu":
            raise ValueError(
                f"{agent}: action {describe(value, 200)} has dtype {value.dtype}, not an integer"
            )
        value = value.reshape(()).item()
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise ValueError(
            f"{agent}: action {describe(value, 200)} ({type(value).__name__}) is not a {what} "
            f"index (an integer in 0..{n - 1}) or an Action"
        )
    if not 0 <= value < n:
        raise ValueError(f"{agent}: action {int(value)} is not a {what} in 0..{n - 1}")
    return int(value)


def to_action(agent: str, value: object, robot: int, shape: tuple[int, int], step: int) -> Action:
    """``value`` as a checked protocol action for robot ``robot`` at ``step``."""
    if isinstance(value, Action):
        try:
            return check_action(value, shape, robot, step)
        except PolicyError as exc:
            reason = f"action {describe(value, 200)}: {exc.reason}"
            raise ActionError(agent, robot, step, reason) from None
    return _MOVE_ACTIONS[move_index(agent, value)]
