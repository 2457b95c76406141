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

from typing import Any

import numpy as np
from gymnasium import spaces

from benchmark.api.policy import Action, Cell
from benchmark.api.sectors import N_DIRECTIONS, sector_targets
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
    """Each robot's target per direction (None where masked) and the masks, int8[N, 8]."""
    targets = []
    masks = np.zeros((len(maps), N_DIRECTIONS), dtype=np.int8)
    for i, (local_map, cell) in enumerate(zip(maps, positions, strict=True)):
        robot_targets, distances = sector_targets(local_map, (int(cell[0]), int(cell[1])))
        targets.append(robot_targets)
        masks[i] = np.isfinite(distances)
    return targets, masks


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
