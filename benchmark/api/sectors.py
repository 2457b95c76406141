"""Directions and their frontier targets: the action space of DME-DRL.

Direction k (0 .. 7: N, NE, E, SE, S, SW, W, NW, the order of ``MOVES[1:]``) owns the 45-degree
sector centred on its compass bearing from the robot. No cell of a grid lies on a sector boundary
(tan 22.5 degrees is irrational), so the sectors partition every cell but the robot's own. A
direction's target is its sector's frontier cell nearest by known-free path (ties to the smaller
(row, col)); a direction whose sector holds no reachable frontier is masked out.

It reads nothing but a robot's own map and cell, so a policy may use it as DME-DRL does, and the
environment's ``directions`` actions (``docs/env.md``) route by it.
"""

from __future__ import annotations

import numpy as np

from benchmark.api.planning import frontier_mask, path_distances
from benchmark.api.policy import Cell

N_DIRECTIONS = 8


def sector_of(dr: np.ndarray, dc: np.ndarray) -> np.ndarray:
    """Direction index of each offset (rows grow southwards); undefined for (0, 0)."""
    bearing = np.degrees(np.arctan2(dc, -dr))  # 0 = north, 90 = east
    return (np.rint(bearing / 45.0).astype(np.int64)) % N_DIRECTIONS


def sector_targets(local_map: np.ndarray, position: Cell) -> tuple[list[Cell | None], np.ndarray]:
    """Each direction's target (None where masked) and its path distance (inf where masked)."""
    frontier = frontier_mask(local_map)
    frontier[position] = False  # a robot standing on a frontier cell is already there
    distance = path_distances(local_map, position)
    rows, cols = np.nonzero(frontier & np.isfinite(distance))
    targets: list[Cell | None] = [None] * N_DIRECTIONS
    best = np.full(N_DIRECTIONS, np.inf)
    if len(rows):
        sectors = sector_of(rows - position[0], cols - position[1])
        d = distance[rows, cols]
        # Row-major cells in order of distance: the first cell of each sector is its target.
        order = np.lexsort((cols, rows, d))
        for i in order:
            k = sectors[i]
            if targets[k] is None:
                targets[k] = (int(rows[i]), int(cols[i]))
                best[k] = d[i]
    return targets, best
