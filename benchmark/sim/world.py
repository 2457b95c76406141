"""The world of protocol v1: ground truth, robots, sensing, communication and failures.

The :class:`World` is the only holder of the ground truth. It hands out observations (fresh
read-only copies of one robot's own state) and takes validated actions; it never passes a
reference to itself or its arrays to decision code.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

from benchmark.api import search
from benchmark.api.geometry import offsets, sight_table
from benchmark.api.policy import Action, Cell, Observation
from benchmark.api.protocol import Rules
from benchmark.sim import kernels
from benchmark.sim.extras import EpisodeExtras, ExtrasRecorder
from benchmark.sim.maps import UNKNOWN, check_map, explorable_mask
from benchmark.sim.schedule import FailureSchedule
from benchmark.sim.trajectory import Trajectory

_NO_MESSAGES: MappingProxyType[int, Any] = MappingProxyType({})


def _check_inputs(
    grid: np.ndarray, starts: Sequence[Cell], rules: Rules, schedule: FailureSchedule
) -> None:
    """Refuse starts, a map or a schedule that do not fit the rules."""
    if len(starts) != rules.n_robots:
        raise ValueError(f"{len(starts)} start cells for {rules.n_robots} robots")
    check_map(grid, starts)
    n, t, k = rules.n_robots, rules.t_max + 1, len(offsets(rules.sensor_range))
    if len(rules.pairs) > 32:
        raise ValueError("pair bitmasks are 32 bits: at most 8 robots")
    expected = {
        "act_fail": (t, n), "act_choice": (t, n), "scan_fail": (t, n, k),
        "comm_fail": (t, len(rules.pairs)),
    }  # fmt: skip
    for name, shape in expected.items():
        got = getattr(schedule, name).shape
        if len(got) != len(shape) or got[0] < t or got[1:] != shape[1:]:
            raise ValueError(f"schedule.{name} has shape {got}, these rules need {shape}")


def _check_indices(actions: Sequence[Action], shape: tuple[int, int]) -> None:
    """Refuse a move outside the move table or a goal outside the map, which the compiled
    kernels would index with (numba does not check bounds)."""
    h, w = shape
    for i, action in enumerate(actions):
        goal = action.goal
        if goal is None and not 0 <= action.move < len(search.DR):
            raise ValueError(f"robot {i}: move {action.move!r} is not in 0..{len(search.DR) - 1}")
        if goal is not None and not (0 <= goal[0] < h and 0 <= goal[1] < w):
            raise ValueError(f"robot {i}: goal {goal!r} is outside the {h}x{w} map")


class TeamObservation(NamedTuple):
    """Every robot's observation at once, as arrays (fresh copies): what ``N`` calls of
    :meth:`World.observe` hold, the messages aside, for learners that take a whole team (a
    named tuple: built every step, cheaper than a frozen dataclass)."""

    step: int
    """The step about to be played (1, 2, ...)."""
    local_maps: np.ndarray
    """int8[N, H, W]: each robot's own map."""
    positions: np.ndarray
    """int64[N, 2]."""
    teammate_positions: np.ndarray
    """int64[N, N, 2]: where robot i last knew robot j to be ((-1, -1): never met; own: now)."""
    teammate_seen_at: np.ndarray
    """int64[N, N]: the step of that position (-1: never met; own: the current step)."""
    exchanged_with: tuple[tuple[int, ...], ...]
    goal_unreachable: tuple[bool, ...]


