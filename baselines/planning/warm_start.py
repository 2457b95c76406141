"""Compiled kernels of the DVF planner's warm start: a lower bound of this step's values built
from the last step's solve (:func:`carry_over`), and what is kept for the next (:func:`remember`).

Per-state arrays are indexed by state number as in ``dvf``; what is kept between solves is
indexed by cell, since new known-free cells renumber the states.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def carry_over(states, was_state, old_value, old_reward, reward, nb, gamma, p_fail, rtol):
    """The start of a warm value iteration, ``(v0, seeds)``: a lower bound of the new values
    built from the last solve's, and the states whose backup may now exceed it.

    Why a lower bound: from below, value iteration only rises (see
    :func:`value_iteration_from`), whereas a stale value above its new one would fall by a
    factor gamma per backup, a thousand backups towards an exact 0 before it underflows. v0 is
    the last value lowered by how far the changes can have lowered it (:func:`_drops`), or
    R / (1 - gamma), staying forever, if that is higher; new states start there. Seeds: states
    whose reward changed, that were lowered or are new, and the neighbours of new ones and of
    ones that start above their last value.
    """
    m = states.shape[0]
    was = np.empty(m, dtype=np.bool_)
    old = np.empty(m, dtype=np.float64)  # last values and rewards, per state number
    old_r = np.empty(m, dtype=np.float64)
    for i in range(m):
        was[i] = was_state[states[i]]
        old[i] = old_value[states[i]] if was[i] else 0.0
        old_r[i] = old_reward[states[i]] if was[i] else 0.0
    floor = reward / (1.0 - gamma)
    seed = np.zeros(m, dtype=np.bool_)
    eps = np.zeros(m, dtype=np.float64)  # how far each state's backup may have fallen
    for i in range(m):
        if not was[i]:
            seed[i] = True
            for a in range(8):  # a new neighbour: more moves, but a lower slip average too
                t = nb[i, a]
                if t >= 0 and was[t]:
                    seed[t] = True
                    eps[t] += gamma * p_fail * max(0.0, _best_neighbour(t, nb, was, old) - floor[i])
        elif old_r[i] != reward[i]:
            seed[i] = True
            eps[i] += max(0.0, old_r[i] - reward[i])
    drop = _drops(nb, eps, was, old, old_r, floor, gamma, p_fail, 0.1 * rtol)
    v0 = np.empty(m, dtype=np.float64)
    for i in range(m):
        v0[i] = max(old[i] - drop[i], floor[i]) if was[i] else floor[i]
        if drop[i] > 0.0:
            seed[i] = True
        if was[i] and v0[i] > old[i]:  # its floor rose past its value: its neighbours gain
            for a in range(8):
                if nb[i, a] >= 0:
                    seed[nb[i, a]] = True
    return v0, np.flatnonzero(seed)


@njit(cache=True)
def _best_neighbour(i, nb, was, old):
    best = -np.inf
    for a in range(8):
        t = nb[i, a]
        if t >= 0 and was[t] and old[t] > best:
            best = old[t]
    return best


@njit(cache=True)
def _drops(nb, eps, was, old, old_r, floor, gamma, p_fail, cut):
    """How far each value can have fallen when each state i's backup fell by at most eps[i].

    With V the last solution, V' the new one and pi the last greedy policy, V - V' <= eps +
    gamma P_pi (V - V'), so the drop D solves D = eps + gamma P_pi D: eps discounted along
    where the robot was heading, plus the slip's share of its neighbours' drops (a state that
    stayed: D = eps / (1 - gamma)). A state whose path led away from the change gets only the
    slip's leak, not the whole drop. Solved by a worklist from D = 0; growth below ``cut``
    relative to the lowered value is not followed (within tolerance). A state cannot fall below
    ``floor`` (staying forever), so D is capped there; one that may lose more than half its
    value is given the whole cap at once: it restarts from the floor, as in a cold solve,
    rather than from a difference of two near-equal numbers.
    """
    m = nb.shape[0]
    succ = np.full(m, -2, dtype=np.int64)  # the last greedy move's target, found when needed
    k = np.zeros(m, dtype=np.int64)
    drop = np.zeros(m, dtype=np.float64)
    queue = np.empty(m, dtype=np.int64)
    queued = np.zeros(m, dtype=np.bool_)
    head, size = 0, 0
    for i in range(m):
        if eps[i] > 0.0:
            queue[size] = i
            queued[i] = True
            size += 1
    while size > 0:
        i = queue[head]
        head = head + 1 if head + 1 < m else 0
        size -= 1
        queued[i] = False
        if succ[i] == -2:
            succ[i], k[i] = _last_move(i, nb, was, old, old_r, gamma, p_fail)
        if succ[i] < 0:  # it stayed: only its own change lowers it
            d = eps[i] / (1.0 - gamma)
        else:
            total = 0.0
            for a in range(8):
                t = nb[i, a]
                if t >= 0 and was[t]:
                    total += drop[t]
            d = eps[i] + gamma * ((1.0 - p_fail) * drop[succ[i]] + p_fail * total / k[i])
        cap = max(0.0, old[i] - floor[i])
        d = cap if old[i] > 0.0 and d > 0.5 * old[i] else min(d, cap)
        grew = d - drop[i]
        if grew <= cut * abs(old[i] - d) or d <= 1e-300:
            continue
        drop[i] = d
        for a in range(8):
            t = nb[i, a]
            if t < 0 or not was[t] or queued[t]:
                continue
            if succ[t] == -2:
                succ[t], k[t] = _last_move(t, nb, was, old, old_r, gamma, p_fail)
            # How much of the growth reaches t: the slip's share, and the move's if it heads here.
            share = gamma * p_fail / k[t] + (gamma * (1.0 - p_fail) if succ[t] == i else 0.0)
            if succ[t] >= 0 and share * grew > cut * abs(old[t] - drop[t]):
                queued[t] = True
                queue[(head + size) % m] = t
                size += 1
    return drop


@njit(cache=True)
def _last_move(i, nb, was, old, old_r, gamma, p_fail):
    """The last solve's greedy action at state i, ``(succ, k)``: the best neighbour a move heads
    for, or -1 where staying forever, R / (1 - gamma), is worth at least that move (read off
    the reward, not the value itself: a value left above its backup, within tolerance, would
    pass for a stay and never be lowered); k its number of last neighbours."""
    total, k, best, best_value = 0.0, 0, -1, -np.inf
    for a in range(8):
        t = nb[i, a]
        if t >= 0 and was[t]:
            total += old[t]
            k += 1
            if old[t] > best_value:
                best, best_value = t, old[t]
    if k == 0:
        return -1, 1
    move = old_r[i] + gamma * ((1.0 - p_fail) * best_value + p_fail * total / k)
    return (best if old_r[i] / (1.0 - gamma) < move else -1), k


@njit(cache=True)
def remember(states, value, reward, was_state, old_value, old_reward):
    """Keep a solve for the next one's :func:`carry_over` (cell-indexed, so that states
    renumbered by new cells are found again)."""
    was_state[:] = False
    for i in range(states.shape[0]):
        s = states[i]
        was_state[s] = True
        old_value[s] = value[i]
        old_reward[s] = reward[i]
