"""The compiled step of the batched environment: K episodes advanced together, one slot per
thread (numba ``prange``), each by the simulator's own kernels in the simulator's own order
(:meth:`benchmark.sim.world.World.play`), so a slot plays exactly what a
:class:`~benchmark.sim.world.World` would. No Python runs per slot or robot on this path.

Arrays are the batched env's (:mod:`benchmark.envs.batched`): slot first, flat cells.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from benchmark.api import search
from benchmark.api.sectors import sector_keys
from benchmark.sim import kernels
from benchmark.sim.maps import UNKNOWN


@njit(cache=True)
def sense_and_talk(
    k, t, h, w, truth, sight, off_r, off_c, explorable, pos, maps, team_known, radio_until,
    seen_pos, seen_at, scan_fail, comm_fail, pairs, comm_range, down_steps, known,
    rec_pos, rec_known, rec_in_range, rec_exchanged, rec_failed,
):  # fmt: skip
    """Steps 4 and 5 of slot ``k`` at step ``t`` (scan, exchange) and their records; at
    ``t = 0``, its placement (its arrays already reset)."""
    known[k] += kernels.scan(
        truth[k], h, w, sight[k], off_r, off_c, pos[k], maps[k], scan_fail[k, t],
        team_known[k], explorable[k],
    )  # fmt: skip
    in_range, exchanged, failed = kernels.exchange(
        truth[k], w, comm_range, pos[k], maps[k], pairs, radio_until[k], t, down_steps,
        comm_fail[k, t], seen_pos[k], seen_at[k],
    )  # fmt: skip
    for i in range(pos.shape[1]):
        rec_pos[k, t, i, 0] = pos[k, i, 0]
        rec_pos[k, t, i, 1] = pos[k, i, 1]
    rec_known[k, t] = known[k]
    rec_in_range[k, t] = in_range
    rec_exchanged[k, t] = exchanged
    rec_failed[k, t] = failed


@njit(cache=True)
def _play_one(
    k, moves, goals, h, w, truth, sight, off_r, off_c, explorable, pos, maps, team_known,
    radio_until, seen_pos, seen_at, act_fail, act_choice, scan_fail, comm_fail, pairs,
    comm_range, down_steps, step, known,
    rec_pos, rec_known, rec_in_range, rec_exchanged, rec_failed, rec_collisions,
    rec_act_failed, rec_unreachable,
):  # fmt: skip
    """One step of slot ``k`` (:meth:`World.play`): robot i moves ``moves[k, i]``, or towards
    the flat cell ``goals[k, i]`` where that is not -1, routed on its own map as the simulator
    routes a policy's goal."""
    n = pos.shape[1]
    step[k] += 1
    t = step[k]
    chosen = np.empty(n, dtype=np.int64)
    for i in range(n):
        goal = goals[k, i]
        if goal < 0:
            chosen[i] = moves[k, i]
            rec_unreachable[k, t, i] = False
            continue
        m = search.first_move(maps[k, i], h, w, pos[k, i, 0], pos[k, i, 1], goal // w, goal % w)
        rec_unreachable[k, t, i] = m < 0
        chosen[i] = max(m, 0)
    kernels.apply_moves(
        truth[k], h, w, pos[k], chosen, act_fail[k, t], act_choice[k, t],
        rec_collisions[k, t], rec_act_failed[k, t],
    )  # fmt: skip
    sense_and_talk(
        k, t, h, w, truth, sight, off_r, off_c, explorable, pos, maps, team_known,
        radio_until, seen_pos, seen_at, scan_fail, comm_fail, pairs, comm_range, down_steps,
        known, rec_pos, rec_known, rec_in_range, rec_exchanged, rec_failed,
    )  # fmt: skip


@njit(cache=True)
def _count_one(k, maps, explorable, before, after, distances, own_known, own_explorable, moved,
               directions, h, w, table, best):  # fmt: skip
    """Slot ``k``'s robots: the cells each map knows, the explorable ones among them, the
    distance from ``before`` to ``after`` (as :func:`benchmark.envs.tally.tally`), and with
    ``directions`` the least ``cost * H * W + cell`` per sector over each robot's reachable
    frontier cells (as :func:`benchmark.envs.directions.team_targets`)."""
    n, cells = maps.shape[1], maps.shape[2]
    for i in range(n):
        a = 0
        b = 0
        for c in range(cells):
            if maps[k, i, c] != UNKNOWN:
                a += 1
                if explorable[k, c]:
                    b += 1
        own_known[k, i] = a
        own_explorable[k, i] = b
        d = abs(after[k, i, 0] - before[k, i, 0]) + abs(after[k, i, 1] - before[k, i, 1])
        moved[k, i] = distances[d]
        if directions:
            _best_one(k, i, maps, h, w, after, table, best)


@njit(cache=True)
def _best_one(k, i, maps, h, w, pos, table, best):
    sector_keys(maps[k, i], h, w, pos[k, i, 0] * w + pos[k, i, 1], table, best[k, i])


# The drivers: one loop over the active slots, serial or one slot per thread. Two functions,
# not one compiled twice, so that numba's disk cache keeps both.


@njit(cache=True)
def play_serial(active, play_args, count_args):
    for k in range(active.shape[0]):
        if active[k]:
            _play_one(k, *play_args)
            _count_one(k, *count_args)


@njit(cache=True, parallel=True)
def play_parallel(active, play_args, count_args):
    for k in prange(active.shape[0]):
        if active[k]:
            _play_one(k, *play_args)
            _count_one(k, *count_args)


@njit(cache=True)
def count_serial(active, count_args):
    for k in range(active.shape[0]):
        if active[k]:
            _count_one(k, *count_args)


@njit(cache=True, parallel=True)
def count_parallel(active, count_args):
    for k in prange(active.shape[0]):
        if active[k]:
            _count_one(k, *count_args)
