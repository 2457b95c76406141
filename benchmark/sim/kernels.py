"""Compiled inner loops of the simulator (numba, cached on disk): map components, line of sight,
moves with action failure, scans, exchanges. They read the ground truth; no policy calls them."""

from __future__ import annotations

import numpy as np
from numba import njit

from benchmark.api.search import DC, DR

# ---------------------------------------------------------------- maps


@njit(cache=True)
def free_components(grid, h, w):
    """Label the 8-connected components of free cells (0 obstacle, 1.. components), flat."""
    labels = np.zeros(h * w, dtype=np.int32)
    queue = np.empty(h * w, dtype=np.int64)
    label = 0
    for start in range(h * w):
        if grid[start] != 0 or labels[start]:
            continue
        label += 1
        labels[start] = label
        head, tail = 0, 1
        queue[0] = start
        while head < tail:
            cell = queue[head]
            head += 1
            r, c = cell // w, cell % w
            for m in range(1, 9):
                rr, cc = r + DR[m], c + DC[m]
                if 0 <= rr < h and 0 <= cc < w:
                    nb = rr * w + cc
                    if grid[nb] == 0 and not labels[nb]:
                        labels[nb] = label
                        queue[tail] = nb
                        tail += 1
    return labels


# ---------------------------------------------------------------- the world's dynamics


@njit(cache=True)
def line_clear(truth, w, r0, c0, r1, c1):
    """No obstacle strictly between the two cells on the protocol's Bresenham line."""
    x0, y0, x1, y1 = c0, r0, c1, r1
    dx = abs(x1 - x0)
    sx = 1 if x1 > x0 else (-1 if x1 < x0 else 0)
    dy = -abs(y1 - y0)
    sy = 1 if y1 > y0 else (-1 if y1 < y0 else 0)
    err = dx + dy
    while True:
        if (x0 != c0 or y0 != r0) and (x0 != x1 or y0 != y1) and truth[y0 * w + x0] != 0:
            return False
        if x0 == x1 and y0 == y1:
            return True
        e2 = 2 * err
        if e2 >= dy:
            err += dy
            x0 += sx
        if e2 <= dx:
            err += dx
            y0 += sy


@njit(cache=True)
def apply_moves(truth, h, w, pos, moves, act_fail, act_choice, collisions, act_failed):
    """Move every robot one step (step 3 of the protocol), in place; returns nothing."""
    n = pos.shape[0]
    free_nb = np.empty(8, dtype=np.int64)
    for i in range(n):
        m = moves[i]
        collisions[i] = False
        act_failed[i] = False
        if m == 0:
            continue
        r, c = pos[i, 0], pos[i, 1]
        if act_fail[i]:
            act_failed[i] = True
            k = 0
            for mm in range(1, 9):
                rr, cc = r + DR[mm], c + DC[mm]
                if 0 <= rr < h and 0 <= cc < w and truth[rr * w + cc] == 0:
                    free_nb[k] = mm
                    k += 1
            if k == 0:
                continue
            m = free_nb[min(int(act_choice[i] * k), k - 1)]
        rr, cc = r + DR[m], c + DC[m]
        if rr < 0 or rr >= h or cc < 0 or cc >= w or truth[rr * w + cc] != 0:
            collisions[i] = True
            continue
        pos[i, 0], pos[i, 1] = rr, cc


@njit(cache=True)
def scan(truth, h, w, sight, off_r, off_c, pos, maps, scan_fail, team_known, explorable):
    """Every robot records what it sees (step 4); returns how many explorable cells are new."""
    n = pos.shape[0]
    gained = 0
    for i in range(n):
        r, c = pos[i, 0], pos[i, 1]
        cell = r * w + c
        centre = off_r.shape[0] // 2
        for k in range(off_r.shape[0]):
            # The robot's own cell is always observed, whatever the schedule says.
            if not sight[cell, k] or (scan_fail[i, k] and k != centre):
                continue
            t = (r + off_r[k]) * w + (c + off_c[k])
            maps[i, t] = truth[t]
            if not team_known[t]:
                team_known[t] = True
                if explorable[t]:
                    gained += 1
    return gained


@njit(cache=True)
def exchange(
    truth,
    w,
    comm_range,
    pos,
    maps,
    pairs,
    radio_until,
    step,
    down_steps,
    comm_fail,
    seen_pos,
    seen_at,
):
    """Pairs in range, failed attempts and successful exchanges of one step (step 5).

    All attempts of a step are drawn together: a robot whose radio goes down in this step (any of
    its attempts failed) exchanges with nobody in this step. Merges use pre-exchange maps, so a
    robot's map never carries a third robot's cells in the same step (single hop). Returns the
    bitmasks (in range, exchanged, attempt failed).
    """
    n = pos.shape[0]
    in_range = 0
    failed = 0
    down = np.zeros(n, dtype=np.bool_)
    attempt = np.zeros(pairs.shape[0], dtype=np.bool_)
    for p in range(pairs.shape[0]):
        i, j = pairs[p, 0], pairs[p, 1]
        ri, ci, rj, cj = pos[i, 0], pos[i, 1], pos[j, 0], pos[j, 1]
        if max(abs(ri - rj), abs(ci - cj)) > comm_range or not line_clear(truth, w, ri, ci, rj, cj):
            continue
        in_range |= 1 << p
        if radio_until[i] >= step or radio_until[j] >= step:
            continue
        attempt[p] = True
        if comm_fail[p]:
            failed |= 1 << p
            down[i] = True
            down[j] = True
    exchanged = 0
    for p in range(pairs.shape[0]):
        i, j = pairs[p, 0], pairs[p, 1]
        if attempt[p] and not down[i] and not down[j]:
            exchanged |= 1 << p
    for i in range(n):
        if down[i]:
            radio_until[i] = step + down_steps - 1
    if exchanged:
        merge_exchanged(pos, maps, pairs, exchanged, step, seen_pos, seen_at)
    return in_range, exchanged, failed


@njit(cache=True)
def merge_exchanged(pos, maps, pairs, exchanged, step, seen_pos, seen_at):
    """Merge the maps of every pair in the ``exchanged`` bitmask, from copies made before any
    merge, and note where and when each saw the other; in place, returns nothing."""
    before = maps.copy()
    for p in range(pairs.shape[0]):
        if not (exchanged >> p) & 1:
            continue
        i, j = pairs[p, 0], pairs[p, 1]
        for t in range(maps.shape[1]):
            if maps[i, t] == -1 and before[j, t] != -1:
                maps[i, t] = before[j, t]
            if maps[j, t] == -1 and before[i, t] != -1:
                maps[j, t] = before[i, t]
        seen_pos[i, j, 0], seen_pos[i, j, 1] = pos[j, 0], pos[j, 1]
        seen_pos[j, i, 0], seen_pos[j, i, 1] = pos[i, 0], pos[i, 1]
        seen_at[i, j] = step
        seen_at[j, i] = step
