"""The worlds of the batched environment's K slots, as arrays with the slot first: what a
:class:`~benchmark.sim.world.World` holds for one episode (ground truth, robots, failure
schedule, records), for K at once, advanced by :mod:`benchmark.envs.batched_kernels`.

Like the world, :class:`Slots` is the only holder of the slots' ground truth; the environment
reads observations, counts and records out of it, never the truth itself.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from benchmark.api.geometry import offsets
from benchmark.api.policy import Cell
from benchmark.api.protocol import Rules
from benchmark.api.sectors import N_DIRECTIONS, sector_table
from benchmark.envs import batched_kernels as bk
from benchmark.envs.tally import DISTANCES
from benchmark.envs.team_batch import TeamBatch
from benchmark.sim.maps import UNKNOWN
from benchmark.sim.schedule import FailureSchedule
from benchmark.sim.trajectory import Trajectory


class Slots:
    """K episodes' worlds on ``shape`` maps under ``rules``."""

    def __init__(self, k: int, rules: Rules, shape: tuple[int, int], threads: int = 1) -> None:
        """``threads`` > 1 steps the slots on that many threads (numba's, process-wide)."""
        # Why this is long: it declares every array of the K worlds.
        self.k, self.rules, self.shape, self.threads = k, rules, shape, threads
        n, t1, cells = rules.n_robots, rules.t_max + 1, shape[0] * shape[1]
        offs = offsets(rules.sensor_range)
        self.off_r = np.ascontiguousarray(offs[:, 0])
        self.off_c = np.ascontiguousarray(offs[:, 1])
        self.pairs = np.array(rules.pairs, dtype=np.int64).reshape(-1, 2)
        self.truth = np.zeros((k, cells), dtype=np.int8)
        self.sight = np.zeros((k, cells, len(offs)), dtype=np.bool_)
        self.explorable = np.zeros((k, cells), dtype=np.bool_)
        self.n_explorable = np.ones(k, dtype=np.int64)
        self.pos = np.zeros((k, n, 2), dtype=np.int64)
        self.before = np.zeros((k, n, 2), dtype=np.int64)
        """The positions before the step being played."""
        self.maps = np.full((k, n, cells), UNKNOWN, dtype=np.int8)
        self.team_known = np.zeros((k, cells), dtype=np.bool_)
        self.radio_until = np.full((k, n), -1, dtype=np.int64)
        self.seen_pos = np.full((k, n, n, 2), -1, dtype=np.int64)
        self.seen_at = np.full((k, n, n), -1, dtype=np.int64)
        self.act_fail = np.zeros((k, t1, n), dtype=np.bool_)
        self.act_choice = np.zeros((k, t1, n), dtype=np.float64)
        self.scan_fail = np.zeros((k, t1, n, len(offs)), dtype=np.bool_)
        self.comm_fail = np.zeros((k, t1, len(self.pairs)), dtype=np.bool_)
        self.step = np.zeros(k, dtype=np.int64)
        """The last step played in each slot (0 after placement)."""
        self.known = np.zeros(k, dtype=np.int64)
        """Explorable cells the team knows, by slot."""
        self.rec_pos = np.zeros((k, t1, n, 2), dtype=np.int16)
        self.rec_known = np.zeros((k, t1), dtype=np.int32)
        self.rec_in_range = np.zeros((k, t1), dtype=np.uint32)
        self.rec_exchanged = np.zeros((k, t1), dtype=np.uint32)
        self.rec_failed = np.zeros((k, t1), dtype=np.uint32)
        self.rec_collisions = np.zeros((k, t1, n), dtype=np.bool_)
        self.rec_act_failed = np.zeros((k, t1, n), dtype=np.bool_)
        self.rec_unreachable = np.zeros((k, t1, n), dtype=np.bool_)
        self.own_known = np.zeros((k, n), dtype=np.int64)
        self.own_explorable = np.zeros((k, n), dtype=np.int64)
        """Cells each robot's own map knows, and the explorable ones among them."""
        self.moved = np.zeros((k, n), dtype=np.float64)
        """Distance each robot moved in the last step (0 at placement)."""
        self.best = np.zeros((k, n, N_DIRECTIONS), dtype=np.int64)
        """Per robot and sector, ``cost * H * W + cell`` of the nearest reachable frontier."""
        self.everywhere = np.ones(k, dtype=np.bool_)

    def load(
        self,
        k: int,
        truth: np.ndarray,
        sight: np.ndarray,
        explorable: np.ndarray,
        starts: Sequence[Cell],
        schedule: FailureSchedule,
    ) -> None:
        """Start slot ``k``'s episode on a map (flat grid, sight table, explorable mask) and
        play its placement (step 0: scan and exchange)."""
        self.truth[k], self.sight[k], self.explorable[k] = truth, sight, explorable
        self.n_explorable[k] = int(explorable.sum())
        self.pos[k] = starts
        self.maps[k] = UNKNOWN
        self.team_known[k] = False
        self.radio_until[k] = -1
        self.seen_pos[k] = -1
        self.seen_at[k] = -1
        self.act_fail[k], self.act_choice[k] = schedule.act_fail, schedule.act_choice
        self.scan_fail[k], self.comm_fail[k] = schedule.scan_fail, schedule.comm_fail
        self.step[k] = 0
        self.known[k] = 0
        self.rec_collisions[k, 0] = False
        self.rec_act_failed[k, 0] = False
        self.rec_unreachable[k, 0] = False
        h, w = self.shape
        r = self.rules
        bk.sense_and_talk(
            k, 0, h, w, self.truth, self.sight, self.off_r, self.off_c, self.explorable, self.pos,
            self.maps, self.team_known, self.radio_until, self.seen_pos, self.seen_at,
            self.scan_fail, self.comm_fail, self.pairs, r.comm_range, r.radio_down_steps,
            self.known, self.rec_pos, self.rec_known, self.rec_in_range, self.rec_exchanged,
            self.rec_failed,
        )  # fmt: skip

    def play(self, moves: np.ndarray, goals: np.ndarray, directions: bool) -> None:
        """One step of every slot: ``moves`` int64[K, N], or where ``goals`` (flat cells) is
        not -1, one step towards it on the robot's own map; then :meth:`count`."""
        h, w = self.shape
        r = self.rules
        self.before[:] = self.pos
        play_args = (
            moves, goals, h, w, self.truth, self.sight, self.off_r, self.off_c,
            self.explorable, self.pos, self.maps, self.team_known, self.radio_until,
            self.seen_pos, self.seen_at, self.act_fail, self.act_choice, self.scan_fail,
            self.comm_fail, self.pairs, r.comm_range, r.radio_down_steps, self.step, self.known,
            self.rec_pos, self.rec_known, self.rec_in_range, self.rec_exchanged,
            self.rec_failed, self.rec_collisions, self.rec_act_failed, self.rec_unreachable,
        )  # fmt: skip
        driver = bk.play_parallel if self.threads > 1 else bk.play_serial
        driver(self.everywhere, play_args, self._count_args(directions))

    def count(self, slots: np.ndarray, directions: bool) -> None:
        """In the ``slots`` mask, at placement: what each robot's map knows (nothing moved),
        and with ``directions`` the sectors' targets."""
        self.before[:] = self.pos
        driver = bk.count_parallel if self.threads > 1 else bk.count_serial
        driver(slots, self._count_args(directions))

    def _count_args(self, directions: bool) -> tuple:
        h, w = self.shape
        return (
            self.maps, self.explorable, self.before, self.pos, DISTANCES, self.own_known,
            self.own_explorable, self.moved, directions, h, w, sector_table(h, w), self.best,
        )  # fmt: skip

    def team(self, slots: np.ndarray | None = None) -> TeamBatch:
        """The teams of ``slots`` (default: all) as the encoders read them: what a world's
        ``observe_team`` gives, stacked, in fresh arrays."""
        index = slice(None) if slots is None else slots
        rows = np.arange(self.k)[index]
        n = self.rules.n_robots
        h, w = self.shape
        step = self.step[index]
        own = np.arange(n)
        mates = self.seen_pos[index].copy()
        mates[:, own, own] = self.pos[index]
        at = self.seen_at[index].copy()
        at[:, own, own] = step[:, None]
        return TeamBatch(
            step=step + 1,
            local_maps=self.maps[index].reshape(len(rows), n, h, w).copy(),
            positions=self.pos[index].copy(),
            teammate_positions=mates,
            teammate_seen_at=at,
            goal_unreachable=self.rec_unreachable[rows, step].copy(),
        )

    def now(self, records: np.ndarray) -> np.ndarray:
        """The row of the last step played of a record array [K, T + 1, ...], by slot."""
        return records[np.arange(self.k), self.step]

    def partners(self) -> np.ndarray:
        """bool[K, N, N]: who exchanged maps with whom in the last step."""
        n = self.rules.n_robots
        exchanged = self.now(self.rec_exchanged).astype(np.int64)
        out = np.zeros((self.k, n, n), dtype=np.bool_)
        for p, (i, j) in enumerate(self.rules.pairs):
            on = (exchanged >> p) & 1 == 1
            out[:, i, j] |= on
            out[:, j, i] |= on
        return out

    def trajectory(self, k: int) -> Trajectory:
        """Slot ``k``'s episode so far, as a world records it (no messages: none are sent)."""
        s = int(self.step[k]) + 1
        return Trajectory(
            positions=self.rec_pos[k, :s].copy(),
            known=self.rec_known[k, :s].copy(),
            n_explorable=int(self.n_explorable[k]),
            in_range=self.rec_in_range[k, :s].copy(),
            exchanged=self.rec_exchanged[k, :s].copy(),
            attempt_failed=self.rec_failed[k, :s].copy(),
            collisions=self.rec_collisions[k, :s].copy(),
            act_failed=self.rec_act_failed[k, :s].copy(),
            goal_unreachable=self.rec_unreachable[k, :s].copy(),
            messages=np.zeros(s, dtype=np.int32),
        )
