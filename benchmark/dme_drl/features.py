"""What DME-DRL's actor sees at a decision, built from the robot's observation only.

A frame is the robot's map as int8 codes (-1 unknown, 0 free, 1 obstacle, 2 the robot's own
cell); the network receives it as three 0/1 planes, free, obstacle and own cell
(``model.to_planes``), never raw codes (the original fed raw cell codes, unnormalised). A robot
keeps its last ``HISTORY`` decision frames; before it has made that many, the missing ones are
all-unknown frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchmark.api.policy import Observation

HISTORY = 6
SELF = 2
PLANES = 3


@dataclass(frozen=True)
class DecisionInputs:
    """The actor's input at one decision, and which directions it may choose."""

    frames: np.ndarray
    """int8[HISTORY, H, W]: the frames of the last decisions, oldest first, this one last."""
    extras: np.ndarray
    """float32[E]: teammates' last known positions (and the directions' target distances)."""
    mask: np.ndarray
    """bool[8]: directions whose sector holds a reachable frontier."""


def frame(obs: Observation) -> np.ndarray:
    out = np.array(obs.local_map, dtype=np.int8)
    out[obs.position] = SELF
    return out


def blank_frame(shape: tuple[int, int]) -> np.ndarray:
    return np.full(shape, -1, dtype=np.int8)


def teammate_features(obs: Observation, shape: tuple[int, int]) -> np.ndarray:
    """float32[2N]: every robot's last known (row, col) scaled to [0, 1], -1 where never met."""
    h, w = shape
    out = np.full((len(obs.teammate_positions), 2), -1.0, dtype=np.float32)
    for j, p in enumerate(obs.teammate_positions):
        if p is not None:
            out[j] = (p[0] / max(h - 1, 1), p[1] / max(w - 1, 1))
    return out.ravel()


def distance_features(distances: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """float32[8]: each direction's target path distance over (H + W), -1 where masked."""
    scaled = distances / float(shape[0] + shape[1])
    return np.where(np.isfinite(scaled), scaled, -1.0).astype(np.float32)
