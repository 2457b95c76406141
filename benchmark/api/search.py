"""Compiled searches on a robot's own map (numba, cached on disk): shortest paths, frontiers,
information gain. Public: the planning helpers wrap them, and the simulator follows goals with
``first_move``.

Path costs are integers: a cardinal move costs ``CARD`` and a diagonal one ``DIAG`` (sqrt 2 to
seven digits), so equal-length paths compare equal and ties fall to a fixed order (the smaller
flat cell index), never to floating-point rounding. Priority keys are ``cost * cells + cell``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

CARD = 1_000_000
DIAG = 1_414_214
UNREACHABLE = np.iinfo(np.int64).max

# Same order as benchmark.api.protocol.MOVES.
DR = np.array([0, -1, -1, 0, 1, 1, 1, 0, -1], dtype=np.int64)
DC = np.array([0, 0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int64)
_COST = np.array([0, CARD, DIAG, CARD, DIAG, CARD, DIAG, CARD, DIAG], dtype=np.int64)


# ---------------------------------------------------------------- a binary heap over int64 keys


@njit(cache=True)
def _push(heap, size, key):
    i = size
    heap[i] = key
    while i > 0:
        parent = (i - 1) >> 1
        if heap[parent] <= heap[i]:
            break
        heap[parent], heap[i] = heap[i], heap[parent]
        i = parent
    return size + 1


@njit(cache=True)
def _pop(heap, size):
    top = heap[0]
    size -= 1
    heap[0] = heap[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        child = left
        if left + 1 < size and heap[left + 1] < heap[left]:
            child = left + 1
        if heap[i] <= heap[child]:
            break
        heap[i], heap[child] = heap[child], heap[i]
        i = child
    return top, size


# ---------------------------------------------------------------- planning on a robot's own map


@njit(cache=True)
def _octile(r0, c0, r1, c1):
    dr = abs(r0 - r1)
    dc = abs(c0 - c1)
    if dr < dc:
        return DIAG * dr + CARD * (dc - dr)
    return DIAG * dc + CARD * (dr - dc)


@njit(cache=True)
def first_move(local, h, w, r0, c0, gr, gc):
    """Move index of the first step of a shortest known-free path to the goal; -1 if none.

    A* runs from the goal towards the robot, so the robot's next cell is its parent in the search
    tree. Among equal shortest paths the one found first wins, which the heap order makes fixed.
    ``local`` is the robot's flat map (0 free). A goal on the robot's own cell is a stay (0).
    """
    if r0 == gr and c0 == gc:
        return 0
    n = h * w
    goal = gr * w + gc
    if local[goal] != 0:
        return -1
    g = np.full(n, UNREACHABLE, dtype=np.int64)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    heap = np.empty(8 * n + 1, dtype=np.int64)
    g[goal] = 0
    size = _push(heap, 0, _octile(gr, gc, r0, c0) * n + goal)
    target = r0 * w + c0
    while size > 0:
        key, size = _pop(heap, size)
        cell = key % n
        if closed[cell]:
            continue
        closed[cell] = True
        if cell == target:
            break
        r, c = cell // w, cell % w
        for m in range(1, 9):
            rr, cc = r + DR[m], c + DC[m]
            if rr < 0 or rr >= h or cc < 0 or cc >= w:
                continue
            nb = rr * w + cc
            if local[nb] != 0 or closed[nb]:
                continue
            cost = g[cell] + _COST[m]
            if cost < g[nb]:
                g[nb] = cost
                parent[nb] = cell
                size = _push(heap, size, (cost + _octile(rr, cc, r0, c0)) * n + nb)
    if not closed[target]:
        return -1
    step_to = parent[target]
    dr, dc = step_to // w - r0, step_to % w - c0
    for m in range(1, 9):
        if DR[m] == dr and DC[m] == dc:
            return m
    return -1


@njit(cache=True)
def distance_field(local, h, w, source, limit_cell):
    """Dijkstra from ``source`` over known-free cells: int64 costs, UNREACHABLE where none.

    With ``limit_cell`` >= 0 the search stops once that cell is settled (the rest stays partial).
    """
    n = h * w
    dist = np.full(n, UNREACHABLE, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    heap = np.empty(8 * n + 1, dtype=np.int64)
    dist[source] = 0
    size = _push(heap, 0, source)
    while size > 0:
        key, size = _pop(heap, size)
        cell = key % n
        if closed[cell]:
            continue
        closed[cell] = True
        if cell == limit_cell:
            break
        r, c = cell // w, cell % w
        for m in range(1, 9):
            rr, cc = r + DR[m], c + DC[m]
            if rr < 0 or rr >= h or cc < 0 or cc >= w:
                continue
            nb = rr * w + cc
            if local[nb] != 0 or closed[nb]:
                continue
            cost = dist[cell] + _COST[m]
            if cost < dist[nb]:
                dist[nb] = cost
                size = _push(heap, size, cost * n + nb)
    return dist


@njit(cache=True)
def is_frontier(local, h, w, cell):
    """A known-free cell with at least one unknown 8-neighbour inside the map."""
    if local[cell] != 0:
        return False
    r, c = cell // w, cell % w
    for m in range(1, 9):
        rr, cc = r + DR[m], c + DC[m]
        if 0 <= rr < h and 0 <= cc < w and local[rr * w + cc] == -1:
            return True
    return False


@njit(cache=True)
def frontier_mask(local, h, w):
    out = np.zeros(h * w, dtype=np.bool_)
    for cell in range(h * w):
        out[cell] = is_frontier(local, h, w, cell)
    return out


@njit(cache=True)
def nearest_frontier(local, h, w, source):
    """The frontier cell nearest to ``source`` by known-free path cost; -1 if none is reachable.

    Ties go to the smaller flat index (row first, then column), since the heap orders equal
    costs by cell.
    """
    n = h * w
    dist = np.full(n, UNREACHABLE, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    heap = np.empty(8 * n + 1, dtype=np.int64)
    dist[source] = 0
    size = _push(heap, 0, source)
    while size > 0:
        key, size = _pop(heap, size)
        cell = key % n
        if closed[cell]:
            continue
        closed[cell] = True
        if is_frontier(local, h, w, cell):
            return cell
        r, c = cell // w, cell % w
        for m in range(1, 9):
            rr, cc = r + DR[m], c + DC[m]
            if rr < 0 or rr >= h or cc < 0 or cc >= w:
                continue
            nb = rr * w + cc
            if local[nb] != 0 or closed[nb]:
                continue
            cost = dist[cell] + _COST[m]
            if cost < dist[nb]:
                dist[nb] = cost
                size = _push(heap, size, cost * n + nb)
    return -1


@njit(cache=True)
def sector_keys(local, h, w, source, table, out):
    """Per sector of ``table`` (int64[2H - 1, 2W - 1], the sector of each offset, at [dr + H -
    1, dc + W - 1]), the least ``cost * H * W + cell`` over the reachable frontier cells but
    ``source``, into ``out`` (int64[8]; UNREACHABLE where the sector has none).

    Dijkstra settles cells in the order of that very key, so a sector's first settled frontier
    cell is its answer, and the search stops once all eight have one. The relaxation loop is
    written out here as in :func:`distance_field`: a shared compiled helper measured 20 to 30 %
    slower on 100x100 maps (2026-12-24).
    """
    n = h * w
    for k in range(8):
        out[k] = UNREACHABLE
    found = 0
    r0, c0 = source // w, source % w
    dist = np.full(n, UNREACHABLE, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    heap = np.empty(8 * n + 1, dtype=np.int64)
    dist[source] = 0
    size = _push(heap, 0, source)
    while size > 0 and found < 8:
        key, size = _pop(heap, size)
        cell = key % n
        if closed[cell]:
            continue
        closed[cell] = True
        r, c = cell // w, cell % w
        if cell != source and is_frontier(local, h, w, cell):
            k = table[r - r0 + h - 1, c - c0 + w - 1]
            if out[k] == UNREACHABLE:
                out[k] = key
                found += 1
        for m in range(1, 9):
            rr, cc = r + DR[m], c + DC[m]
            if rr < 0 or rr >= h or cc < 0 or cc >= w:
                continue
            nb = rr * w + cc
            if local[nb] != 0 or closed[nb]:
                continue
            cost = dist[cell] + _COST[m]
            if cost < dist[nb]:
                dist[nb] = cost
                size = _push(heap, size, cost * n + nb)
    return out


@njit(cache=True)
def information_gain(local, h, w, cells, off_r, off_c, start, in_r, in_c):
    """For each flat cell, the unknown cells a scan from it could reveal, on the robot's map.

    A cell counts when it is unknown, within the sensor's offsets, and no cell the map knows to
    be an obstacle lies strictly between on the Bresenham line (unknown cells are assumed
    transparent: the optimistic reading of a partial map).
    """
    out = np.zeros(cells.shape[0], dtype=np.int64)
    for i in range(cells.shape[0]):
        r, c = cells[i] // w, cells[i] % w
        gain = 0
        for k in range(off_r.shape[0]):
            rr, cc = r + off_r[k], c + off_c[k]
            if rr < 0 or rr >= h or cc < 0 or cc >= w or local[rr * w + cc] != -1:
                continue
            clear = True
            for j in range(start[k], start[k + 1]):
                if local[(r + in_r[j]) * w + (c + in_c[j])] == 1:
                    clear = False
                    break
            if clear:
                gain += 1
        out[i] = gain
    return out


# ------------------------------------------------- distances from several robots to the frontier


@njit(cache=True)
def _settle_all(pad, ww, source, front, m, dist, q_key, q_cell):
    """Dijkstra from padded cell ``source`` over free cells of ``pad`` (bordered by obstacles),
    into ``dist``; it stops once the ``m`` cells flagged in ``front`` are settled.

    With two edge costs, two FIFO queues replace the heap: cells settle in non-decreasing cost,
    so the costs pushed on each queue (settled cost + that queue's move cost) never decrease and
    the cheaper head is always the next to settle. Queue 0 holds cardinal moves, queue 1
    diagonal ones; ``q_key`` and ``q_cell`` are [2, capacity] buffers.
    """
    step = (-ww, 1, ww, -1, -ww + 1, ww + 1, ww - 1, -ww - 1)
    dist[:] = UNREACHABLE
    dist[source] = 0
    head = np.zeros(2, dtype=np.int64)
    tail = np.zeros(2, dtype=np.int64)
    cell, key, left = source, 0, m
    while True:
        if front[cell]:
            left -= 1
            if left == 0:
                return
        for j in range(8):
            nb = cell + step[j]
            q = j >> 2
            cost = key + (CARD if q == 0 else DIAG)
            if pad[nb] == 0 and cost < dist[nb]:
                dist[nb] = cost
                q_key[q, tail[q]] = cost
                q_cell[q, tail[q]] = nb
                tail[q] += 1
        while True:  # the next cell to settle: the cheaper head, stale entries skipped
            if head[0] < tail[0] and (head[1] == tail[1] or q_key[0, head[0]] <= q_key[1, head[1]]):
                q = 0
            elif head[1] < tail[1]:
                q = 1
            else:
                return
            key, cell = q_key[q, head[q]], q_cell[q, head[q]]
            head[q] += 1
            if key == dist[cell]:
                break


@njit(cache=True)
def frontier_distances(local, h, w, sources):
    """The frontier cells of a robot's flat map, row-major (as :func:`frontier_mask` flags them),
    and ``cost[i, j]``: the shortest known-free path cost from flat cell ``sources[i]`` to
    frontier cell j, UNREACHABLE where none (the values of :func:`distance_field`).
    """
    ww = w + 2
    pad = np.ones((h + 2) * ww, dtype=np.int8)  # a border of obstacles: no bounds checks
    for r in range(h):
        for c in range(w):
            pad[(r + 1) * ww + c + 1] = local[r * w + c]
    front = np.zeros(pad.shape[0], dtype=np.bool_)
    cells = np.empty(h * w, dtype=np.int64)
    m = 0
    for r in range(h):
        for c in range(w):
            p = (r + 1) * ww + c + 1
            if pad[p] == 0 and (
                pad[p - ww - 1] == -1 or pad[p - ww] == -1 or pad[p - ww + 1] == -1
                or pad[p - 1] == -1 or pad[p + 1] == -1
                or pad[p + ww - 1] == -1 or pad[p + ww] == -1 or pad[p + ww + 1] == -1
            ):  # fmt: skip
                front[p] = True
                cells[m] = r * w + c
                m += 1
    cost = np.empty((sources.shape[0], m), dtype=np.int64)
    dist = np.empty(pad.shape[0], dtype=np.int64)
    q_key = np.empty((2, 4 * pad.shape[0] + 1), dtype=np.int64)
    q_cell = np.empty((2, 4 * pad.shape[0] + 1), dtype=np.int64)
    for i in range(sources.shape[0] if m > 0 else 0):
        s = (sources[i] // w + 1) * ww + sources[i] % w + 1
        _settle_all(pad, ww, s, front, m, dist, q_key, q_cell)
        for j in range(m):
            cost[i, j] = dist[(cells[j] // w + 1) * ww + cells[j] % w + 1]
    return cells[:m].copy(), cost
