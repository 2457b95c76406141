"""What changed for each robot in a step, counted in one compiled pass: the cells its own map
knows and the distance it moved (a handful of numpy reductions over the team's maps costs more
than the simulator's whole step). :func:`tally` counts one episode, :func:`tally_batch` K episodes
with the same kernel, so a batched env counts exactly as the single one."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from benchmark.sim.maps import UNKNOWN

DISTANCES = np.array([0.0, 1.0, math.sqrt(2.0)])
"""Distance of a one-cell move by the cells changed in row plus column (as ``step_distances``:
1 cardinal, sqrt 2 diagonal)."""


@njit(cache=True)
def tally(maps, explorable, before, after, distances):
    """For each robot: the cells its map in ``maps`` (int8[N, H, W]) knows, of those the
    explorable ones (``explorable``: bool[H, W]), and the distance from ``before`` to ``after``
    (int64[N, 2] each), looked up in ``distances``. int64[N], int64[N], float64[N]."""
    n, h, w = maps.shape
    known = np.zeros(n, dtype=np.int64)
    own = np.zeros(n, dtype=np.int64)
    moved = np.empty(n, dtype=np.float64)
    for i in range(n):
        for r in range(h):
            for c in range(w):
                if maps[i, r, c] != UNKNOWN:
                    known[i] += 1
                    if explorable[r, c]:
                        own[i] += 1
        moved[i] = distances[abs(after[i, 0] - before[i, 0]) + abs(after[i, 1] - before[i, 1])]
    return known, own, moved


@njit(cache=True)
def tally_batch(maps, explorable, before, after, distances):
    """:func:`tally` of each of K episodes: ``maps`` int8[K, N, H, W], ``explorable``
    bool[K, H, W], ``before`` and ``after`` int64[K, N, 2]. int64[K, N], int64[K, N],
    float64[K, N]."""
    k, n = maps.shape[0], maps.shape[1]
    known = np.empty((k, n), dtype=np.int64)
    own = np.empty((k, n), dtype=np.int64)
    moved = np.empty((k, n), dtype=np.float64)
    for e in range(k):
        known[e], own[e], moved[e] = tally(maps[e], explorable[e], before[e], after[e], distances)
    return known, own, moved
