"""Joint transitions of the team, one per decision event, in fixed-size numpy arrays.

A decision event is a step at which at least one robot decides. Its transition holds every
robot's latest decision inputs (frames, extras, mask), every robot's current direction (new for
the deciders, held for the others), which robots decided, each robot's reward summed until the
next event, the next event's inputs and deciders, and whether the map was completed (the only
terminal state: running out of time is not, so its value is bootstrapped).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from benchmark.dme_drl.features import HISTORY
from benchmark.dme_drl.sectors import N_DIRECTIONS

_FIELDS = ("frames", "extras", "mask", "action", "decided", "reward",
           "next_frames", "next_extras", "next_mask", "next_decided", "done")  # fmt: skip


class ReplayBuffer:
    def __init__(self, capacity: int, n_robots: int, shape: tuple[int, int], n_extras: int):
        n, h, w = n_robots, *shape
        self.capacity = capacity
        self.size = 0
        self.next = 0
        self.frames = np.zeros((capacity, n, HISTORY, h, w), dtype=np.int8)
        self.extras = np.zeros((capacity, n, n_extras), dtype=np.float32)
        self.mask = np.zeros((capacity, n, N_DIRECTIONS), dtype=bool)
        self.action = np.full((capacity, n), -1, dtype=np.int64)
        """Direction per robot; -1 for a robot that has none (nothing reachable to explore)."""
        self.decided = np.zeros((capacity, n), dtype=bool)
        self.reward = np.zeros((capacity, n), dtype=np.float32)
        self.next_frames = np.zeros_like(self.frames)
        self.next_extras = np.zeros_like(self.extras)
        self.next_mask = np.zeros_like(self.mask)
        self.next_decided = np.zeros_like(self.decided)
        self.done = np.zeros(capacity, dtype=bool)

    def add(self, **transition: np.ndarray | bool) -> None:
        """One transition, every field of ``_FIELDS`` given; the oldest goes when full."""
        if set(transition) != set(_FIELDS):
            raise ValueError(f"a transition has the fields {_FIELDS}")
        for name, value in transition.items():
            getattr(self, name)[self.next] = value
        self.next = (self.next + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        index = rng.integers(self.size, size=batch)
        return {name: getattr(self, name)[index] for name in _FIELDS}

    def save(self, path: Path) -> None:
        with path.open("wb") as f:
            np.savez(f, size=self.size, next=self.next,
                     **{name: getattr(self, name) for name in _FIELDS})  # fmt: skip

    def load(self, path: Path) -> None:
        with np.load(path) as data:
            for name in _FIELDS:
                if data[name].shape != getattr(self, name).shape:
                    raise ValueError(f"{path}: {name} has shape {data[name].shape}")
                getattr(self, name)[...] = data[name]
            self.size, self.next = int(data["size"]), int(data["next"])
