"""The ``directions`` action format, DME-DRL's: ``Discrete(8)``, direction k (N, NE, ..., NW)
meaning "go to the nearest frontier cell in my sector k" (:mod:`benchmark.api.sectors`), with an
``action_mask`` (int8[8], 1 where the sector holds a frontier reachable on the robot's own map)
in the observation, as PettingZoo's masked environments put it.

Each step is a fresh decision: the chosen sector's target becomes the robot's protocol goal,
which the simulator routes one step towards, as it routes a policy's. A library that wants
DME-DRL's "hold the target until reached" repeats the direction. When no sector holds a
reachable frontier (the robot's map is explored, or it is walled in) the mask is all zeros and
every direction stays, as DME-DRL waits; a masked direction otherwise is a ``ValueError``.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
from gymnasium import spaces
from numba import njit

from benchmark.api import search
from benchmark.api.policy import Action, Cell
from benchmark.api.sectors import N_DIRECTIONS, sector_of
from benchmark.envs.actions import move_index, to_action

_STAY = Action(0)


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


def team_targets(
    maps: np.ndarray, positions: np.ndarray
) -> tuple[list[list[Cell | None]], np.ndarray]:
    """Each robot's target per direction (None where masked) and the masks, int8[N, 8]: the
    targets :func:`benchmark.api.sectors.sector_targets` finds, found faster.

    ``sector_targets`` builds a frontier mask and a float distance field, then walks every
    reachable frontier cell in Python; here one compiled pass per team does it
    (:func:`_best_keys`): each cell's sector from a table of offsets built once per map shape by
    the same :func:`~benchmark.api.sectors.sector_of`, and each sector's nearest frontier cell
    (ties to the smaller (row, col)) as the least ``cost * H * W + cell`` over the compiled
    search's integer path costs (``sector_targets`` compares these divided by one constant, so
    the order is the same). ``tests/test_env_directions.py`` checks both agree."""
    n, h, w = maps.shape
    flat = np.ascontiguousarray(maps, dtype=np.int8).reshape(n, h * w)
    sources = (positions[:, 0] * w + positions[:, 1]).astype(np.int64)
    best = _best_keys(flat, h, w, sources, _sector_table(h, w))
    masks = (best != search.UNREACHABLE).astype(np.int8)
    cells = (best % (h * w)).tolist()
    targets: list[list[Cell | None]] = [
        [(cell // w, cell % w) if ok else None for cell, ok in zip(row, open_, strict=True)]
        for row, open_ in zip(cells, masks.tolist(), strict=True)
    ]
    return targets, masks


@njit(cache=True)
def _best_keys(maps, h, w, sources, table):
    """int64[N, 8]: per robot and sector, the least ``cost * H * W + cell`` over its reachable
    frontier cells but its own (UNREACHABLE where the sector has none)."""
    n, cells = maps.shape[0], h * w
    best = np.full((n, N_DIRECTIONS), search.UNREACHABLE, dtype=np.int64)
    for i in range(n):
        local, source = maps[i], sources[i]
        r0, c0 = source // w, source % w
        cost = search.distance_field(local, h, w, source, -1)
        for cell in range(cells):
            if cell == source or cost[cell] == search.UNREACHABLE:
                continue
            if not search.is_frontier(local, h, w, cell):
                continue
            k = table[cell // w - r0 + h - 1, cell % w - c0 + w - 1]
            key = cost[cell] * cells + cell
            if key < best[i, k]:
                best[i, k] = key
    return best


@cache
def _sector_table(h: int, w: int) -> np.ndarray:
    """int64[2H - 1, 2W - 1]: the sector of each offset (dr, dc), at [dr + H - 1, dc + W - 1]
    (the robot's own cell, offset (0, 0), has none and is never looked up)."""
    dr, dc = np.meshgrid(np.arange(1 - h, h), np.arange(1 - w, w), indexing="ij")
    with np.errstate(invalid="ignore"):
        table = sector_of(dr, dc)
    table.flags.writeable = False
    return table


def to_direction_action(
    agent: str,
    value: object,
    robot: int,
    shape: tuple[int, int],
    step: int,
    targets: list[Cell | None],
) -> Action:
    """``value`` (a direction, or a protocol Action checked as in ``moves``) as a protocol
    action: a goal at its sector's target, a stay if every sector is masked."""
    if isinstance(value, Action):
        return to_action(agent, value, robot, shape, step)
    k = move_index(agent, value, N_DIRECTIONS, "direction")
    target = targets[k]
    if target is not None:
        return Action.to(target)
    open_ = [d for d, t in enumerate(targets) if t is not None]
    if not open_:
        return _STAY
    raise ValueError(
        f"{agent}: direction {k} is masked (no frontier reachable on its own map in that "
        f"sector); its action_mask allows {open_}"
    )
