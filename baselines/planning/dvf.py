"""Compiled kernels of the DVF planner: value iteration and teammate occupancy on a robot's map.

The MDP's states are the known-free cells of a robot's flat map (``row * W + col``; ``-1``
unknown, ``0`` free, ``1`` obstacle), numbered in increasing cell order: every per-state array
here is indexed by that number, so the values and their neighbours sit together in memory however
large the map (a 200x200 map's cell-indexed tables do not fit a CPU cache; its states' do). The
actions are stay and the 8 moves of :data:`benchmark.api.protocol.MOVES` to a known-free
neighbour (a move towards a cell that is not known free is not an action of the MDP).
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
def state_graph(local, h, w, dr, dc):
    """``(index, states, nb)``: ``index[cell]`` is the cell's state number (-1 if not known
    free), ``states[i]`` the cell of state ``i``, and ``nb[i, a - 1]`` the state move ``a``
    (1..8) leads to from state ``i``, or -1."""
    n = h * w
    index = np.full(n, -1, dtype=np.int64)
    m = 0
    for s in range(n):
        if local[s] == 0:
            index[s] = m
            m += 1
    states = np.empty(m, dtype=np.int64)
    nb = np.full((m, 8), -1, dtype=np.int32)
    for s in range(n):
        i = index[s]
        if i < 0:
            continue
        states[i] = s
        r, c = s // w, s % w
        for a in range(1, 9):
            rr, cc = r + dr[a], c + dc[a]
            if 0 <= rr < h and 0 <= cc < w:
                nb[i, a - 1] = index[rr * w + cc]
    return index, states, nb


@njit(cache=True)
def neighbour_lists(nb):
    """``(adj, deg)``: each state's known-free neighbours packed first in ``adj[i, :deg[i]]``
    (move order): value iteration's inner loop runs over them without a test per move."""
    m = nb.shape[0]
    adj = np.full((m, 8), -1, dtype=np.int32)
    deg = np.zeros(m, dtype=np.int64)
    for i in range(m):
        for a in range(8):
            if nb[i, a] >= 0:
                adj[i, deg[i]] = nb[i, a]
                deg[i] += 1
    return adj, deg


@njit(cache=True)
def _backup(i, v, adj, deg, reward, gamma, p_fail):
    """max over actions of Q(i, a): Q(i, stay) = R + g V(i); a move a succeeds with 1 - p_fail
    and otherwise lands on a known-free neighbour drawn uniformly (the protocol's action failure
    read on the robot's own map)."""
    k = deg[i]
    q = reward[i] + gamma * v[i]
    if k == 0:
        return q
    total = 0.0
    best_nb = -np.inf
    for j in range(k):
        x = v[adj[i, j]]
        total += x
        if x > best_nb:
            best_nb = x
    qm = reward[i] + gamma * ((1.0 - p_fail) * best_nb + p_fail * (total / k))
    return qm if qm > q else q


def value_iteration(
    nb: np.ndarray, reward: np.ndarray, gamma: float, p_fail: float, rtol: float, max_sweeps: int
) -> tuple[np.ndarray, int]:
    """Value iteration from scratch: (V, backups). V starts at R / (1 - gamma), the value of
    staying forever (a lower bound of the optimal value), every state seeded; at most
    ``max_sweeps`` backups per state."""
    m = nb.shape[0]
    v0 = reward / (1.0 - gamma)
    seeds = np.arange(m, dtype=np.int64)
    adj, deg = neighbour_lists(nb)
    return value_iteration_from(adj, deg, reward, v0, seeds, gamma, p_fail, rtol, max_sweeps * m)


@njit(cache=True)
def action_values(i, v, nb, reward, gamma, p_fail):
    """Q(i, a) for the 9 actions; -inf for a move to a cell not known free."""
    q = np.full(9, -np.inf)
    total = 0.0
    k = 0
    for a in range(8):
        t = nb[i, a]
        if t >= 0:
            total += v[t]
            k += 1
    q[0] = reward[i] + gamma * v[i]
    if k > 0:
        slip = total / k
        for a in range(8):
            t = nb[i, a]
            if t >= 0:
                q[a + 1] = reward[i] + gamma * ((1.0 - p_fail) * v[t] + p_fail * slip)
    return q


@njit(cache=True)
def hop_distances(nb, source, limit):
    """Moves (8-connected, 1 per move) from state ``source`` to every state within ``limit``
    moves; -1 beyond or unreached (the search stops at that depth)."""
    m = nb.shape[0]
    dist = np.full(m, -1, dtype=np.int64)
    queue = np.empty(m, dtype=np.int64)
    head, tail = 0, 1
    queue[0] = source
    dist[source] = 0
    while head < tail:
        i = queue[head]
        head += 1
        if dist[i] >= limit:
            break  # breadth first: every state left is at least this far
        for a in range(8):
            t = nb[i, a]
            if t >= 0 and dist[t] < 0:
                dist[t] = dist[i] + 1
                queue[tail] = t
                tail += 1
    return dist


