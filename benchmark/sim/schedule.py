"""Failure schedules: every random draw of an episode, fixed before the episode starts.

Each draw sits at a fixed index, (step, robot), (step, robot, offset) or (step, pair), so it does
not depend on how many draws came before it: two methods on the same episode meet the same action,
scan and exchange failures at the same steps, whatever they do.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from benchmark.api.geometry import offsets
from benchmark.api.protocol import Condition, Rules

SPLIT_CODES = {"train": 0, "test": 1, "validation": 2}
"""A split's code in every seed derived from an episode key; validation (carved from the
training maps since usar-v2 and floorplan-v2) draws schedules of its own."""


@dataclass(frozen=True, slots=True)
class EpisodeKey:
    """Which episode of a dataset: the schedule seed is derived from these and the dataset seed."""

    split: str
    map_index: int
    condition: int
    start: int
    replicate: int

    def _key(self) -> tuple[int, ...]:
        if self.split not in SPLIT_CODES:
            raise ValueError(f"unknown split {self.split!r}; expected one of {sorted(SPLIT_CODES)}")
        return (SPLIT_CODES[self.split], self.map_index, self.condition, self.start, self.replicate)

    def schedule_seed(self, dataset_seed: int) -> np.random.SeedSequence:
        """Seed of the episode's failure schedule."""
        return np.random.SeedSequence(entropy=dataset_seed, spawn_key=(*self._key(), 0))

    def policy_seed(self, dataset_seed: int, robot: int) -> np.random.SeedSequence:
        """Seed of one robot's policy generator: the same for every method, distinct from the
        schedule's."""
        return np.random.SeedSequence(entropy=dataset_seed, spawn_key=(*self._key(), 1, robot))


@dataclass(frozen=True, slots=True, eq=False)
class FailureSchedule:
    """The failure draws of one episode; row t of each array is step t (row 0 is step 0)."""

    act_fail: np.ndarray
    """bool[T+1, N]: the robot's intended move at step t is replaced (row 0 unused)."""
    act_choice: np.ndarray
    """float64[T+1, N] in [0, 1): which free neighbour a replaced move goes to."""
    scan_fail: np.ndarray
    """bool[T+1, N, K]: the cell at sensor offset k is not recorded (the centre never fails)."""
    comm_fail: np.ndarray
    """bool[T+1, P]: the exchange attempt of pair p fails, pairs in :attr:`Rules.pairs` order."""

    def digest(self) -> str:
        """sha256 of the draws, so any drift of the generator is caught, not silently absorbed."""
        h = hashlib.sha256()
        for name in ("act_fail", "act_choice", "scan_fail", "comm_fail"):
            a = np.ascontiguousarray(getattr(self, name))
            h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
            h.update(np.packbits(a).tobytes() if a.dtype == bool else a.astype("<f8").tobytes())
        return h.hexdigest()


def make_schedule(
    seed: np.random.SeedSequence, rules: Rules, condition: Condition, t_max: int | None = None
) -> FailureSchedule:
    """Draw the schedule of one episode from its own seed; each kind of draw has its own stream."""
    steps = (rules.t_max if t_max is None else t_max) + 1
    n, k = rules.n_robots, len(offsets(rules.sensor_range))
    # The four streams are the children seed.spawn(4) gives a fresh seed, derived without spawning:
    # spawn() counts its calls on the seed object, so a reused seed would draw another schedule.
    children = (
        np.random.SeedSequence(
            seed.entropy, spawn_key=(*seed.spawn_key, i), pool_size=seed.pool_size
        )
        for i in range(4)
    )
    act, choice, scan, comm = (np.random.Generator(np.random.PCG64(s)) for s in children)
    act_fail = act.random((steps, n)) < condition.p_act
    act_fail[0] = False
    scan_fail = scan.random((steps, n, k)) < condition.p_scan
    scan_fail[:, :, k // 2] = False  # the robot's own cell is always observed
    return FailureSchedule(
        act_fail=act_fail,
        act_choice=choice.random((steps, n)),
        scan_fail=scan_fail,
        comm_fail=comm.random((steps, len(rules.pairs))) < condition.p_comm,
    )
