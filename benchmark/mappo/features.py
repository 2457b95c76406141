"""What MAPPO's networks read at a decision, the same on every map size: the environment's
``egocentric`` image of the robot (:mod:`benchmark.envs.egocentric`, at radius :data:`RADIUS`)
and 24 sector numbers: the ``directions`` mask, each open sector's closeness (``C / (C + d)``,
d its nearest frontier's path distance on the robot's own map) and the sector the robot's
direction took in the last step, one-hot.

Training reads the image from the batched environment and the numbers from its sector search
(:meth:`benchmark.envs.batched.BatchedExplorationEnv.sector_distances`); a benchmark run builds
both here from the robot's protocol :class:`~benchmark.api.policy.Observation` with the public
interface alone, since an isolated policy process holds the interface and its method's package
only, never the simulator the environment imports. ``tests/test_mappo_features.py`` checks on
real episodes that the two agree exactly, image, mask, distances and targets.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from benchmark.api.policy import Cell, Observation
from benchmark.api.sectors import N_DIRECTIONS, sector_targets

RADIUS = 6
"""The egocentric window reaches 6 cells each side (13 x 13 pixels): the sensor and radio
ranges (4 on every track) and a margin; the pooled whole map gives the rest. The environment's
default (18, 37 pixels) costs 8 times the inputs, which a CPU pays in every update."""
CHANNELS = 12
"""The egocentric planes (``benchmark.envs.egocentric.EGOCENTRIC_CHANNELS``)."""
CLOSE = 10.0
"""Closeness is 1/2 at 10 cells: distances on a 20x20 map and on a 200x200 one read alike."""
SECTOR_FEATURES = 3 * N_DIRECTIONS
"""Mask, closeness and the last direction taken."""
NO_DIRECTION = -1
"""The last direction of a robot that has none: an episode's first step, or a stay."""

_FREE, _OBSTACLE, _UNKNOWN, _OUTSIDE = 0, 1, -1, 2


def side(radius: int = RADIUS) -> int:
    return 2 * radius + 1


def input_size(radius: int = RADIUS) -> int:
    """Numbers one robot's input holds: the image ravelled, then the sector numbers."""
    return CHANNELS * side(radius) ** 2 + SECTOR_FEATURES


def radius_of(size: int) -> int:
    """The window's radius of an input of ``size`` numbers (:func:`input_size`'s inverse)."""
    radius = (round(((size - SECTOR_FEATURES) / CHANNELS) ** 0.5) - 1) // 2
    if input_size(radius) != size:
        raise ValueError(f"{size} numbers are no egocentric input of any radius")
    return radius


def sector_features(masks: np.ndarray, distances: np.ndarray, last: np.ndarray) -> np.ndarray:
    """float32[..., 24] from masks int8[..., 8], distances float[..., 8] (inf where masked) and
    the last directions int[...] (-1: none), of any leading shape."""
    open_ = masks.astype(bool)
    closeness = np.where(open_, CLOSE / (CLOSE + np.where(open_, distances, 0.0)), 0.0)
    one_hot = np.arange(N_DIRECTIONS) == np.asarray(last)[..., None]
    return np.concatenate([open_, closeness, one_hot], axis=-1).astype(np.float32)


def network_input(images: np.ndarray, features: np.ndarray) -> np.ndarray:
    """float32[..., input_size]: images [..., 12, S, S] ravelled, then the sector numbers."""
    flat = images.reshape(*images.shape[:-3], -1)
    return np.concatenate([flat, features], axis=-1, dtype=np.float32)


@dataclass(frozen=True)
class DecisionInput:
    values: np.ndarray
    """float32[input_size]: what the actor reads."""
    mask: np.ndarray
    """int8[8]: 1 where the sector holds a frontier reachable on the robot's own map."""
    targets: list[Cell | None]
    """Each direction's frontier target (None where masked), as the environment routes it."""


def decision_input(obs: Observation, last: int, radius: int = RADIUS) -> DecisionInput:
    """The robot's input, mask and targets, ``last`` the sector it took in the last step."""
    targets, distances = sector_targets(obs.local_map, obs.position)
    mask = np.isfinite(distances).astype(np.int8)
    features = sector_features(mask, distances, np.array(last))
    return DecisionInput(network_input(egocentric_image(obs, radius), features), mask, targets)


