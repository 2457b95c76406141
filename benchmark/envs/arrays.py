"""The ``image`` and ``flat`` observation formats, which libraries that take one array per
agent (SuperSuit's transforms, MLP and CNN policies) accept as they are, and the registry of all
formats the environment's ``observation_format`` names.

``image`` holds ``C = 5`` planes, in :data:`IMAGE_CHANNELS`' order: the robot's free cells,
obstacles and unknown cells, its own cell, and its teammates' last known cells (never-met
teammates nowhere). Its ``image_layout`` (:data:`IMAGE_LAYOUTS`) is ``"chw"``, float32[C, H, W]
of 0 and 1, or ``"hwc"``, uint8[H, W, C] of 0 and 255: the image SB3's ``CnnPolicy`` takes
(``is_image_space``: uint8, 0..255) and BenchMARL's CNN too (channels last). ``flat`` is the
chw image ravelled, then the dict format's numbers as they are: the position (row, col), every
robot's last known cell (N x 2, (-1, -1) never met), the steps they were seen at (N, -1 never
met) and ``goal_unreachable`` (0 or 1), so it holds all the dict holds. States stack every
robot's observation: image float32[N * C, H, W] (hwc: uint8[H, W, N * C]), robot by robot;
flat float32[N * L], robot by robot.

Every encoder takes a :class:`~benchmark.envs.team_batch.TeamBatch` of K episodes and returns
[K, N, ...] (a state [K, ...]): the batched environment calls it on its stacked arrays, the
``ParallelEnv`` with K = 1, so both give the same bytes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces
from numba import njit

from benchmark.envs import egocentric
from benchmark.envs.observations import (
    dict_batch,
    dict_per_robot,
    dict_space,
    state_array,
    state_space,
)
from benchmark.envs.planes import IMAGE_LAYOUTS, planes_box, planes_out, stack_robots
from benchmark.envs.team_batch import TeamBatch
from benchmark.sim.maps import FREE, OBSTACLE

IMAGE_CHANNELS = ("free", "obstacle", "unknown", "own_cell", "teammate_cells")
"""The image planes, in order."""


def scalar_bounds(shape: tuple[int, int], n_robots: int, t_max: int) -> tuple[np.ndarray, ...]:
    """Lower and upper bounds of the flat format's numbers after the image."""
    side = max(shape) - 1
    low = [0, 0] + [-1] * (2 * n_robots) + [-1] * n_robots + [0]
    high = [side, side] + [side] * (2 * n_robots) + [t_max] * n_robots + [1]
    return np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)


def image_space(shape: tuple[int, int], n_robots: int, t_max: int) -> spaces.Box:
    """The chw image's space (``image_layout="chw"``)."""
    return planes_box(len(IMAGE_CHANNELS), shape, "chw")


def flat_space(shape: tuple[int, int], n_robots: int, t_max: int) -> spaces.Box:
    low, high = scalar_bounds(shape, n_robots, t_max)
    cells = len(IMAGE_CHANNELS) * shape[0] * shape[1]
    low = np.concatenate([np.zeros(cells, np.float32), low])
    high = np.concatenate([np.ones(cells, np.float32), high])
    return spaces.Box(low, high, dtype=np.float32)


def batch_images(batch: TeamBatch, layout: str = "chw") -> np.ndarray:
    """[K, N, C, H, W] (chw) or [K, N, H, W, C] (hwc): every robot's image, one fresh array."""
    k, n, h, w = batch.local_maps.shape
    out, planes, one = planes_out(k, n, len(IMAGE_CHANNELS), (h, w), layout)
    _image_planes(batch, one, planes)
    return out


def _image_planes(batch: TeamBatch, one: float, planes: np.ndarray) -> None:
    _fill_image(
        batch.local_maps, batch.positions, batch.teammate_positions, batch.teammate_seen_at,
        one, planes,
    )  # fmt: skip


@njit(cache=True)
def _fill_image(maps, positions, mates, seen_at, one, planes):
    """Writes every robot's image planes into ``planes`` ([K, N, C, H, W], zeroed, any
    strides), ``one`` where a plane holds: one compiled pass (numpy's took 3 times longer on
    one team)."""
    k_count, n, h, w = maps.shape
    for k in range(k_count):
        for i in range(n):
            local, image = maps[k, i], planes[k, i]
            for r in range(h):
                for c in range(w):
                    v = local[r, c]
                    image[0 if v == FREE else (1 if v == OBSTACLE else 2), r, c] = one
            image[3, positions[k, i, 0], positions[k, i, 1]] = one
            for j in range(n):
                if j != i and seen_at[k, i, j] >= 0:
                    image[4, mates[k, i, j, 0], mates[k, i, j, 1]] = one


def batch_flats(batch: TeamBatch) -> np.ndarray:
    """float32[K, N, L]: every robot's flat observation, one fresh array (the chw image
    written in place, then the numbers)."""
    k, n, h, w = batch.local_maps.shape
    cells = len(IMAGE_CHANNELS) * h * w
    out = np.zeros((k, n, cells + 3 * n + 3), dtype=np.float32)
    _image_planes(batch, 1.0, out[:, :, :cells].reshape(k, n, -1, h, w))
    out[:, :, cells : cells + 2] = batch.positions
    out[:, :, cells + 2 : cells + 2 + 2 * n] = batch.teammate_positions.reshape(k, n, -1)
    out[:, :, cells + 2 + 2 * n : -1] = batch.teammate_seen_at
    out[:, :, -1] = batch.goal_unreachable
    return out


