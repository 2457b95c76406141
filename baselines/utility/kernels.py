"""Compiled kernels of the utility assignment: visibility between targets and the greedy loop.

Maps are flat (``row * W + col``) over the robot's own map: ``-1`` unknown, ``0`` free, ``1``
obstacle. ``start``, ``in_r`` and ``in_c`` are :func:`benchmark.api.geometry.interior_table` of
the sensor range: the cells strictly between the origin and each offset of the (2r+1)^2 square.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def visible_from(local, w, r, c, rows, cols, radius, start, in_r, in_c):
    """bool[n]: which cells ``(rows[i], cols[i])`` are visible from ``(r, c)``.

    Visible: within Chebyshev ``radius`` and no cell the map knows to be an obstacle strictly
    between on the protocol's Bresenham line drawn from ``(r, c)`` (unknown cells are assumed
    transparent, as in the information gain). Every cell is visible from itself.
    """
    side = 2 * radius + 1
    out = np.zeros(rows.shape[0], dtype=np.bool_)
    for i in range(rows.shape[0]):
        dr, dc = rows[i] - r, cols[i] - c
        if abs(dr) > radius or abs(dc) > radius:
            continue
        k = (dr + radius) * side + (dc + radius)
        clear = True
        for j in range(start[k], start[k + 1]):
            if local[(r + in_r[j]) * w + (c + in_c[j])] == 1:
                clear = False
                break
        out[i] = clear
    return out


@njit(cache=True)
def greedy_assignment(local, w, rows, cols, cost, utility, beta, discount, stop, tables):
    """The paper's greedy loop: int64[robots], each robot's target index or -1.

    Each round takes the (robot, target) pair of the largest ``utility[t] - beta * cost[i, t]``
    among robots still free and targets they reach (finite cost), the first maximum in (robot,
    target) order, then multiplies the utility of every target visible from the chosen one by
    ``discount``. It ends when no free robot reaches a target, or once robot ``stop`` has its
    target (-1: never). ``utility`` is updated in place. ``tables`` is (radius, start, in_r,
    in_c) of the visibility.
    """
    radius, start, in_r, in_c = tables
    k, m = cost.shape
    target = np.full(k, -1, dtype=np.int64)
    for _ in range(k):
        best, bi, bt = -np.inf, -1, -1
        for i in range(k):
            if target[i] >= 0:
                continue
            for t in range(m):
                if np.isfinite(cost[i, t]):
                    score = utility[t] - beta * cost[i, t]
                    if score > best:
                        best, bi, bt = score, i, t
        if bi < 0:
            break  # no robot still free reaches any target
        target[bi] = bt
        if bi == stop:
            break
        seen = visible_from(local, w, rows[bt], cols[bt], rows, cols, radius, start, in_r, in_c)
        for t in range(m):
            if seen[t]:
                utility[t] *= discount
    return target
