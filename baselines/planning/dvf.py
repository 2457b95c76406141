"""Compiled kernels of the DVF planner: value iteration and teammate occupancy on a robot's map.

Every array is flat (``row * W + col``) over the robot's own map: ``-1`` unknown, ``0`` free,
``1`` obstacle. The MDP's states are the known-free cells; its actions are stay and the 8 moves
of :data:`benchmark.protocol.MOVES` to a known-free neighbour (a move towards a cell that is not
known free is not an action of the MDP).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from benchmark.api.protocol import MOVES

MOVE_DR = np.array([m[0] for m in MOVES], dtype=np.int64)
MOVE_DC = np.array([m[1] for m in MOVES], dtype=np.int64)

TIE_ORDER = np.array([0, 1, 3, 5, 7, 2, 4, 6, 8], dtype=np.int64)
"""Order in which equal-valued actions are preferred: stay, the 4 cardinal moves (N, E, S, W),
then the 4 diagonals (NE, SE, SW, NW); a cardinal move costs 1 in distance, a diagonal sqrt 2."""


@njit(cache=True)
def neighbour_table(local, h, w, dr, dc):
    """``nb[s, a]``: the known-free cell move ``a`` leads to from cell ``s``, or -1 (a = 1..8).

    ``nb[s, 0]`` is ``s`` itself for a known-free cell; every entry of a cell that is not known
    free is -1.
    """
    n = h * w
    nb = np.full((n, 9), -1, dtype=np.int64)
    for s in range(n):
        if local[s] != 0:
            continue
        r, c = s // w, s % w
        nb[s, 0] = s
        for a in range(1, 9):
            rr, cc = r + dr[a], c + dc[a]
            if 0 <= rr < h and 0 <= cc < w and local[rr * w + cc] == 0:
                nb[s, a] = rr * w + cc
    return nb


@njit(cache=True)
def _backup(s, v, nb, reward, gamma, p_fail):
    """max over actions of Q(s, a): Q(s, stay) = R + g V(s); a move a succeeds with 1 - p_fail
    and otherwise lands on a known-free neighbour drawn uniformly (the protocol's action failure
    read on the robot's own map)."""
    total = 0.0
    k = 0
    best_nb = -np.inf
    for a in range(1, 9):
        t = nb[s, a]
        if t >= 0:
            total += v[t]
            k += 1
            if v[t] > best_nb:
                best_nb = v[t]
    q = reward[s] + gamma * v[s]
    if k > 0:
        slip = total / k
        qm = reward[s] + gamma * ((1.0 - p_fail) * best_nb + p_fail * slip)
        if qm > q:
            q = qm
    return q


@njit(cache=True)
def value_iteration(nb, reward, gamma, p_fail, rtol, max_iter):
    """Gauss-Seidel value iteration; returns (V, sweeps).

    V starts at R / (1 - gamma), the value of staying forever, a lower bound of the optimal
    value, so the sweeps raise V monotonically towards it. They stop when no state's value
    changes by more than ``rtol`` relative to its size in a sweep (a relative test, so that
    values far from any reward, as small as gamma ** distance, still reach every state before
    the sweeps stop), or after ``max_iter`` sweeps. Sweeps alternate between increasing and
    decreasing cell index so values travel both ways fast. Cells that are not known free keep
    V = 0 and are never read.
    """
    n = nb.shape[0]
    v = np.zeros(n, dtype=np.float64)
    states = np.empty(n, dtype=np.int64)
    m = 0
    for s in range(n):
        if nb[s, 0] >= 0:
            v[s] = reward[s] / (1.0 - gamma)
            states[m] = s
            m += 1
    sweeps = 0
    while sweeps < max_iter:
        converged = True
        for i in range(m):
            s = states[i] if sweeps % 2 == 0 else states[m - 1 - i]
            q = _backup(s, v, nb, reward, gamma, p_fail)
            if abs(q - v[s]) > rtol * max(abs(q), abs(v[s])):
                converged = False
            v[s] = q
        sweeps += 1
        if converged:
            break
    return v, sweeps


@njit(cache=True)
def action_values(s, v, nb, reward, gamma, p_fail):
    """Q(s, a) for the 9 actions; -inf for a move to a cell not known free."""
    q = np.full(9, -np.inf)
    total = 0.0
    k = 0
    for a in range(1, 9):
        t = nb[s, a]
        if t >= 0:
            total += v[t]
            k += 1
    q[0] = reward[s] + gamma * v[s]
    if k > 0:
        slip = total / k
        for a in range(1, 9):
            t = nb[s, a]
            if t >= 0:
                q[a] = reward[s] + gamma * ((1.0 - p_fail) * v[t] + p_fail * slip)
    return q


@njit(cache=True)
def hop_distances(nb, source):
    """Moves (8-connected, 1 per move) from ``source`` to every known-free cell; -1 unreached."""
    n = nb.shape[0]
    dist = np.full(n, -1, dtype=np.int64)
    if nb[source, 0] < 0:
        return dist
    queue = np.empty(n, dtype=np.int64)
    head, tail = 0, 1
    queue[0] = source
    dist[source] = 0
    while head < tail:
        s = queue[head]
        head += 1
        for a in range(1, 9):
            t = nb[s, a]
            if t >= 0 and dist[t] < 0:
                dist[t] = dist[s] + 1
                queue[tail] = t
                tail += 1
    return dist


def occupancy(nb: np.ndarray, source: int, k: int) -> np.ndarray:
    """float64[H*W]: a teammate last seen at ``source`` ``k`` steps ago, spread uniformly over
    the known-free cells within ``k`` moves of it (all its possible positions now); all mass on
    ``source`` when it is not known free on this map."""
    p = np.zeros(nb.shape[0], dtype=np.float64)
    dist = hop_distances(nb, source)
    ball = (dist >= 0) & (dist <= k)
    count = int(ball.sum())
    if count == 0:
        p[source] = 1.0
    else:
        p[ball] = 1.0 / count
    return p


@njit(cache=True)
def counted_offsets(local, h, w, s, off_r, off_c, start, in_r, in_c):
    """bool[K]: the sensor offsets whose cell ``benchmark.planning.information_gain`` counts in
    the gain of cell ``s`` (in the map, unknown, no known obstacle strictly between)."""
    out = np.zeros(off_r.shape[0], dtype=np.bool_)
    r, c = s // w, s % w
    for k in range(off_r.shape[0]):
        rr, cc = r + off_r[k], c + off_c[k]
        if rr < 0 or rr >= h or cc < 0 or cc >= w or local[rr * w + cc] != -1:
            continue
        clear = True
        for j in range(start[k], start[k + 1]):
            if local[(r + in_r[j]) * w + (c + in_c[j])] == 1:
                clear = False
                break
        out[k] = clear
    return out


@njit(cache=True)
def excluded_gain(local, h, w, viewpoints, excluded, off_r, off_c, start, in_r, in_c):
    """int64[len(viewpoints)]: how many of the cells counted in each viewpoint's gain are
    excluded for it (``excluded[viewpoint, k]``)."""
    out = np.zeros(viewpoints.shape[0], dtype=np.int64)
    for i in range(viewpoints.shape[0]):
        s = viewpoints[i]
        counted = counted_offsets(local, h, w, s, off_r, off_c, start, in_r, in_c)
        n = 0
        for k in range(off_r.shape[0]):
            if counted[k] and excluded[s, k]:
                n += 1
        out[i] = n
    return out
