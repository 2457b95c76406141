"""What the observation encoders read: the teams of K episodes at once, as stacked arrays.

The batched environment steps K episodes together and hands its arrays over as they are; the
``ParallelEnv`` wraps its one team with :meth:`TeamBatch.of` (K = 1, views, no copies). Both then
call the same encoder per format (:mod:`benchmark.envs.arrays`), so the two cannot drift apart.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from benchmark.sim.world import TeamObservation


class TeamBatch(NamedTuple):
    """K teams of N robots on H x W maps, one step each (a named tuple: built every step)."""

    step: np.ndarray
    """int64[K]: the step about to be played in each episode (1, 2, ...)."""
    local_maps: np.ndarray
    """int8[K, N, H, W]: each robot's own map (-1 unknown, 0 free, 1 obstacle)."""
    positions: np.ndarray
    """int64[K, N, 2]: each robot's cell (row, col)."""
    teammate_positions: np.ndarray
    """int64[K, N, N, 2]: where robot i last knew robot j to be ((-1, -1): never met; own:
    now)."""
    teammate_seen_at: np.ndarray
    """int64[K, N, N]: the step of that position (-1: never met; own: the current step)."""
    goal_unreachable: np.ndarray
    """bool[K, N]: the goal of the robot's last protocol action had no known-free path."""

    @classmethod
    def of(cls, team: TeamObservation) -> TeamBatch:
        """One team as a batch of one: views of its arrays (a change to them shows here)."""
        return cls(
            np.array((team.step,), dtype=np.int64),
            team.local_maps[None],
            team.positions[None],
            team.teammate_positions[None],
            team.teammate_seen_at[None],
            np.array(team.goal_unreachable, dtype=bool)[None],
        )
