"""The ``egocentric`` observation format: one image of S x S cells whatever the map's size
(S = 2R + 1, R the ``egocentric_radius``, :data:`RADIUS` by default), so one network trains on a
track's 20x20 maps and plays another's 200x200 ones.

Its :data:`EGOCENTRIC_CHANNELS` planes, in order:

- ``near_*``: the robot's own map in a window of S x S cells centred on it: free, obstacle,
  unknown, and ``outside`` the map (those cells also obstacles, as the protocol counts them);
  ``near_teammates``, the met teammates' last known cells inside the window;
- ``map_*``: the robot's whole map pooled to S x S blocks: the fraction of each block's cells
  known free, obstacle and unknown (a map smaller than the image is scaled up, each block one
  cell, nearest-neighbour; a larger one, each block about H / S cells); ``map_own_cell`` and
  ``map_teammates``, the blocks holding the robot's cell and its met teammates' last known
  cells;
- ``row``, ``col``: the robot's position normalised to 0 .. 1 (``row / (H - 1)``), every cell.

R = 18 covers the sensor and communication ranges (4 on every track) four times over, and makes
the image 37 pixels wide, what SB3's NatureCNN needs (36 at least); a smaller R costs less (the
cost is per pixel). The layouts are :mod:`benchmark.envs.planes`': chw float32 with the
fractions as they are, hwc uint8 with them times 255, rounded. One compiled pass fills a batch
of K x N robots (:func:`_fill`); the state stacks every robot's image.
"""

from __future__ import annotations

from functools import cache

import numpy as np
from gymnasium import spaces
from numba import njit

from benchmark.envs.planes import planes_box, planes_out, stack_robots
from benchmark.envs.team_batch import TeamBatch
from benchmark.sim.maps import FREE, OBSTACLE

RADIUS = 18
"""Cells the near window reaches from the robot on each side, by default
(``egocentric_radius``)."""
SIDE = 2 * RADIUS + 1
"""The image's height and width by default (the near window's, and the pooled map's)."""
EGOCENTRIC_CHANNELS = (
    "near_free", "near_obstacle", "near_unknown", "near_outside", "near_teammates",
    "map_free", "map_obstacle", "map_unknown", "map_own_cell", "map_teammates",
    "row", "col",
)  # fmt: skip
"""The egocentric planes, in order."""


def space(layout: str, radius: int = RADIUS) -> spaces.Box:
    """One robot's egocentric image, the same on every map size."""
    return planes_box(len(EGOCENTRIC_CHANNELS), (2 * radius + 1,) * 2, layout)


def state_space(n_robots: int, layout: str, radius: int = RADIUS) -> spaces.Box:
    """The team's images stacked (:func:`benchmark.envs.planes.stack_robots`)."""
    return planes_box(n_robots * len(EGOCENTRIC_CHANNELS), (2 * radius + 1,) * 2, layout)


def encode(batch: TeamBatch, layout: str = "chw", radius: int = RADIUS) -> np.ndarray:
    """Every robot's egocentric image, [K, N, C, S, S] (chw) or [K, N, S, S, C] (hwc), S = 2 *
    ``radius`` + 1, one fresh array."""
    k, n, h, w = batch.local_maps.shape
    side = 2 * radius + 1
    # Not zeroed here: the kernel zeroes each robot's image while it is in cache (a fresh
    # zeroed array's first writes cost as much as the whole fill on 20x20 maps).
    out, planes, one = planes_out(k, n, len(EGOCENTRIC_CHANNELS), (side, side), layout, False)
    (rows, inv_rows), (cols, inv_cols) = block_edges(h, side), block_edges(w, side)
    _fill(
        batch.local_maps, batch.positions, batch.teammate_positions, batch.teammate_seen_at,
        rows, cols, inv_rows, inv_cols, one, 0.5 if layout == "hwc" else 0.0, planes, out,
    )  # fmt: skip
    return out


def state(batch: TeamBatch, layout: str = "chw", radius: int = RADIUS) -> np.ndarray:
    """[K, N * C, S, S] (chw) or [K, S, S, N * C] (hwc)."""
    return stack_robots(encode(batch, layout, radius), layout)


