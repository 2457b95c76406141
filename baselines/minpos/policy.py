"""MinPos (Bautin, Simonin and Charpillet, ICIRA 2012), decentralized on protocol v1.

Each robot ranks every frontier cell of its own map by the number of known teammates that are
closer to it than itself, and heads for the frontier of minimal rank, ties broken by its own
distance, then by (row, col). It re-evaluates every step, as the paper does when positions change.

The paper propagates one wavefront from each frontier and reads off every robot's distance. The
known-free graph is undirected with symmetric move costs, so the distance from a frontier to a
robot is the distance from that robot to the frontier: one Dijkstra per robot (this robot and each
teammate with a usable last known position), over this robot's own map, gives the same numbers for
every frontier at once. Three searches per decision instead of one per frontier cell.
"""

from __future__ import annotations

import numpy as np

from benchmark.api.planning import frontier_distances
from benchmark.api.policy import Action, Observation, RobotContext

MAX_AGE: int | None = None
"""Oldest teammate position used, in steps since it was learnt (None: every last known position).

A teammate's last known position is used however old it is: see the README for the reason.
"""


def minpos_ranks(
    local_map: np.ndarray,
    robot: int,
    position: tuple[int, int],
    teammates: list[tuple[int, tuple[int, int]]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, rank, own) over the frontier cells of this robot's map, in (row, col) order:
    how many teammates are closer to each than this robot over its own map (a teammate at the
    same distance counts when its id is smaller), and this robot's own path distance (inf where
    unreachable).
    """
    sources = [position] + [cell for _, cell in teammates]
    rows, cols, dist = frontier_distances(local_map, sources)
    own = dist[0]
    rank = np.zeros(own.shape, dtype=np.int64)
    for (mate, _), d in zip(teammates, dist[1:], strict=True):
        rank += (d < own) | ((d == own) & (mate < robot))
    return rows, cols, rank, own


class MinPos:
    def __init__(self, ctx: RobotContext, max_age: int | None = MAX_AGE) -> None:
        self.robot = ctx.robot
        self.max_age = max_age

    def teammates(self, obs: Observation) -> list[tuple[int, tuple[int, int]]]:
        """The teammates whose last known position is used, with that position."""
        out = []
        for mate, (cell, seen) in enumerate(
            zip(obs.teammate_positions, obs.teammate_seen_at, strict=True)
        ):
            if mate == self.robot or cell is None:
                continue
            if self.max_age is not None and obs.step - seen > self.max_age:
                continue
            out.append((mate, cell))
        return out

    def act(self, obs: Observation) -> Action:
        rows, cols, rank, own = minpos_ranks(
            obs.local_map, self.robot, obs.position, self.teammates(obs)
        )
        cells = np.flatnonzero(np.isfinite(own))
        if cells.size == 0:
            return Action.stay()
        # Minimal rank, then own distance, then the smaller (row, col): cells are in that order.
        best = cells[np.lexsort((cells, own[cells], rank[cells]))[0]]
        return Action.to((int(rows[best]), int(cols[best])))


def make_policy(ctx: RobotContext) -> MinPos:
    return MinPos(ctx)
