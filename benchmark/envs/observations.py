"""How the environment hands the robots' protocol observations to a learner, and the matching
spaces: the ``dict`` format (a ``Dict`` of the observation's parts) and its centralised state.
The ``image`` and ``flat`` formats are in :mod:`benchmark.envs.arrays`.

Each format is a space builder and an encoder of the team's observation of one step
(:class:`~benchmark.sim.world.TeamObservation`, read once per step), so another format is
another pair chosen by the environment's constructor (:data:`benchmark.envs.arrays.FORMATS`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from benchmark.sim.world import TeamObservation


def dict_space(shape: tuple[int, int], n_robots: int, t_max: int) -> spaces.Dict:
    """The space of :func:`dict_observation` on ``shape`` maps with ``n_robots`` robots."""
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


def dict_observations(team: TeamObservation) -> list[dict[str, Any]]:
    """Each robot's observation as views of the team's arrays, one robot's rows each (a
    never-met teammate at (-1, -1), seen at -1): hand over a team nothing else reads."""
    maps, positions = team.local_maps, team.positions
    mates, seen_at = team.teammate_positions, team.teammate_seen_at
    return [
        {
            "local_map": maps[i],
            "position": positions[i],
            "teammate_positions": mates[i],
            "teammate_seen_at": seen_at[i],
            "goal_unreachable": int(unreachable),
        }
        for i, unreachable in enumerate(team.goal_unreachable)
    ]


def state_space(shape: tuple[int, int], n_robots: int) -> spaces.Box:
    """The space of :func:`state_array`."""
    return spaces.Box(-1, 1, shape=(2 * n_robots, *shape), dtype=np.int8)


def state_array(maps: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """Every robot's own map (``maps``: int8[N, H, W]), then a mask of each robot's cell
    (``positions``: int64[N, 2]): int8[2N, H, W], what the team knows, never the ground truth."""
    n, h, w = maps.shape
    out = np.zeros((2 * n, h, w), dtype=np.int8)
    out[:n] = maps
    rows, cols = positions.T
    out[n + np.arange(n), rows, cols] = 1
    return out
