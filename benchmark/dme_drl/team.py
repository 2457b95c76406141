"""DME-DRL's decision loop for K episodes of N robots at once: :class:`DMEController`'s state as
arrays with the slot and robot first, advanced once a step for every robot of every slot.

The rule is the controller's (``benchmark.dme_drl.controller``), decision for decision: a robot
holds its target cell until it is reached, stops being a frontier of its own map, is reported
unreachable, or the robot exchanges maps with a teammate it had not exchanged with at or since
its last decision; then it decides again, among the sectors whose nearest frontier its own map
can reach (with none, it stays and tries again next step). The sectors' targets and distances
are the batched environment's (``slots.best``: the least ``cost * H * W + cell`` per sector,
what :func:`~benchmark.api.sectors.sector_targets` finds), the inputs are
:mod:`benchmark.dme_drl.features`' in the same float arithmetic, so a decision's inputs are
byte for byte the controller's (``tests/test_dme_team.py`` plays both side by side).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from benchmark.api import search
from benchmark.api.sectors import sector_targets
from benchmark.dme_drl.controller import n_extras
from benchmark.dme_drl.features import HISTORY, SELF
from benchmark.dme_drl.sectors import N_DIRECTIONS

NONE = search.UNREACHABLE
"""A sector's key where it holds no reachable frontier."""