class World:
    """One episode's world, from placement (step 0) to coverage 1 or ``rules.t_max``."""

    def __init__(
        self,
        grid: np.ndarray,
        starts: Sequence[Cell],
        rules: Rules,
        schedule: FailureSchedule,
        sight: np.ndarray | None = None,
        record_known: bool = False,
    ) -> None:
        """``sight`` may pass a precomputed :func:`sight_table` of ``grid`` (it is per map);
        ``record_known`` keeps the team's known cells after every step and the extras of
        :mod:`benchmark.sim.extras` (goals, messages, every robot's map), for pictures."""
        _check_inputs(grid, starts, rules, schedule)
        self.rules = rules
        self.shape: tuple[int, int] = (int(grid.shape[0]), int(grid.shape[1]))
        self._set_map(grid, sight)
        self._schedule = schedule
        self._pairs = np.array(rules.pairs, dtype=np.int64).reshape(-1, 2)
        self._set_robots(starts)
        self._set_records(record_known)
        self.n_explorable = int(self._explorable.sum())
        self.step = 0
        self._sense_and_talk([None] * rules.n_robots)

    def _set_map(self, grid: np.ndarray, sight: np.ndarray | None) -> None:
        """The ground truth and the per-map tables the kernels read."""
        self._truth = np.ascontiguousarray(grid, dtype=np.int8).ravel()
        self._sight = sight_table(grid, self.rules.sensor_range) if sight is None else sight
        offs = offsets(self.rules.sensor_range)
        self._off_r = np.ascontiguousarray(offs[:, 0])
        self._off_c = np.ascontiguousarray(offs[:, 1])
        self._explorable = explorable_mask(grid).ravel()

    def _set_robots(self, starts: Sequence[Cell]) -> None:
        """Every robot's state at placement: position, own map, radio, what it knows of others."""
        n = self.rules.n_robots
        h, w = self.shape
        self._pos = np.array(starts, dtype=np.int64)
        self._maps = np.full((n, h * w), UNKNOWN, dtype=np.int8)
        self._team_known = np.zeros(h * w, dtype=np.bool_)
        self._radio_until = np.full(n, -1, dtype=np.int64)
        self._seen_pos = np.full((n, n, 2), -1, dtype=np.int64)
        self._seen_at = np.full((n, n), -1, dtype=np.int64)
        self._inbox: list[MappingProxyType[int, Any]] = [_NO_MESSAGES] * n
        self._partners: list[tuple[int, ...]] = [()] * n
        self._unreachable = [False] * n
        self._positions: list[Cell] = []
        self._mates: list[tuple[Cell | None, ...]] = [(None,) * n] * n
        self._mates_at: list[tuple[int, ...]] = [(-1,) * n] * n
        self._known = 0

    def _set_records(self, record_known: bool) -> None:
        """The per-step records of the trajectory, one row for each step 0 .. ``t_max``."""
        n, t = self.rules.n_robots, self.rules.t_max + 1
        h, w = self.shape
        self._rec_pos = np.zeros((t, n, 2), dtype=np.int16)
        self._rec_known = np.zeros(t, dtype=np.int32)
        self._rec_in_range = np.zeros(t, dtype=np.uint32)
        self._rec_exchanged = np.zeros(t, dtype=np.uint32)
        self._rec_failed = np.zeros(t, dtype=np.uint32)
        self._rec_collisions = np.zeros((t, n), dtype=np.bool_)
        self._rec_act_failed = np.zeros((t, n), dtype=np.bool_)
        self._rec_unreachable = np.zeros((t, n), dtype=np.bool_)
        self._rec_messages = np.zeros(t, dtype=np.int32)
        self._rec_team_known = np.zeros((t, h * w), dtype=np.bool_) if record_known else None
        self._rec_extras = ExtrasRecorder(n, t, (h, w)) if record_known else None

    # -------------------------------------------------------------------------------- queries

    @property
    def done(self) -> bool:
        return self._known == self.n_explorable or self.step >= self.rules.t_max

    @property
    def coverage(self) -> float:
        return self._known / self.n_explorable

    def observe(self, robot: int) -> Observation:
        """Robot ``robot``'s observation for the coming step; every array in it is a copy."""
        local = self._maps[robot].reshape(self.shape).copy()
        local.flags.writeable = False
        pos = self._positions[robot]
        mates = list(self._mates[robot])
        mates[robot] = pos
        times = list(self._mates_at[robot])
        times[robot] = self.step
        return Observation(
            robot=robot,
            step=self.step + 1,
            position=pos,
            local_map=local,
            teammate_positions=tuple(mates),
            teammate_seen_at=tuple(times),
            messages=self._inbox[robot],
            exchanged_with=self._partners[robot],
            goal_unreachable=self._unreachable[robot],
        )

    def observe_team(self) -> TeamObservation:
        """Every robot's observation for the coming step, at once and cheaper than ``N``
        :meth:`observe` calls (the same content, messages aside)."""
        n = self.rules.n_robots
        mates = self._seen_pos.copy()
        mates.reshape(n * n, 2)[:: n + 1] = self._pos  # the diagonal: each robot's own entry
        at = self._seen_at.copy()
        at.reshape(n * n)[:: n + 1] = self.step
        return TeamObservation(
            step=self.step + 1,
            local_maps=self._maps.reshape(-1, *self.shape).copy(),
            positions=self._pos.copy(),
            teammate_positions=mates,
            teammate_seen_at=at,
            exchanged_with=tuple(self._partners),
            goal_unreachable=tuple(self._unreachable),
        )

    def replay_maps(self) -> tuple[np.ndarray, np.ndarray | None]:
        """For pictures after the episode: every robot's map (int8[N, H, W]) and, if recorded,
        the team's known cells after each step (bool[S, H, W]). Copies; never for policies."""
        maps = self._maps.reshape(-1, *self.shape).copy()
        if self._rec_team_known is None:
            return maps, None
        return maps, self._rec_team_known[: self.step + 1].reshape(-1, *self.shape).copy()

    def replay_extras(self) -> EpisodeExtras | None:
        """For pictures after the episode: goals, messages and every robot's map per step, if
        recorded (copies; never for policies)."""
        return None if self._rec_extras is None else self._rec_extras.extras(self.step + 1)

    def positions(self) -> np.ndarray:
        """int64[N, 2]: every robot's cell now (a copy); cheaper than a whole trajectory."""
        return self._pos.copy()

    def step_faults(self) -> tuple[list[bool], list[bool]]:
        """For the step just played (all False at placement), by robot: whose move an obstacle
        or the map's edge blocked, and whose action failed. Cheaper than a whole trajectory."""
        return self._rec_collisions[self.step].tolist(), self._rec_act_failed[self.step].tolist()

    def trajectory(self) -> Trajectory:
        """What has been recorded so far, steps 0 .. current."""
        s = self.step + 1
        return Trajectory(
            positions=self._rec_pos[:s].copy(),
            known=self._rec_known[:s].copy(),
            n_explorable=self.n_explorable,
            in_range=self._rec_in_range[:s].copy(),
            exchanged=self._rec_exchanged[:s].copy(),
            attempt_failed=self._rec_failed[:s].copy(),
            collisions=self._rec_collisions[:s].copy(),
            act_failed=self._rec_act_failed[:s].copy(),
            goal_unreachable=self._rec_unreachable[:s].copy(),
            messages=self._rec_messages[:s].copy(),
        )

    # -------------------------------------------------------------------------------- dynamics

    def play(self, actions: Sequence[Action], messages: Sequence[str | None]) -> None:
        """Play one step with already validated actions and encoded messages (a move or goal
        the kernels cannot index is still refused, with a ValueError, whoever the caller)."""
        if self.done:
            raise RuntimeError("the episode is over")
        _check_indices(actions, self.shape)
        self.step += 1
        t = self.step
        h, w = self.shape
        n = self.rules.n_robots
        moves = np.zeros(n, dtype=np.int64)
        for i, action in enumerate(actions):
            if action.goal is None:
                moves[i] = action.move
                self._unreachable[i] = False
                continue
            m = search.first_move(
                self._maps[i],
                h,
                w,
                self._pos[i, 0],
                self._pos[i, 1],
                action.goal[0],
                action.goal[1],
            )
            self._unreachable[i] = bool(m < 0)
            moves[i] = max(m, 0)
        self._rec_unreachable[t] = self._unreachable
        if self._rec_extras is not None:
            self._rec_extras.actions(t, actions)
        s = self._schedule
        kernels.apply_moves(
            self._truth, h, w, self._pos, moves, s.act_fail[t], s.act_choice[t],
            self._rec_collisions[t], self._rec_act_failed[t],
        )  # fmt: skip
        self._sense_and_talk(messages)

    def _sense_and_talk(self, messages: Sequence[str | None]) -> None:
        """Steps 4 to 6: scan, exchange, deliver messages, record."""
        t = self.step
        h, w = self.shape
        s = self._schedule
        self._known += kernels.scan(
            self._truth, h, w, self._sight, self._off_r, self._off_c, self._pos, self._maps,
            s.scan_fail[t], self._team_known, self._explorable,
        )  # fmt: skip
        in_range, exchanged, failed = kernels.exchange(
            self._truth, w, self.rules.comm_range, self._pos, self._maps, self._pairs,
            self._radio_until, t, self.rules.radio_down_steps, s.comm_fail[t],
            self._seen_pos, self._seen_at,
        )  # fmt: skip
        self._deliver(exchanged, messages)
        # Plain-Python copies of what observations hold, so observe() touches no numpy scalars.
        self._positions = [(r, c) for r, c in self._pos.tolist()]
        self._rec_pos[t] = self._pos
        self._rec_known[t] = self._known
        self._rec_in_range[t] = in_range
        self._rec_exchanged[t] = exchanged
        self._rec_failed[t] = failed
        if self._rec_team_known is not None:
            self._rec_team_known[t] = self._team_known
        if self._rec_extras is not None:
            self._rec_extras.after_exchange(t, self._maps, self._inbox)

    def _deliver(self, exchanged: int, messages: Sequence[str | None]) -> None:
        n = self.rules.n_robots
        if not exchanged:
            self._inbox = [_NO_MESSAGES] * n
            self._partners = [()] * n
            return
        inbox: list[dict[int, Any]] = [{} for _ in range(n)]
        partners: list[list[int]] = [[] for _ in range(n)]
        for p, (i, j) in enumerate(self.rules.pairs):
            if not (exchanged >> p) & 1:
                continue
            partners[i].append(j)
            partners[j].append(i)
            # Decoded separately for each receiver, so no two policies share an object.
            sent_i, sent_j = messages[i], messages[j]
            if sent_i is not None:
                inbox[j][i] = json.loads(sent_i)
            if sent_j is not None:
                inbox[i][j] = json.loads(sent_j)
        for i in range(n):
            if partners[i]:
                seen, at = self._seen_pos[i].tolist(), self._seen_at[i].tolist()
                self._mates[i] = tuple(
                    None if a < 0 else (s[0], s[1]) for s, a in zip(seen, at, strict=True)
                )
                self._mates_at[i] = tuple(at)
        self._rec_messages[self.step] = sum(len(box) for box in inbox)
        self._inbox = [MappingProxyType(box) if box else _NO_MESSAGES for box in inbox]
        self._partners = [tuple(sorted(ps)) for ps in partners]
