"""Which targets can be seen from a target, on a robot's own map.

The protocol's sensor model applied between two cells: t' is visible from t when it lies within
Chebyshev ``radius`` of t and no cell the map knows to be an obstacle lies strictly between them
on the protocol's Bresenham line drawn from t (unknown cells are assumed transparent, the same
optimistic reading as :func:`benchmark.planning.information_gain`). Every cell is visible from
itself.

A general helper: it could move to ``benchmark/planning.py`` beside ``information_gain``.
Plain numpy on purpose, not a cached numba kernel: numba's disk cache of a function in a
submission module names the module, and the submission's package name changes with any edit
of the folder (the loader puts the code digest in it), so a stale cache entry would fail to load.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from benchmark.api.geometry import interior_table


@cache
def _interiors(radius: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per sensor offset k, the interior cells' offsets padded to one length, and a valid mask."""
    start, in_r, in_c = interior_table(radius)
    n = len(start) - 1
    longest = max(1, int(np.max(np.diff(start))))
    rows = np.zeros((n, longest), dtype=np.int64)
    cols = np.zeros((n, longest), dtype=np.int64)
    valid = np.zeros((n, longest), dtype=bool)
    for k in range(n):
        m = int(start[k + 1] - start[k])
        rows[k, :m] = in_r[start[k] : start[k + 1]]
        cols[k, :m] = in_c[start[k] : start[k + 1]]
        valid[k, :m] = True
    return rows, cols, valid


def visible_from(
    local_map: np.ndarray, source: tuple[int, int], rows: np.ndarray, cols: np.ndarray, radius: int
) -> np.ndarray:
    """bool[n]: which of the cells ``(rows[i], cols[i])`` are visible from ``source``."""
    h, w = local_map.shape
    r, c = source
    in_r, in_c, valid = _interiors(radius)
    between_r = np.clip(r + in_r, 0, h - 1)
    between_c = np.clip(c + in_c, 0, w - 1)
    blocked = ((local_map[between_r, between_c] == 1) & valid).any(axis=1)
    dr, dc = rows - r, cols - c
    near = (np.abs(dr) <= radius) & (np.abs(dc) <= radius)
    side = 2 * radius + 1
    k = np.where(near, (dr + radius) * side + (dc + radius), 0)
    return near & ~blocked[k]