class TeamController:
    """The controllers of K slots' N robots on ``shape`` maps, and each robot's latest decision
    inputs (all-unknown frames, zero extras and mask before its first decision)."""

    def __init__(self, k: int, n: int, shape: tuple[int, int], distance_inputs: bool) -> None:
        h, w = shape
        self.shape, self.distance_inputs = shape, distance_inputs
        self.frames = np.full((k, n, HISTORY, h, w), -1, dtype=np.int8)
        """int8[K, N, HISTORY, H, W]: each robot's last decision frames, oldest first."""
        self.extras = np.zeros((k, n, n_extras(n, distance_inputs)), dtype=np.float32)
        self.mask = np.zeros((k, n, N_DIRECTIONS), dtype=bool)
        self.target = np.full((k, n), -1, dtype=np.int64)
        """int64[K, N]: the flat cell each robot holds, -1 none."""
        self.direction = np.full((k, n), -1, dtype=np.int64)
        """int64[K, N]: the direction it was chosen by, -1 none."""
        self.met = np.zeros((k, n, n), dtype=bool)
        """bool[K, N, N]: the teammates it exchanged with at or since its last decision."""

    def reset(self, slot: int) -> None:
        """Slot ``slot`` starts a new episode: its robots as new controllers."""
        self.frames[slot] = -1
        self.extras[slot] = 0.0
        self.mask[slot] = False
        self.target[slot] = -1
        self.direction[slot] = -1
        self.met[slot] = False

    def decide(self, obs: dict[str, np.ndarray], partners: np.ndarray, best: np.ndarray,
               active: np.ndarray) -> np.ndarray:  # fmt: skip
        """Which robots of the ``active`` slots decide now (bool[K, N]), their inputs kept as
        their latest; a robot that must decide but has no open sector drops its target.
        ``obs``: the batched environment's ``dict`` observations (``local_map`` int8[K, N, H,
        W], ``position``, ``teammate_positions``, ``goal_unreachable``); ``partners``:
        bool[K, N, N], who exchanged maps with whom in the last step; ``best``: the sectors'
        keys int64[K, N, 8]. Then the chooser's directions go to :meth:`commit`."""
        h, w = self.shape
        maps = obs["local_map"]
        pos = obs["position"]
        flat = np.ascontiguousarray(maps).reshape(*maps.shape[:2], h * w)
        spent = _spent(flat, h, w, self.target, pos[..., 0] * w + pos[..., 1],
                       obs["goal_unreachable"].astype(np.bool_))  # fmt: skip
        need = (spent | (partners & ~self.met).any(-1)) & active[:, None]
        self.met = np.where(need[..., None], partners, self.met | partners)
        open_ = best != NONE
        waits = need & ~open_.any(-1)
        self.target[waits] = -1
        self.direction[waits] = -1
        decided = need & ~waits
        ks, rs = np.nonzero(decided)
        if len(ks):
            new = maps[ks, rs].copy()
            new[np.arange(len(ks)), pos[ks, rs, 0], pos[ks, rs, 1]] = SELF
            self.frames[ks, rs] = np.concatenate([self.frames[ks, rs, 1:], new[:, None]], 1)
            mates = obs["teammate_positions"][ks, rs]
            self.extras[ks, rs] = self.inputs_extras(mates, distances(best[ks, rs], self.shape))
            self.mask[ks, rs] = open_[ks, rs]
        return decided

    def inputs_extras(self, mates: np.ndarray, sector_distances: np.ndarray) -> np.ndarray:
        """float32[B, E]: the extras of B decisions from what each robot knows of the team's
        cells int64[B, N, 2] ((-1, -1): never met) and its sectors' distances float64[B, 8]
        (inf: masked), as :func:`~benchmark.dme_drl.features.teammate_features` and
        :func:`~benchmark.dme_drl.features.distance_features` make them."""
        h, w = self.shape
        scale = np.array([max(h - 1, 1), max(w - 1, 1)], dtype=np.float64)
        mates_f = (mates / scale).astype(np.float32)
        mates_f[mates[..., 0] < 0] = -1.0
        out = mates_f.reshape(len(mates), -1)
        if not self.distance_inputs:
            return out
        scaled = sector_distances / float(h + w)
        near = np.where(np.isfinite(scaled), scaled, -1.0).astype(np.float32)
        return np.concatenate([out, near], axis=1)

    def commit(self, decided: np.ndarray, directions: np.ndarray, best: np.ndarray) -> None:
        """The deciders' chosen directions (int[K, N], read where ``decided``) and their targets,
        each the chosen sector's nearest frontier; a masked choice is a ``ValueError``."""
        ks, rs = np.nonzero(decided)
        chosen = np.asarray(directions)[ks, rs].astype(np.int64)
        if ((chosen < 0) | (chosen >= N_DIRECTIONS)).any() or not self.mask[ks, rs, chosen].all():
            raise ValueError(f"a chooser picked a masked direction: {chosen.tolist()}")
        self.direction[ks, rs] = chosen
        self.target[ks, rs] = best[ks, rs, chosen] % (self.shape[0] * self.shape[1])

    def goals(self, active: np.ndarray) -> np.ndarray:
        """int64[K, N]: each robot's goal cell this step (-1: stay), idle slots staying."""
        return np.where(active[:, None], self.target, -1)

    def joint(self, slot: int) -> dict[str, np.ndarray]:
        """Slot ``slot``'s latest decision inputs of every robot (copies), as a transition's."""
        return {"frames": self.frames[slot].copy(), "extras": self.extras[slot].copy(),
                "mask": self.mask[slot].copy()}  # fmt: skip

    def peek(self, slot: int, obs: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray],
                                                                    np.ndarray]:  # fmt: skip
        """The inputs each robot of ``slot`` would decide with on its observation ``obs`` (one
        episode's rows: ``local_map`` int8[N, H, W], ``position``, ``teammate_positions``), its
        latest where it has no open sector, changing nothing; and who would decide
        (:meth:`DMEController.peek`, what a run out of time bootstraps from)."""
        joint = self.joint(slot)
        n = len(obs["position"])
        decided = np.zeros(n, dtype=bool)
        for r in range(n):
            pos = (int(obs["position"][r, 0]), int(obs["position"][r, 1]))
            _, dist = sector_targets(obs["local_map"][r], pos)
            if not np.isfinite(dist).any():
                continue
            new = np.array(obs["local_map"][r], dtype=np.int8)
            new[pos] = SELF
            joint["frames"][r] = np.concatenate([joint["frames"][r, 1:], new[None]])
            joint["extras"][r] = self.inputs_extras(obs["teammate_positions"][r][None],
                                                    dist[None])[0]  # fmt: skip
            joint["mask"][r] = np.isfinite(dist)
            decided[r] = True
        return joint, decided


def distances(best: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """float64[..., 8]: each sector's path distance from its key (inf where it has none), as
    :func:`~benchmark.api.planning.path_distances` gives it (integer costs over ``CARD``)."""
    cost = (best // (shape[0] * shape[1])).astype(np.float64) / search.CARD
    return np.where(best == NONE, np.inf, cost)


@njit(cache=True)
def _spent(maps, h, w, target, cell, unreachable):  # pragma: no cover (compiled)
    """bool[K, N]: :func:`~benchmark.api.planning.target_spent` for every robot: no target, at
    it, told it is unreachable, or it is no longer a frontier of the robot's map."""
    k, n = target.shape
    out = np.empty((k, n), dtype=np.bool_)
    for s in range(k):
        for i in range(n):
            t = target[s, i]
            out[s, i] = (
                t < 0 or t == cell[s, i] or unreachable[s, i]
                or not search.is_frontier(maps[s, i], h, w, t)
            )  # fmt: skip
    return out
