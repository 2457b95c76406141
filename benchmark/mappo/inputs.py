"""What MAPPO's actor sees at a decision, built from the protocol observation a policy gets: the
environment's ``flat`` observation of the robot and its ``directions`` action mask and targets.

The policy cannot call the environment's own encoders (``benchmark.envs.arrays``,
``benchmark.envs.directions``): an isolated policy process holds the public interface and its
method's package only (``benchmark/harness/sandbox.py``), never the simulator the environment
imports. So this module writes the same numbers from a robot's
:class:`~benchmark.api.policy.Observation` with the public interface alone, the targets with
:func:`benchmark.api.sectors.sector_targets` (the function the environment's compiled search is
checked against, ``tests/test_env_directions.py``), and ``tests/test_mappo_policy.py`` checks
on real episodes that input and environment agree exactly, observation, mask and targets, so
train and test inputs cannot drift apart unnoticed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchmark.api.policy import Cell, Observation
from benchmark.api.sectors import sector_targets

PLANES = 5
"""free, obstacle, unknown, own cell, teammates' last known cells (``IMAGE_CHANNELS``)."""


@dataclass(frozen=True)
class DecisionInput:
    observation: np.ndarray
    """float32[L]: the env's ``flat`` observation of the robot."""
    mask: np.ndarray
    """int8[8]: the env's ``action_mask``, 1 where the sector holds a reachable frontier."""
    targets: list[Cell | None]
    """Each direction's frontier target (None where masked), as the env routes it."""


def flat_observation(obs: Observation) -> np.ndarray:
    """float32[5HW + 3N + 3]: the image planes ravelled (plane, row, column), then the position,
    every robot's last known cell ((-1, -1) never met; its own: its cell), the steps they were
    seen at (-1 never met) and ``goal_unreachable``, as ``docs/env.md`` ("Formats") lists them."""
    local = obs.local_map
    h, w = local.shape
    planes = np.zeros((PLANES, h, w), dtype=np.float32)
    planes[0] = local == 0
    planes[1] = local == 1
    planes[2] = local == -1
    planes[3][obs.position] = 1
    n = len(obs.teammate_positions)
    mates = np.full((n, 2), -1, dtype=np.float32)
    for j, cell in enumerate(obs.teammate_positions):
        if cell is None:
            continue
        mates[j] = cell
        if j != obs.robot and obs.teammate_seen_at[j] >= 0:
            planes[4][cell] = 1
    numbers = [np.asarray(obs.position, dtype=np.float32), mates.ravel(),
               np.asarray(obs.teammate_seen_at, dtype=np.float32),
               np.array([float(obs.goal_unreachable)], dtype=np.float32)]  # fmt: skip
    return np.concatenate([planes.ravel(), *numbers])


def decision_input(obs: Observation) -> DecisionInput:
    """The robot's flat observation, direction mask and targets."""
    targets, distances = sector_targets(obs.local_map, obs.position)
    return DecisionInput(flat_observation(obs), np.isfinite(distances).astype(np.int8), targets)
