"""The ``image`` and ``flat`` observation formats, which libraries that take one float array per
agent (SuperSuit's transforms, MLP and CNN policies) accept as they are, and the registry of all
formats the environment's ``observation_format`` names.

``image`` is float32[C, H, W] with ``C = 5`` planes of 0 and 1, in :data:`IMAGE_CHANNELS`'
order: the robot's free cells, obstacles and unknown cells, its own cell, and its teammates'
last known cells (never-met teammates nowhere). ``flat`` is that image ravelled, then the dict
format's numbers as they are: the position (row, col), every robot's last known cell (N x 2,
(-1, -1) never met), the steps they were seen at (N, -1 never met) and ``goal_unreachable``
(0 or 1), so it holds all the dict holds. States stack every robot's observation: image
float32[N * C, H, W], robot by robot; flat float32[N * L], robot by robot.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from benchmark.envs.observations import dict_observations, dict_space, state_array, state_space
from benchmark.sim.maps import FREE, OBSTACLE, UNKNOWN
from benchmark.sim.world import TeamObservation

IMAGE_CHANNELS = ("free", "obstacle", "unknown", "own_cell", "teammate_cells")
"""The image planes, in order."""


def scalar_bounds(shape: tuple[int, int], n_robots: int, t_max: int) -> tuple[np.ndarray, ...]:
    """Lower and upper bounds of the flat format's numbers after the image."""
    side = max(shape) - 1
    low = [0, 0] + [-1] * (2 * n_robots) + [-1] * n_robots + [0]
    high = [side, side] + [side] * (2 * n_robots) + [t_max] * n_robots + [1]
    return np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)


def image_space(shape: tuple[int, int], n_robots: int, t_max: int) -> spaces.Box:
    return spaces.Box(0, 1, shape=(len(IMAGE_CHANNELS), *shape), dtype=np.float32)


def flat_space(shape: tuple[int, int], n_robots: int, t_max: int) -> spaces.Box:
    low, high = scalar_bounds(shape, n_robots, t_max)
    cells = len(IMAGE_CHANNELS) * shape[0] * shape[1]
    low = np.concatenate([np.zeros(cells, np.float32), low])
    high = np.concatenate([np.ones(cells, np.float32), high])
    return spaces.Box(low, high, dtype=np.float32)


def team_images(team: TeamObservation) -> np.ndarray:
    """float32[N, C, H, W]: every robot's image, one fresh array."""
    maps, positions = team.local_maps, team.positions
    n, h, w = maps.shape
    out = np.zeros((n, len(IMAGE_CHANNELS), h, w), dtype=np.float32)
    out[:, 0] = maps == FREE
    out[:, 1] = maps == OBSTACLE
    out[:, 2] = maps == UNKNOWN
    robots = np.arange(n)
    out[robots, 3, positions[:, 0], positions[:, 1]] = 1
    met = (team.teammate_seen_at >= 0) & ~np.eye(n, dtype=bool)
    i, j = np.nonzero(met)
    cells = team.teammate_positions[i, j]
    out[i, 4, cells[:, 0], cells[:, 1]] = 1
    return out


def team_flats(team: TeamObservation) -> np.ndarray:
    """float32[N, L]: every robot's flat observation, one fresh array."""
    n = len(team.positions)
    return np.concatenate(
        [
            team_images(team).reshape(n, -1),
            team.positions,
            team.teammate_positions.reshape(n, -1),
            team.teammate_seen_at,
            np.array(team.goal_unreachable, dtype=np.float32)[:, None],
        ],
        axis=1,
        dtype=np.float32,
    )


@dataclass(frozen=True)
class ObservationFormat:
    """A format: its observation space, its encoder of a team's step (one observation per
    robot), and its centralised state's space and encoder."""

    space: Callable[[tuple[int, int], int, int], spaces.Space]
    encode: Callable[[TeamObservation], list[Any]]
    state_space: Callable[[tuple[int, int], int, int], spaces.Box]
    state: Callable[[TeamObservation], np.ndarray]


def _image_state_space(shape: tuple[int, int], n: int, t_max: int) -> spaces.Box:
    return spaces.Box(0, 1, shape=(n * len(IMAGE_CHANNELS), *shape), dtype=np.float32)


def _flat_state_space(shape: tuple[int, int], n: int, t_max: int) -> spaces.Box:
    one = flat_space(shape, n, t_max)
    return spaces.Box(np.tile(one.low, n), np.tile(one.high, n), dtype=np.float32)


FORMATS: dict[str, ObservationFormat] = {
    "dict": ObservationFormat(
        dict_space,
        dict_observations,
        lambda shape, n, t_max: state_space(shape, n),
        lambda team: state_array(team.local_maps, team.positions),
    ),
    "image": ObservationFormat(
        image_space,
        lambda team: list(team_images(team)),
        _image_state_space,
        lambda team: team_images(team).reshape(-1, *team.local_maps.shape[1:]),
    ),
    "flat": ObservationFormat(
        flat_space,
        lambda team: list(team_flats(team)),
        _flat_state_space,
        lambda team: team_flats(team).reshape(-1),
    ),
}
"""Observation formats by the name ``observation_format`` takes."""
