"""Directions and their frontier targets: the action space of DME-DRL.

Direction k (0 .. 7: N, NE, E, SE, S, SW, W, NW, the order of ``MOVES[1:]``) owns the 45-degree
sector centred on its compass bearing from the robot. No cell of a grid lies on a sector boundary
(tan 22.5 degrees is irrational), so the sectors partition every cell but the robot's own. A
direction's target is its sector's frontier cell nearest by known-free path (ties to the smaller
(row, col)); a direction whose sector holds no reachable frontier is masked out.

It reads nothing but a robot's own map and cell, so a policy may use it as DME-DRL does, and the
environment's ``directions`` actions (``docs/env.md``) route by it. The search is one compiled
pass (:func:`sector_keys`), which the environment's batched kernels call too, so a policy in a
sandbox finds its targets as fast as the environment that trained it.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from benchmark.api import search
from benchmark.api.policy import Cell

N_DIRECTIONS = 8


def sector_of(dr: np.ndarray, dc: np.ndarray) -> np.ndarray:
    """Direction index of each offset (rows grow southwards); undefined for (0, 0)."""
    bearing = np.degrees(np.arctan2(dc, -dr))  # 0 = north, 90 = east
    return (np.rint(bearing / 45.0).astype(np.int64)) % N_DIRECTIONS


@cache
def sector_table(h: int, w: int) -> np.ndarray:
    """int64[2H - 1, 2W - 1]: the sector of each offset (dr, dc), at [dr + H - 1, dc + W - 1]
    (the robot's own cell, offset (0, 0), has none and is never looked up). Read-only."""
    dr, dc = np.meshgrid(np.arange(1 - h, h), np.arange(1 - w, w), indexing="ij")
    with np.errstate(invalid="ignore"):
        table = sector_of(dr, dc)
    table.flags.writeable = False
    return table


sector_keys = search.sector_keys
"""The compiled search (:func:`benchmark.api.search.sector_keys`): per sector, the least ``cost
* H * W + cell`` over the reachable frontier cells of a flat map but the robot's own cell, the
integer path costs ordering cells exactly as their distances do and the cell breaking ties to
the smaller (row, col). The environment's batched kernels call it too."""


def sector_targets(local_map: np.ndarray, position: Cell) -> tuple[list[Cell | None], np.ndarray]:
    """Each direction's target (None where masked) and its path distance in moves, float64[8]
    (inf where masked)."""
    h, w = local_map.shape
    flat = np.ascontiguousarray(local_map, dtype=np.int8).ravel()
    keys = np.empty(N_DIRECTIONS, dtype=np.int64)
    sector_keys(flat, h, w, position[0] * w + position[1], sector_table(h, w), keys)
    open_ = keys != search.UNREACHABLE
    cells = h * w
    distances = np.where(open_, (keys // cells) / search.CARD, np.inf)
    targets: list[Cell | None] = [
        (int(key % cells) // w, int(key % cells) % w) if ok else None
        for key, ok in zip(keys.tolist(), open_.tolist(), strict=True)
    ]
    return targets, distances
