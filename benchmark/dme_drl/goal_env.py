"""The batched environment as DME-DRL plays it: each robot's action is the goal cell it holds
(its chosen sector's target when it decided), and each slot's next episode is the trainer's.

:class:`~benchmark.envs.batched.BatchedExplorationEnv` with ``action_format="directions"``
re-targets a repeated direction every step (its sector's nearest frontier from where the robot
now is), which is not DME-DRL's rule: a robot holds the cell it chose until it is spent
(:mod:`benchmark.dme_drl.team`). So the actions here are goal cells, routed by the simulator
exactly as a policy's ``Action.to(cell)`` (the batched kernels' goal path), while the env still
finds every robot's sector targets each step (``slots.best``). And a slot's episode, at a reset
and at every same-step auto-reset, is the one ``assign(slot)`` names: the trainer's numbered
training episodes (each drawn as ``ExplorationEnv.reset(seed=...)`` draws it) or the frozen
validation episodes; a slot with none assigned is idle (its robots stay, its episode is
ignored).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from benchmark.dataset import Dataset
from benchmark.envs.batched import BatchedExplorationEnv

Assignment = tuple[int, dict[str, Any] | None] | None
"""A slot's next episode: the seed of its generator and the reset options fixing parts of it
(None: drawn whole from the generator), or None for no episode (the slot idles)."""


class GoalEnv(BatchedExplorationEnv):
    """K slots of ``dataset``'s ``split``; ``env_kwargs`` are ExplorationEnv's (the reward)."""

    def __init__(self, num_envs: int, dataset: str | Dataset, split: str,
                 conditions: list[str] | None, assign: Callable[[int], Assignment],
                 **env_kwargs: Any) -> None:  # fmt: skip
        self.assign = assign
        self.active = np.zeros(num_envs, dtype=bool)
        """bool[K]: the slots playing an assigned episode."""
        super().__init__(num_envs, dataset, split, conditions, observation_format="dict",
                         action_format="directions", **env_kwargs)  # fmt: skip
        self._stay = np.zeros((num_envs, self.n_robots), dtype=np.int64)
        self._goals = np.full((num_envs, self.n_robots), -1, dtype=np.int64)

    def _reset_slot(self, k: int, options: dict[str, Any] | None = None) -> None:
        choice = self.assign(k)
        self.active[k] = choice is not None
        seed, fixed = choice if choice is not None else (0, None)
        self.rngs[k] = np.random.default_rng(seed)
        super()._reset_slot(k, fixed)

    def step_goals(self, goals: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray,
                                                     dict]:  # fmt: skip
        """One step, robot i of slot k heading for the flat cell ``goals[k, i]`` (-1: stay)."""
        self._goals = np.asarray(goals, dtype=np.int64)
        return self.step(self._stay)

    def _actions(self, actions: Any) -> tuple[np.ndarray, np.ndarray]:
        return self._stay, self._goals
