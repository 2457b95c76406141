"""Planning helpers for policies, on a robot's own map only (never the ground truth).

Thin wrappers over the compiled kernels; costs are in moves (1 cardinal, sqrt 2 diagonal).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache

import numpy as np

from benchmark.api import search
from benchmark.api.geometry import interior_table, offsets
from benchmark.api.policy import Cell, Observation

__all__ = [
    "frontier_cells",
    "frontier_distances",
    "frontier_mask",
    "information_gain",
    "information_gain_at",
    "is_frontier",
    "nearest_frontier",
    "path_distances",
    "target_spent",
]


def _flat(local_map: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(local_map, dtype=np.int8).ravel()


def nearest_frontier(local_map: np.ndarray, source: Cell) -> Cell | None:
    """The frontier cell nearest to ``source`` by known-free path; ties to the smaller (row, col).

    A frontier cell is a known-free cell with an unknown 8-neighbour. None if none is reachable.
    """
    h, w = local_map.shape
    cell = search.nearest_frontier(_flat(local_map), h, w, source[0] * w + source[1])
    return None if cell < 0 else (int(cell // w), int(cell % w))


def is_frontier(local_map: np.ndarray, cell: Cell) -> bool:
    h, w = local_map.shape
    return bool(search.is_frontier(_flat(local_map), h, w, cell[0] * w + cell[1]))


def target_spent(target: Cell | None, obs: Observation) -> bool:
    """Whether a robot holding frontier ``target`` must pick another: it has none, has reached
    it, was told it is unreachable, or it is no longer a frontier of the robot's map."""
    return (
        target is None
        or target == obs.position
        or obs.goal_unreachable
        or not is_frontier(obs.local_map, target)
    )


def frontier_mask(local_map: np.ndarray) -> np.ndarray:
    """bool[H, W]: the frontier cells of a robot's map."""
    h, w = local_map.shape
    return search.frontier_mask(_flat(local_map), h, w).reshape(h, w)


def path_distances(local_map: np.ndarray, source: Cell) -> np.ndarray:
    """float64[H, W]: shortest known-free path length from ``source``; inf where unreachable."""
    h, w = local_map.shape
    d = search.distance_field(_flat(local_map), h, w, source[0] * w + source[1], -1)
    out = d.astype(np.float64) / search.CARD
    out[d == search.UNREACHABLE] = np.inf
    return out.reshape(h, w)


def information_gain(local_map: np.ndarray, cells: list[Cell], sensor_range: int = 4) -> np.ndarray:
    """int64[len(cells)]: unknown cells a scan from each cell could reveal on this map.

    The protocol's sensor model (Chebyshev range, Bresenham line of sight) applied to the
    robot's own map, with unknown cells assumed transparent and known obstacles blocking.
    """
    h, w = local_map.shape
    flat_cells = np.array([r * w + c for r, c in cells], dtype=np.int64)
    return search.information_gain(_flat(local_map), h, w, flat_cells, *_gain_tables(sensor_range))


def frontier_cells(local_map: np.ndarray) -> list[Cell]:
    """The frontier cells of a robot's map, in (row, col) order."""
    rows, cols = np.nonzero(frontier_mask(local_map))
    return list(zip(rows.tolist(), cols.tolist(), strict=True))


def frontier_distances(
    local_map: np.ndarray, sources: Sequence[Cell]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rows, cols, costs)``: the frontier cells of a robot's map in (row, col) order, and
    ``costs[i, j]``, the shortest known-free path length in moves from ``sources[i]`` to frontier
    cell j (inf where unreachable).

    The same numbers as :func:`frontier_cells` and ``path_distances(local_map, source)[rows,
    cols]`` for each source, in one compiled call: for policies that weigh every frontier by
    several robots' distances to it.
    """
    h, w = local_map.shape
    flat = np.array([r * w + c for r, c in sources], dtype=np.int64).reshape(-1)
    cells, cost = search.frontier_distances(_flat(local_map), h, w, flat)
    out = cost.astype(np.float64) / search.CARD
    out[cost == search.UNREACHABLE] = np.inf
    return cells // w, cells % w, out


@cache
def _gain_tables(sensor_range: int) -> tuple[np.ndarray, ...]:
    offs = offsets(sensor_range)
    return (offs[:, 0].copy(), offs[:, 1].copy(), *interior_table(sensor_range))


def information_gain_at(
    local_map: np.ndarray, rows: np.ndarray, cols: np.ndarray, sensor_range: int = 4
) -> np.ndarray:
    """:func:`information_gain` of the cells ``(rows[i], cols[i])``, given as arrays."""
    h, w = local_map.shape
    flat_cells = (np.asarray(rows, dtype=np.int64) * w + np.asarray(cols, dtype=np.int64)).ravel()
    return search.information_gain(_flat(local_map), h, w, flat_cells, *_gain_tables(sensor_range))
