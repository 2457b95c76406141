"""Nearest Frontier (Yamauchi 1997/1998), multi-robot form without coordination.

Each robot independently heads for the frontier cell of its own map that is nearest by known-free
path distance (ties to the smaller (row, col)), and keeps that target until it is reached, stops
being a frontier, or the simulator reports it unreachable.
"""

from __future__ import annotations

from benchmark.api.planning import nearest_frontier, target_spent
from benchmark.api.policy import Action, Cell, Observation, RobotContext


class NearestFrontier:
    def __init__(self, ctx: RobotContext) -> None:
        self.target: Cell | None = None

    def act(self, obs: Observation) -> Action:
        target = self.target
        if target_spent(target, obs):
            target = self.target = nearest_frontier(obs.local_map, obs.position)
        if target is None:
            return Action.stay()
        return Action.to(target)


def make_policy(ctx: RobotContext) -> NearestFrontier:
    return NearestFrontier(ctx)