@njit(cache=True)
def reaches_gain(nb, source, gain):
    """Whether some state connected to ``source`` has a positive gain (searched outwards from
    ``source``, so it usually stops within a few moves)."""
    m = nb.shape[0]
    seen = np.zeros(m, dtype=np.bool_)
    queue = np.empty(m, dtype=np.int64)
    head, tail = 0, 1
    queue[0] = source
    seen[source] = True
    while head < tail:
        i = queue[head]
        head += 1
        if gain[i] > 0:
            return True
        for a in range(8):
            t = nb[i, a]
            if t >= 0 and not seen[t]:
                seen[t] = True
                queue[tail] = t
                tail += 1
    return False


def occupancy(nb: np.ndarray, source: int, k: int) -> np.ndarray:
    """float64[states]: a teammate last seen at state ``source`` ``k`` steps ago, spread
    uniformly over the states within ``k`` moves of it (all its possible positions now)."""
    p = np.zeros(nb.shape[0], dtype=np.float64)
    ball = hop_distances(nb, source, k) >= 0
    p[ball] = 1.0 / int(ball.sum())
    return p


@njit(cache=True)
def stale_views(local, known, h, w, radius):
    """The cells whose scan gain may differ between map ``known`` and map ``local``: those
    within Chebyshev ``radius`` (the sensor range) of a cell that changed, since a scan from a
    cell reads only cells within that range. Copies ``local`` into ``known``."""
    stale = np.zeros(h * w, dtype=np.bool_)
    for s in range(h * w):
        if local[s] == known[s]:
            continue
        known[s] = local[s]
        r, c = s // w, s % w
        for rr in range(max(0, r - radius), min(h, r + radius + 1)):
            for cc in range(max(0, c - radius), min(w, c + radius + 1)):
                stale[rr * w + cc] = True
    return np.flatnonzero(stale)


@njit(cache=True)
def counted_offsets(local, h, w, s, off_r, off_c, start, in_r, in_c):
    """bool[K]: the sensor offsets whose cell ``benchmark.api.planning.information_gain``
    counts in the gain of cell ``s`` (in the map, unknown, no known obstacle strictly between)."""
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
def excluded_gain(local, h, w, viewpoints, misses, limit, off_r, off_c, start, in_r, in_c):
    """int64[len(viewpoints)]: how many of the cells counted in each viewpoint's gain are
    excluded for it (missed by ``limit`` or more scans from it: ``misses[viewpoint, k]``)."""
    out = np.zeros(viewpoints.shape[0], dtype=np.int64)
    for i in range(viewpoints.shape[0]):
        s = viewpoints[i]
        counted = counted_offsets(local, h, w, s, off_r, off_c, start, in_r, in_c)
        n = 0
        for k in range(off_r.shape[0]):
            if counted[k] and misses[s, k] >= limit:
                n += 1
        out[i] = n
    return out


# ---------------------------------------------------------------- value iteration from a start


@njit(cache=True)
def value_iteration_from(adj, deg, reward, v0, seeds, gamma, p_fail, rtol, max_backups):
    """Asynchronous value iteration from a lower bound ``v0`` of the values: (V, backups).

    A FIFO worklist starts with ``seeds`` (the states whose backup may exceed their value); a
    state whose value has risen by more than ``rtol`` (relative) since its neighbours were last
    queued queues them, and itself, again. Values only rise (V = max(V, backup)): from a lower
    bound they stay below the solution and converge to it. It stops when the worklist is empty,
    so no backup would raise a value by more than about ``rtol``, the test of a Gauss-Seidel sweep
    without a change above ``rtol``, or after ``max_backups`` backups. Work follows the change:
    a step that changed the map and rewards near the robot re-solves that neighbourhood, not
    every state.
    """
    m = adj.shape[0]
    v = v0.copy()
    told = v0.copy()  # each state's value when its neighbours were last queued
    queued = np.zeros(m, dtype=np.bool_)
    ring = np.empty(m, dtype=np.int64)
    head, size = 0, 0
    for j in range(seeds.shape[0]):
        ring[size] = seeds[j]
        queued[seeds[j]] = True
        size += 1
    backups = 0
    while size > 0 and backups < max_backups:
        i = ring[head]
        head = head + 1 if head + 1 < m else 0
        size -= 1
        queued[i] = False
        v[i] = max(v[i], _backup(i, v, adj, deg, reward, gamma, p_fail))
        backups += 1
        if abs(v[i] - told[i]) > rtol * max(abs(v[i]), abs(told[i])):
            told[i] = v[i]
            # The state's own stay value moved too: it is queued with its neighbours.
            if not queued[i]:
                queued[i] = True
                ring[(head + size) % m] = i
                size += 1
            for j in range(deg[i]):
                t = adj[i, j]
                if not queued[t]:
                    queued[t] = True
                    ring[(head + size) % m] = t
                    size += 1
    return v, backups