# ------------------------------------------------------------------ the egocentric image


@cache
def _blocks(length: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    """The pooled map's blocks along an axis, as the environment's ``block_edges``: cells
    ``lo[b]`` to ``hi[b]`` (excluded), each at least one cell."""
    lo = np.arange(count + 1) * length // count
    return lo[:-1], np.maximum(lo[1:], lo[:-1] + 1)


@cache
def _pooling(h: int, w: int, s: int) -> tuple[tuple, np.ndarray]:
    """The corners of every block in a summed-area table (rows then columns, each as index
    arrays that broadcast to [S, S]) and each block's 1 / cells, for an H x W map."""
    (r0, r1), (c0, c1) = _blocks(h, s), _blocks(w, s)
    rows, cols = (r1[:, None], r0[:, None]), (c1[None, :], c0[None, :])
    corners = tuple((r, c) for r in rows for c in cols)  # (r1,c1), (r1,c0), (r0,c1), (r0,c0)
    return corners, np.outer(1.0 / (r1 - r0), 1.0 / (c1 - c0))


def _pooled(local: np.ndarray, s: int) -> np.ndarray:
    """float64[3, S, S]: the share of free, obstacle and unknown cells in every block, from one
    summed-area table of the three (one cumulative sum, not three: this runs every decision)."""
    h, w = local.shape
    table = np.zeros((3, h + 1, w + 1), dtype=np.int32)
    hits = np.stack([local == _FREE, local == _OBSTACLE, local == _UNKNOWN])
    np.cumsum(hits, axis=1, out=table[:, 1:, 1:])
    np.cumsum(table[:, 1:, 1:], axis=2, out=table[:, 1:, 1:])
    (a, b, c, d), scales = _pooling(h, w, s)
    counts = table[:, a[0], a[1]] - table[:, b[0], b[1]] - table[:, c[0], c[1]]
    return (counts + table[:, d[0], d[1]]) * scales  # the order of the per-channel sums


def _in_block(cell: int, edges: tuple) -> np.ndarray:
    return (edges[0] <= cell) & (cell < edges[1])


def egocentric_image(obs: Observation, radius: int = RADIUS) -> np.ndarray:
    """float32[12, S, S]: the environment's ``egocentric`` ``chw`` planes of this robot."""
    local = obs.local_map
    h, w = local.shape
    s = side(radius)
    planes = np.zeros((CHANNELS, s, s), dtype=np.float32)
    r0, c0 = obs.position
    padded = np.full((h + 2 * radius, w + 2 * radius), _OUTSIDE, dtype=np.int8)
    padded[radius : radius + h, radius : radius + w] = local
    near = padded[r0 : r0 + s, c0 : c0 + s]
    planes[0] = near == _FREE
    planes[1] = (near == _OBSTACLE) | (near == _OUTSIDE)  # outside counts as obstacle
    planes[2] = near == _UNKNOWN
    planes[3] = near == _OUTSIDE
    rows, cols = _blocks(h, s), _blocks(w, s)
    if h <= s and w <= s:  # each block one cell (nearest-neighbour)
        picked = local[np.ix_(rows[0], cols[0])]
        for channel, value in ((5, _FREE), (6, _OBSTACLE), (7, _UNKNOWN)):
            planes[channel] = picked == value
    else:
        planes[5:8] = _pooled(local, s)
    planes[8] = np.outer(_in_block(r0, rows), _in_block(c0, cols))
    for j, cell in enumerate(obs.teammate_positions):
        if j == obs.robot or cell is None or obs.teammate_seen_at[j] < 0:
            continue
        r, c = cell
        if abs(r - r0) <= radius and abs(c - c0) <= radius:
            planes[4, r - r0 + radius, c - c0 + radius] = 1
        planes[9] = np.maximum(planes[9], np.outer(_in_block(r, rows), _in_block(c, cols)))
    planes[10] = r0 / max(h - 1, 1)
    planes[11] = c0 / max(w - 1, 1)
    return planes
