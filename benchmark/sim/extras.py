"""What an episode's figures need beyond its trajectory: goals, messages and each robot's own map
over time, recorded only when asked (``record_maps``) and never part of a run record.

The trajectory (:mod:`benchmark.sim.trajectory`) is what records, digests and metrics are made
of; these extras are kept apart so that recording them can never change a record's bytes.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from benchmark.api.policy import Action
from benchmark.sim.maps import UNKNOWN

NO_GOAL = -1
"""The row and column of a goal that a robot did not ask for (it chose a move)."""


@dataclass(frozen=True, slots=True, eq=False)
class EpisodeExtras:
    """Per-step records for pictures; row t of each per-step array is step t, as in a trajectory."""

    goals: np.ndarray
    """int16[S, N, 2]: the goal (row, col) each robot asked for at step t, ``NO_GOAL`` where it
    chose a move (and at step 0, placement, where nobody acts)."""
    received: np.ndarray
    """bool[S, N, N]: ``received[t, j, i]``: robot j received robot i's message at step t."""
    first_known: np.ndarray
    """int32[N, H, W]: the step from which robot i's own map knew the cell, -1 never.

    A known cell always holds the ground truth (scans and merges copy it), so this array and the
    map give every robot's own map after every step (:meth:`robot_maps`)."""

    @property
    def n_steps(self) -> int:
        return int(self.goals.shape[0])

    def robot_maps(self, grid: np.ndarray, step: int) -> np.ndarray:
        """int8[N, H, W]: every robot's own map after ``step`` (-1 unknown, 0 free, 1 obstacle)."""
        if not 0 <= step < self.n_steps:
            raise ValueError(f"step {step} is outside the recorded steps 0..{self.n_steps - 1}")
        known = (self.first_known >= 0) & (self.first_known <= step)
        return np.where(known, np.asarray(grid, dtype=np.int8)[None], np.int8(UNKNOWN))

    def goal(self, step: int, robot: int) -> tuple[int, int] | None:
        """The goal robot ``robot`` asked for at ``step``, or None."""
        r, c = self.goals[step, robot].tolist()
        return None if r == NO_GOAL else (r, c)


class ExtrasRecorder:
    """Fills an :class:`EpisodeExtras` as the world plays; the world calls it once per step."""

    def __init__(self, n_robots: int, n_rows: int, shape: tuple[int, int]) -> None:
        """``n_rows`` is the most steps the episode can have (``t_max + 1``)."""
        self._goals = np.full((n_rows, n_robots, 2), NO_GOAL, dtype=np.int16)
        self._received = np.zeros((n_rows, n_robots, n_robots), dtype=np.bool_)
        self._first_known = np.full((n_robots, shape[0] * shape[1]), -1, dtype=np.int32)
        self._shape = shape

    def actions(self, step: int, actions: Sequence[Action]) -> None:
        for robot, action in enumerate(actions):
            if action.goal is not None:
                self._goals[step, robot] = action.goal

    def after_exchange(self, step: int, maps: np.ndarray, senders: Sequence[Iterable[int]]) -> None:
        """``maps`` int8[N, H*W] after the step's scans and merges; ``senders[j]`` the robots
        whose messages robot j received at this step."""
        new = (maps != UNKNOWN) & (self._first_known < 0)
        self._first_known[new] = step
        for receiver, froms in enumerate(senders):
            for sender in froms:
                self._received[step, receiver, sender] = True

    def extras(self, n_steps: int) -> EpisodeExtras:
        """Copies of what was recorded for steps ``0 .. n_steps - 1``."""
        return EpisodeExtras(
            goals=self._goals[:n_steps].copy(),
            received=self._received[:n_steps].copy(),
            first_known=self._first_known.reshape(-1, *self._shape).copy(),
        )