@cache
def block_edges(length: int, side: int = SIDE) -> tuple[np.ndarray, np.ndarray]:
    """The pooled map's ``side`` blocks along an axis of ``length`` cells: int64[2, side],
    block b covering cells ``lo[b]`` (row 0) to ``hi[b]`` (row 1, excluded), and
    float64[side], one over each block's length. ``lo = b * length // side``, ``hi`` the next
    block's ``lo``, or ``lo + 1`` where that is no further (a map smaller than the image: each
    block one cell, nearest-neighbour). Built once per length, read-only."""
    lo = np.arange(side + 1) * length // side
    edges = np.stack([lo[:-1], np.maximum(lo[1:], lo[:-1] + 1)])
    inverse = 1.0 / (edges[1] - edges[0])
    edges.flags.writeable = inverse.flags.writeable = False
    return edges, inverse


@njit(cache=True)
def _fill(maps, positions, mates, seen_at, rows, cols, inv_rows, inv_cols, one, half, out, raw):
    """Writes every robot's planes into ``out`` ([K, N, C, SIDE, SIDE], any strides), a view
    of ``raw`` ([K, N, ...], C-contiguous, zeroed here robot by robot, in cache: through the
    strided view it took longer than the planes): a full cell is ``one``, a fraction f is
    ``f * one + half`` (half rounds it for uint8)."""
    k_count, n, h, w = maps.shape
    side = out.shape[-1]
    radius = side // 2
    scaled_up = h <= side and w <= side
    scales = np.outer(inv_rows, inv_cols) * one
    for k in range(k_count):
        for i in range(n):
            local, planes = maps[k, i], out[k, i]
            raw[k, i] = 0
            r0, c0 = positions[k, i, 0], positions[k, i, 1]
            for a in range(side):
                r = r0 - radius + a
                for b in range(side):
                    c = c0 - radius + b
                    if r < 0 or r >= h or c < 0 or c >= w:
                        planes[1, a, b] = one
                        planes[3, a, b] = one
                    else:
                        v = local[r, c]
                        planes[0 if v == FREE else (1 if v == OBSTACLE else 2), a, b] = one
            if scaled_up:
                _scale_up(local, rows, cols, one, planes)
            else:
                _pool(local, rows, cols, scales, half, planes)
            _mark(planes, 8, r0, c0, rows, cols, one)
            for j in range(n):
                if j == i or seen_at[k, i, j] < 0:
                    continue
                r, c = mates[k, i, j, 0], mates[k, i, j, 1]
                if abs(r - r0) <= radius and abs(c - c0) <= radius:
                    planes[4, r - r0 + radius, c - c0 + radius] = one
                _mark(planes, 9, r, c, rows, cols, one)
            planes[10] = r0 / max(h - 1, 1) * one + half
            planes[11] = c0 / max(w - 1, 1) * one + half


@njit(cache=True)
def _scale_up(local, rows, cols, one, planes):
    """The ``map_*`` planes of a map no larger than the image: each block one cell, so each
    fraction 0 or 1 (4 times faster than :func:`_pool`'s counts)."""
    side = rows.shape[1]
    for a in range(side):
        r = rows[0, a]
        for b in range(side):
            v = local[r, cols[0, b]]
            planes[5 if v == FREE else (6 if v == OBSTACLE else 7), a, b] = one


@njit(cache=True)
def _pool(local, rows, cols, scales, half, planes):
    """The ``map_*`` fractions of one robot's map, block by block: each count times its
    block's ``scales`` (``one`` over the block's cells; multiplied, as a division per block
    took 3 times longer), none written where 0."""
    side = rows.shape[1]
    for a in range(side):
        for b in range(side):
            free = obstacle = 0
            for r in range(rows[0, a], rows[1, a]):
                for c in range(cols[0, b], cols[1, b]):
                    v = local[r, c]
                    free += v == FREE
                    obstacle += v == OBSTACLE
            unknown = (rows[1, a] - rows[0, a]) * (cols[1, b] - cols[0, b]) - free - obstacle
            if free:
                planes[5, a, b] = free * scales[a, b] + half
            if obstacle:
                planes[6, a, b] = obstacle * scales[a, b] + half
            if unknown:
                planes[7, a, b] = unknown * scales[a, b] + half


@njit(cache=True)
def _mark(planes, channel, r, c, rows, cols, one):
    """``one`` on ``channel`` at every block holding cell (r, c) (several where scaled up)."""
    side = rows.shape[1]
    for a in range(side):
        if rows[0, a] <= r < rows[1, a]:
            for b in range(side):
                if cols[0, b] <= c < cols[1, b]:
                    planes[channel, a, b] = one
