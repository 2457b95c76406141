"""What an agent may hand the environment as its action, checked before the simulator sees it,
and what a ``directions`` action becomes under its mask.

A move index (``Discrete(9)``: 0 stay, then N, NE, ..., NW) as a Python or numpy integer, a
0-d or shape-(1,) integer array, or a protocol :class:`~benchmark.api.policy.Action` (a move
or a goal cell, checked as a policy's); with ``directions`` a direction index (0 .. 7) the same
ways. Anything else is a ``ValueError`` naming the agent and the value, so a library's mistake
never reaches the compiled kernels. A masked direction goes to the nearest open sector
(:func:`resolve_directions`, on arrays of any leading shape, so that one episode's team and K
episodes stepped together share it), or with ``strict`` is a ``ValueError``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from benchmark.api.policy import Action, Cell, PolicyError, check_action, describe
from benchmark.api.protocol import MOVES
from benchmark.api.sectors import N_DIRECTIONS

_MOVE_ACTIONS = tuple(Action(m) for m in range(len(MOVES)))
"""One shared, immutable Action per move: a step builds none."""
_STAY = _MOVE_ACTIONS[0]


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


STAY = -1
"""The sector :func:`resolve_directions` reports for a robot that stays (no sector open)."""

_PREFERENCE = (np.arange(N_DIRECTIONS)[:, None] + np.array([0, 1, -1, 2, -2, 3, -3, 4])) % 8
_PREFERENCE.flags.writeable = False
"""int64[8, 8]: row k, the sectors direction k goes to, best first: k, then the others by
circular distance, the clockwise one first on a tie (k + 1 before k - 1; N, NE, ..., NW run
clockwise, :mod:`benchmark.api.sectors`)."""


def resolve_directions(directions: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """int64[..., N]: the sector each direction takes, -1 (:data:`STAY`) where no sector is open:
    the direction itself if open, else the open sector nearest it by circular distance between
    indices, ``min(|k - j|, 8 - |k - j|)``, ties to the clockwise one (k + 1 before k - 1).

    ``directions`` int[..., N] in 0..7, ``masks`` [..., N, 8] (nonzero: open), any leading
    shape; anything else is a ``ValueError`` naming the array and the value."""
    if directions.dtype.kind not in "iu":
        raise ValueError(f"directions have dtype {directions.dtype}, not an integer")
    if masks.shape != (*directions.shape, N_DIRECTIONS):
        raise ValueError(
            f"masks have shape {masks.shape}, not {(*directions.shape, N_DIRECTIONS)} "
            f"(the directions' shape and {N_DIRECTIONS} sectors)"
        )
    flat = np.ascontiguousarray(directions, dtype=np.int64).reshape(-1)
    open_ = np.ascontiguousarray(masks).reshape(-1, N_DIRECTIONS)
    taken, bad = _resolve(flat, open_, _PREFERENCE)
    if bad >= 0:
        where = ", ".join(str(int(i)) for i in np.unravel_index(bad, directions.shape))
        raise ValueError(f"directions[{where}] is {flat[bad]}, not a direction in 0..7")
    return taken.reshape(directions.shape)


@njit(cache=True)
def _resolve(directions, open_, preference):
    """The sector taken per robot, and the index of the first direction outside 0..7 (-1 if
    none; numba checks no bounds, so the range is checked here, before any table is read)."""
    taken = np.full(directions.shape[0], STAY, dtype=np.int64)
    for i in range(directions.shape[0]):
        k = directions[i]
        if k < 0 or k >= N_DIRECTIONS:
            return taken, i
        for j in preference[k]:
            if open_[i, j] != 0:
                taken[i] = j
                break
    return taken, -1


def direction_actions(
    agents: list[str],
    actions: dict[str, Any],
    shape: tuple[int, int],
    step: int,
    targets: list[list[Cell | None]],
    masks: np.ndarray,
    strict: bool,
) -> tuple[list[Action], list[int]]:
    """Each robot's protocol action for ``actions`` by agent (a direction goes to the target of
    its :func:`resolve_directions` sector, a protocol Action is checked as in ``moves``, a
    left-out agent stays), and the sector each took (-1: none). ``targets`` and ``masks`` are
    :func:`~benchmark.envs.directions.team_targets`'. With ``strict``, a masked direction while
    another is open is a ``ValueError`` instead."""
    n = len(agents)
    chosen, out = [STAY] * n, [_STAY] * n  # lists: N is a handful of robots
    masked = False
    for robot, agent in enumerate(agents):
        if agent not in actions:
            continue
        value = actions[agent]
        if isinstance(value, Action):
            out[robot] = to_action(agent, value, robot, shape, step)
            continue
        k = chosen[robot] = move_index(agent, value, N_DIRECTIONS, "direction")
        target = targets[robot][k]
        if target is None:
            masked = True
        else:
            out[robot] = Action.to(target)
    if not masked:  # every direction open: each is its own sector, as resolve_directions says
        return out, chosen
    taken = resolve_directions(np.array([max(k, 0) for k in chosen]), masks).tolist()
    for robot, k in enumerate(chosen):
        if k == STAY or taken[robot] in (k, STAY):  # no direction, an open one, or none open
            taken[robot] = STAY if k == STAY else taken[robot]
            continue
        if strict:
            raise ValueError(
                f"{agents[robot]}: direction {k} is masked (no frontier reachable on its own map "
                f"in that sector); its action_mask allows {np.flatnonzero(masks[robot]).tolist()}"
            )
        out[robot] = Action.to(targets[robot][taken[robot]])  # open: a target, never None
    return out, taken