@dataclass(frozen=True)
class Sizes:
    """What a format's spaces depend on: the environment's maps, team, horizon and layout."""

    shape: tuple[int, int]
    """The maps' height and width (a fixed-size format reads none of it)."""
    n_robots: int
    t_max: int
    image_layout: str = "chw"
    """One of :data:`IMAGE_LAYOUTS` (for ``image`` and ``egocentric``; the others take chw)."""


@dataclass(frozen=True)
class ObservationFormat:
    """A format: its observation space (one robot's), its encoder of K teams' step ([K, N,
    ...] arrays, or a dict of them), and its centralised state's space and encoder ([K, ...]).
    Encoders take the batch and the image layout."""

    space: Callable[[Sizes], spaces.Space]
    encode: Callable[[TeamBatch, str], Any]
    state_space: Callable[[Sizes], spaces.Box]
    state: Callable[[TeamBatch, str], np.ndarray]
    layouts: tuple[str, ...] = ("chw",)
    """The image layouts it takes."""
    any_size: bool = False
    """Its spaces are the same whatever the maps' size, so one environment may draw maps of
    several shapes (a dataset such as large-v1)."""


def _image_state_space(s: Sizes) -> spaces.Box:
    return planes_box(s.n_robots * len(IMAGE_CHANNELS), s.shape, s.image_layout)


def _flat_state_space(s: Sizes) -> spaces.Box:
    one = flat_space(s.shape, s.n_robots, s.t_max)
    return spaces.Box(np.tile(one.low, s.n_robots), np.tile(one.high, s.n_robots), dtype=np.float32)


def egocentric_format(radius: int) -> ObservationFormat:
    """The ``egocentric`` format with a window of ``radius`` cells each side."""
    return ObservationFormat(
        lambda s: egocentric.space(s.image_layout, radius),
        lambda batch, layout: egocentric.encode(batch, layout, radius),
        lambda s: egocentric.state_space(s.n_robots, s.image_layout, radius),
        lambda batch, layout: egocentric.state(batch, layout, radius),
        IMAGE_LAYOUTS,
        any_size=True,
    )


FORMATS: dict[str, ObservationFormat] = {
    "dict": ObservationFormat(
        lambda s: dict_space(s.shape, s.n_robots, s.t_max),
        dict_batch,
        lambda s: state_space(s.shape, s.n_robots),
        lambda batch, layout: state_array(batch.local_maps, batch.positions),
    ),
    "image": ObservationFormat(
        lambda s: planes_box(len(IMAGE_CHANNELS), s.shape, s.image_layout),
        batch_images,
        _image_state_space,
        lambda batch, layout: stack_robots(batch_images(batch, layout), layout),
        IMAGE_LAYOUTS,
    ),
    "flat": ObservationFormat(
        lambda s: flat_space(s.shape, s.n_robots, s.t_max),
        lambda batch, layout: batch_flats(batch),
        _flat_state_space,
        lambda batch, layout: batch_flats(batch).reshape(len(batch.step), -1),
    ),
    "egocentric": egocentric_format(egocentric.RADIUS),
}
"""Observation formats by the name ``observation_format`` takes (``egocentric`` with its
default radius)."""


def check_format(
    observation_format: str, image_layout: str, egocentric_radius: int | None = None
) -> ObservationFormat:
    """The format ``observation_format`` names, if it takes ``image_layout`` (and, for
    ``egocentric``, with ``egocentric_radius``, default :data:`egocentric.RADIUS`)."""
    if observation_format not in FORMATS:
        raise ValueError(f"observation_format {observation_format!r} is not one of {list(FORMATS)}")
    fmt = FORMATS[observation_format]
    if egocentric_radius is not None:
        if observation_format != "egocentric":
            raise ValueError(
                f"egocentric_radius applies to observation_format 'egocentric', not "
                f"{observation_format!r}"
            )
        radius = egocentric_radius
        if isinstance(radius, bool) or not isinstance(radius, int | np.integer) or radius < 1:
            raise ValueError(f"egocentric_radius must be a positive number of cells: {radius!r}")
        fmt = egocentric_format(int(radius))
    if image_layout not in IMAGE_LAYOUTS:
        raise ValueError(f"image_layout {image_layout!r} is not one of {list(IMAGE_LAYOUTS)}")
    if image_layout not in fmt.layouts:
        raise ValueError(
            f"image_layout {image_layout!r} does not apply to observation_format "
            f"{observation_format!r} (it takes {list(fmt.layouts)})"
        )
    return fmt


def per_robot(encoded: Any) -> list[Any]:
    """One team's (K = 1) encoded observations as one per robot: rows of the [1, N, ...]
    array (views of one fresh array), or a dict per robot."""
    if isinstance(encoded, dict):
        return dict_per_robot(encoded)
    return list(encoded[0])
