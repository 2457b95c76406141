"""How the environment hands the robots' protocol observations to a learner, and the matching
spaces: the ``dict`` format (a ``Dict`` of the observation's parts) and its centralised state.
The ``image`` and ``flat`` formats are in :mod:`benchmark.envs.arrays`, ``egocentric`` in
:mod:`benchmark.envs.egocentric`.

Each format is a space builder and an encoder of the teams' observations of one step
(:class:`~benchmark.envs.team_batch.TeamBatch`, K episodes of N robots, read once per step)
returning [K, N, ...] arrays, so another format is another entry of the registry the
environment's constructor chooses from (:data:`benchmark.envs.arrays.FORMATS`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from numba import njit

from benchmark.envs.team_batch import TeamBatch

DICT_KEYS = ("local_map", "position", "teammate_positions", "teammate_seen_at", "goal_unreachable")


def dict_space(shape: tuple[int, int], n_robots: int, t_max: int) -> spaces.Dict:
    """The space of one robot's :func:`dict_batch` entry on ``shape`` maps with ``n_robots``
    robots."""
    h, w = shape
    side = max(h, w) - 1
    return spaces.Dict(
        {
            "local_map": spaces.Box(-1, 1, shape=(h, w), dtype=np.int8),
            "position": spaces.Box(0, side, shape=(2,), dtype=np.int64),
            "teammate_positions": spaces.Box(-1, side, shape=(n_robots, 2), dtype=np.int64),
            "teammate_seen_at": spaces.Box(-1, t_max, shape=(n_robots,), dtype=np.int64),
            "goal_unreachable": spaces.Discrete(2),
        }
    )


def dict_batch(batch: TeamBatch, layout: str = "chw") -> dict[str, np.ndarray]:
    """The dict format of K teams: each key's [K, N, ...] array, the batch's own arrays (views,
    no copies: hand over a batch nothing else reads), ``goal_unreachable`` int64[K, N]; the
    layout is chw (there are no planes)."""
    return {
        "local_map": batch.local_maps,
        "position": batch.positions,
        "teammate_positions": batch.teammate_positions,
        "teammate_seen_at": batch.teammate_seen_at,
        "goal_unreachable": batch.goal_unreachable.astype(np.int64),
    }


def dict_per_robot(encoded: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """One team's (K = 1) :func:`dict_batch` as a dict per robot, views of its rows, with
    ``goal_unreachable`` a Python int (what the ``Discrete`` space holds)."""
    maps, positions = encoded["local_map"][0], encoded["position"][0]
    mates, seen_at = encoded["teammate_positions"][0], encoded["teammate_seen_at"][0]
    return [
        {
            "local_map": maps[i],
            "position": positions[i],
            "teammate_positions": mates[i],
            "teammate_seen_at": seen_at[i],
            "goal_unreachable": unreachable,
        }
        for i, unreachable in enumerate(encoded["goal_unreachable"][0].tolist())
    ]


def state_space(shape: tuple[int, int], n_robots: int) -> spaces.Box:
    """The space of one episode's :func:`state_array`."""
    return spaces.Box(-1, 1, shape=(2 * n_robots, *shape), dtype=np.int8)


def state_array(maps: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """Every robot's own map (``maps``: int8[K, N, H, W]), then a mask of each robot's cell
    (``positions``: int64[K, N, 2]): int8[K, 2N, H, W], what the team knows, never the ground
    truth."""
    k, n, h, w = maps.shape
    out = np.zeros((k, 2 * n, h, w), dtype=np.int8)
    _fill_state(maps, positions, out)
    return out


@njit(cache=True)
def _fill_state(maps, positions, out):
    k_count, n = positions.shape[:2]
    for k in range(k_count):
        for i in range(n):
            out[k, i] = maps[k, i]
            out[k, n + i, positions[k, i, 0], positions[k, i, 1]] = 1
