"""The ``directions`` action format, DME-DRL's: ``Discrete(8)``, direction k (N, NE, ..., NW)
meaning "go to the nearest frontier cell in my sector k" (:mod:`benchmark.api.sectors`), with an
``action_mask`` (int8[8], 1 where the sector holds a frontier reachable on the robot's own map)
in the observation, as PettingZoo's masked environments put it.

Each step is a fresh decision: the chosen sector's target becomes the robot's protocol goal,
which the simulator routes one step towards, as it routes a policy's. A library that wants
DME-DRL's "hold the target until reached" repeats the direction. A masked direction goes to the
nearest open sector (:func:`benchmark.envs.actions.resolve_directions`), as libraries that
sample without the mask need (some of PettingZoo's own tests do), or with ``strict`` is a
``ValueError``. When no sector holds a reachable frontier (the robot's map is explored, or it
is walled in) the mask is all zeros and every direction stays, as DME-DRL waits.

:func:`sector_cells` takes any leading batch shape (``[N, ...]`` one episode's team, ``[K, N,
...]`` K episodes stepped together), so one code finds every environment's targets.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from numba import njit

from benchmark.api import search
from benchmark.api.policy import Cell
from benchmark.api.sectors import N_DIRECTIONS, sector_keys, sector_table


def mask_space() -> spaces.Box:
    return spaces.Box(0, 1, shape=(N_DIRECTIONS,), dtype=np.int8)


def with_mask(space: spaces.Space) -> spaces.Dict:
    """``space`` with an ``action_mask``: a key added to a ``Dict``, else PettingZoo's
    ``Dict({"observation": space, "action_mask": ...})``."""
    if isinstance(space, spaces.Dict):
        return spaces.Dict({**space.spaces, "action_mask": mask_space()})
    return spaces.Dict({"observation": space, "action_mask": mask_space()})


def add_masks(observations: list[Any], masks: np.ndarray) -> list[dict[str, Any]]:
    """Each observation with its robot's row of ``masks`` (a fresh copy), as :func:`with_mask`."""
    out = []
    for obs, mask in zip(observations, masks.copy(), strict=True):
        if isinstance(obs, dict):
            out.append({**obs, "action_mask": mask})
        else:
            out.append({"observation": obs, "action_mask": mask})
    return out


def sector_cells(maps: np.ndarray, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each robot's target per direction as a flat cell ``row * W + col`` (-1 where masked),
    int64[..., 8], and the masks, int8[..., 8], for maps int8[..., H, W] and cells int[..., 2] of
    any leading shape (``[N]`` a team, ``[K, N]`` K teams): :func:`team_targets` as arrays."""
    best = _sector_keys(maps, positions)
    reachable = best != search.UNREACHABLE
    cells = np.where(reachable, best % (maps.shape[-2] * maps.shape[-1]), -1)
    return cells, reachable.astype(np.int8)


def team_targets(
    maps: np.ndarray, positions: np.ndarray
) -> tuple[list[list[Cell | None]], np.ndarray]:
    """Each robot's target per direction (None where masked) and the masks, int8[N, 8]: what
    :func:`benchmark.api.sectors.sector_targets` finds robot by robot, in one compiled call per
    team (:func:`_best_keys` over :func:`~benchmark.api.sectors.sector_keys`).
    ``tests/test_env_directions.py`` checks both agree with the sectors' definition."""
    best = _sector_keys(maps, positions)
    h, w = maps.shape[-2:]
    masks = (best != search.UNREACHABLE).astype(np.int8)
    cells = (best % (h * w)).tolist()  # lists: a step reads a few targets, each a tuple
    targets: list[list[Cell | None]] = [
        [(cell // w, cell % w) if ok else None for cell, ok in zip(row, open_, strict=True)]
        for row, open_ in zip(cells, masks.tolist(), strict=True)
    ]
    return targets, masks


def _sector_keys(maps: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """:func:`_best_keys` of maps int8[..., H, W] from cells int[..., 2], int64[..., 8]."""
    lead, (h, w) = maps.shape[:-2], maps.shape[-2:]
    if positions.shape != (*lead, 2):
        raise ValueError(f"positions have shape {positions.shape}, not {(*lead, 2)} (the maps')")
    flat = np.ascontiguousarray(maps, dtype=np.int8).reshape(-1, h * w)
    cells = positions.reshape(-1, 2)
    sources = (cells[:, 0] * w + cells[:, 1]).astype(np.int64)
    return _best_keys(flat, h, w, sources, sector_table(h, w)).reshape(*lead, N_DIRECTIONS)


@njit(cache=True)
def _best_keys(maps, h, w, sources, table):
    """int64[N, 8]: per robot and sector, the least ``cost * H * W + cell`` over its reachable
    frontier cells but its own (UNREACHABLE where the sector has none)."""
    best = np.empty((maps.shape[0], N_DIRECTIONS), dtype=np.int64)
    for i in range(maps.shape[0]):
        sector_keys(maps[i], h, w, sources[i], table, best[i])
    return best


def add_direction_infos(
    infos: dict[str, dict[str, Any]], taken: list[int], masks: np.ndarray | None = None
) -> None:
    """Adds to each agent's infos ``direction_taken``, the sector its direction took in the step
    (-1: none, at reset, left out, a protocol Action, or no sector open), and with ``masks`` its
    ``action_mask``, a fresh copy of its observation's (where AgileRL reads it)."""
    for info, k in zip(infos.values(), taken, strict=True):
        info["direction_taken"] = k
    if masks is not None:
        for info, mask in zip(infos.values(), masks.copy(), strict=True):
            info["action_mask"] = mask
