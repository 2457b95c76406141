"""Compiled kernel of the market policy: the goal and the bids it announces, from its ranked bids.

Cells are given as ``rows``, ``cols`` arrays; ``ranked`` orders them best bid first.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _near(r0, c0, r1, c1, radius):
    return max(abs(r0 - r1), abs(c0 - c1)) <= radius


@njit(cache=True)
def choose(rows, cols, bids, ranked, won, stale, stale_bids, me, radius, n_bids):
    """Indices of the goal and the other announced goals, at most ``n_bids``.

    A goal is taken when it is the same goal (Chebyshev ``radius``) as one a teammate won this
    round (``won``: int64[n, 2] cells) or as an older claim (``stale``: int64[n, 3] rows of
    teammate, row, col; ``stale_bids`` their bids) whose bid beats ours: higher, or equal from
    a lower id. The goal is the best goal not taken (the best of all if every one is), then come
    the next best of the same list, each apart from every goal chosen before it.
    """
    n = ranked.shape[0]
    open_ = np.empty(n, dtype=np.int64)
    k = 0
    for p in range(n):
        t = ranked[p]
        taken = False
        for i in range(won.shape[0]):
            if _near(rows[t], cols[t], won[i, 0], won[i, 1], radius):
                taken = True
                break
        for i in range(stale.shape[0]):
            if taken:
                break
            b = stale_bids[i]
            beats = b > bids[t] or (b == bids[t] and stale[i, 0] < me)
            if beats and _near(rows[t], cols[t], stale[i, 1], stale[i, 2], radius):
                taken = True
        if not taken:
            open_[k] = t
            k += 1
    left = open_[:k] if k > 0 else ranked
    chosen = np.empty(n_bids, dtype=np.int64)
    m = 0
    for t in left:
        if m == n_bids:
            break
        apart = True
        for i in range(m):
            if _near(rows[t], cols[t], rows[chosen[i]], cols[chosen[i]], radius):
                apart = False
                break
        if apart:
            chosen[m] = t
            m += 1
    return chosen[:m].copy()
