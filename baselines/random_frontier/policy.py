"""Random Frontier: a floor for the frontier-allocation methods.

Each robot picks a frontier cell of its own map uniformly at random (from its own generator) among
those it can reach over its known-free cells, and keeps it until it is reached, stops being a
frontier, or the simulator reports it unreachable. With no reachable frontier it stays.
"""

from __future__ import annotations

import numpy as np

from benchmark.api.planning import frontier_mask, path_distances, target_spent
from benchmark.api.policy import Action, Cell, Observation, RobotContext


class RandomFrontier:
    def __init__(self, ctx: RobotContext) -> None:
        self.rng = ctx.rng
        self.target: Cell | None = None

    def pick(self, obs: Observation) -> Cell | None:
        """A reachable frontier cell drawn uniformly, the cells listed in (row, col) order."""
        reachable = np.isfinite(path_distances(obs.local_map, obs.position))
        cells = np.flatnonzero((frontier_mask(obs.local_map) & reachable).ravel())
        if cells.size == 0:
            return None
        cell = int(cells[self.rng.integers(cells.size)])
        w = obs.local_map.shape[1]
        return (cell // w, cell % w)

    def act(self, obs: Observation) -> Action:
        target = self.target
        if target_spent(target, obs):
            target = self.target = self.pick(obs)
        return Action.stay() if target is None else Action.to(target)


def make_policy(ctx: RobotContext) -> RandomFrontier:
    return RandomFrontier(ctx)
