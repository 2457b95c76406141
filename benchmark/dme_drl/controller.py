"""A robot's DME-DRL decision loop: the same code in training and in the benchmark.

The robot holds its target until it is reached, stops being a frontier, is reported unreachable,
or the robot exchanges maps with a teammate it had not exchanged with at or since its last
decision (the thesis' modification); then it decides again. Each decision appends a frame to the
robot's history and asks a ``Chooser`` for a direction among the unmasked ones.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np

from benchmark.api.planning import target_spent
from benchmark.api.policy import Action, Cell, Observation
from benchmark.dme_drl.features import (
    HISTORY,
    DecisionInputs,
    blank_frame,
    distance_features,
    frame,
    teammate_features,
)
from benchmark.dme_drl.sectors import sector_targets

Chooser = Callable[[DecisionInputs], int]
"""Picks a direction (0 .. 7) for one decision; must pick an unmasked one."""


class DMEController:
    def __init__(
        self, shape: tuple[int, int], choose: Chooser, distance_inputs: bool = True
    ) -> None:
        self.shape = shape
        self.choose = choose
        self.distance_inputs = distance_inputs
        self.frames: deque[np.ndarray] = deque(
            (blank_frame(shape) for _ in range(HISTORY)), maxlen=HISTORY
        )
        self.target: Cell | None = None
        self.direction: int | None = None
        self.met: set[int] = set()
        self.last_inputs: DecisionInputs | None = None
        """The inputs of the decision taken at the latest act() call, None if it held."""

    def needs_decision(self, obs: Observation) -> bool:
        return target_spent(self.target, obs) or not self.met.issuperset(obs.exchanged_with)

    def act(self, obs: Observation) -> Action:
        self.last_inputs = None
        if self.needs_decision(obs):
            self._decide(obs)
        self.met.update(obs.exchanged_with)
        return Action.stay() if self.target is None else Action.to(self.target)

    def peek(self, obs: Observation) -> DecisionInputs | None:
        """The inputs a decision now would get, changing nothing; None if all are masked."""
        inputs, _ = self._inputs(obs, [*self.frames][1:])
        return inputs

    def _inputs(
        self, obs: Observation, kept: list[np.ndarray]
    ) -> tuple[DecisionInputs | None, list[Cell | None]]:
        targets, distances = sector_targets(obs.local_map, obs.position)
        mask = np.isfinite(distances)
        if not mask.any():
            return None, targets
        extras = teammate_features(obs, self.shape)
        if self.distance_inputs:
            extras = np.concatenate([extras, distance_features(distances, self.shape)])
        return DecisionInputs(np.stack([*kept, frame(obs)]), extras, mask), targets

    def _decide(self, obs: Observation) -> None:
        self.met = set(obs.exchanged_with)
        inputs, targets = self._inputs(obs, [*self.frames][1:])
        if inputs is None:  # nothing reachable to explore on this map: wait, decide next step
            self.target = self.direction = None
            return
        self.frames.append(inputs.frames[-1])
        mask = inputs.mask
        direction = int(self.choose(inputs))
        if not 0 <= direction < len(targets) or not mask[direction]:
            raise ValueError(
                f"chooser picked direction {direction}, allowed {np.flatnonzero(mask)}"
            )
        self.target, self.direction = targets[direction], direction
        self.last_inputs = inputs


def n_extras(n_robots: int, distance_inputs: bool) -> int:
    return 2 * n_robots + (8 if distance_inputs else 0)
