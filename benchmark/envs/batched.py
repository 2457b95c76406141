"""K training episodes stepped together: the batched environment that learners' collectors call.

:class:`BatchedExplorationEnv` holds K slots, each an episode of protocol v1 drawn as an
:class:`~benchmark.envs.exploration.ExplorationEnv` draws it, and advances every slot in one
compiled call (:mod:`benchmark.envs.batched_kernels`, one thread per slot). Actions come in as
int[K, N], observations, rewards and infos go out as arrays with K and N first, in the same
formats and with the same rewards as the ParallelEnv, whose functions it calls. A slot whose
episode ends is reset in the same step from its own generator (its last observation and infos
are kept in :attr:`BatchedExplorationEnv.final`), so slot k seeded with ``s`` plays exactly what
an ``ExplorationEnv`` reset with ``seed=s`` and then reset without a seed after each episode
plays (``tests/test_env_batched.py`` checks it step for step, every format).

The wrappers for libraries are in :mod:`benchmark.envs.batched_torchrl` (TorchRL's ``EnvBase``)
and :mod:`benchmark.envs.batched_vector` (a Gymnasium-style vector env of agents).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from benchmark.api.geometry import offsets, sight_table
from benchmark.api.protocol import MOVES, corner_starts
from benchmark.api.sectors import N_DIRECTIONS
from benchmark.dataset import Dataset, DatasetError
from benchmark.envs import batched_kernels as bk
from benchmark.envs.draws import draw_key
from benchmark.envs.episode_info import EPISODE_INFO_KEYS, NOT_ENDED, episode_info
from benchmark.envs.rewards import Reward, StepChange, make_reward
from benchmark.envs.tally import DISTANCES
from benchmark.envs.team_batch import TeamBatch
from benchmark.sim.maps import UNKNOWN, explorable_mask
from benchmark.sim.schedule import EpisodeKey, make_schedule
from benchmark.sim.trajectory import Trajectory


@dataclass
class FinalStep:
    """What the slots whose episode ended in the last step saw last, before their reset."""

    slots: np.ndarray
    """int64[D]: the slots that ended."""
    observations: Any
    """Their last observations, as the step's (rows of ``slots`` only)."""
    trajectories: list[Trajectory]
    """Their whole episodes, for metrics."""
    keys: list[EpisodeKey]


class BatchedExplorationEnv:
    """K episodes of a dataset split in lockstep; the keywords are ExplorationEnv's."""

    def __init__(
        self,
        num_envs: int,
        dataset: str | Dataset = "usar-v1",
        split: str = "train",
        conditions: list[str] | None = None,
        *,
        reward: str | Reward | None = None,
        max_cycles: int | None = None,
        observation_format: str = "dict",
        action_format: str = "moves",
        image_layout: str = "chw",
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive number of episodes, got {num_envs!r}")
        from benchmark.envs.exploration import ACTION_FORMATS, ExplorationEnv

        if action_format not in ACTION_FORMATS:
            raise ValueError(f"action_format {action_format!r} is not one of {ACTION_FORMATS}")
        # One ParallelEnv, never stepped, holds the spaces and formats both envs share.
        self.template = ExplorationEnv(
            dataset, split, conditions, reward=reward, max_cycles=max_cycles,
            observation_format=observation_format, action_format=action_format,
            image_layout=image_layout,
        )  # fmt: skip
        self._format, self.image_layout = self.template._format, image_layout
        self.ds, self.split = self.template.ds, split
        self.num_envs = k = int(num_envs)
        self.reward = make_reward(reward) if reward is not None else self.template.reward
        self.observation_format, self.action_format = observation_format, action_format
        self.condition_indices = self.template.condition_indices
        self.max_cycles = self.template.max_cycles
        self.possible_agents = list(self.template.possible_agents)
        rules = self.rules = self.ds.rules
        n, t1 = rules.n_robots, rules.t_max + 1
        h, w = self.shape = self.template.shape
        cells = h * w
        offs = offsets(rules.sensor_range)
        self._off_r = np.ascontiguousarray(offs[:, 0])
        self._off_c = np.ascontiguousarray(offs[:, 1])
        self._pairs = np.array(rules.pairs, dtype=np.int64).reshape(-1, 2)
        self._maps_cache: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.rngs: list[np.random.Generator | None] = [None] * k
        self.keys: list[EpisodeKey | None] = [None] * k
        # The state of every slot: the world's arrays, slot first.
        self._truth = np.zeros((k, cells), dtype=np.int8)
        self._sight = np.zeros((k, cells, len(offs)), dtype=np.bool_)
        self._explorable = np.zeros((k, cells), dtype=np.bool_)
        self._n_explorable = np.ones(k, dtype=np.int64)
        self._pos = np.zeros((k, n, 2), dtype=np.int64)
        self._maps = np.full((k, n, cells), UNKNOWN, dtype=np.int8)
        self._team_known = np.zeros((k, cells), dtype=np.bool_)
        self._radio_until = np.full((k, n), -1, dtype=np.int64)
        self._seen_pos = np.full((k, n, n, 2), -1, dtype=np.int64)
        self._seen_at = np.full((k, n, n), -1, dtype=np.int64)
        self._act_fail = np.zeros((k, t1, n), dtype=np.bool_)
        self._act_choice = np.zeros((k, t1, n), dtype=np.float64)
        self._scan_fail = np.zeros((k, t1, n, len(offs)), dtype=np.bool_)
        self._comm_fail = np.zeros((k, t1, len(self._pairs)), dtype=np.bool_)
        self._step = np.zeros(k, dtype=np.int64)
        self._known = np.zeros(k, dtype=np.int64)
        self._rec_pos = np.zeros((k, t1, n, 2), dtype=np.int16)
        self._rec_known = np.zeros((k, t1), dtype=np.int32)
        self._rec_in_range = np.zeros((k, t1), dtype=np.uint32)
        self._rec_exchanged = np.zeros((k, t1), dtype=np.uint32)
        self._rec_failed = np.zeros((k, t1), dtype=np.uint32)
        self._rec_collisions = np.zeros((k, t1, n), dtype=np.bool_)
        self._rec_act_failed = np.zeros((k, t1, n), dtype=np.bool_)
        self._rec_unreachable = np.zeros((k, t1, n), dtype=np.bool_)
        # What each robot's map knows, for rewards and infos.
        self._own_known = np.zeros((k, n), dtype=np.int64)
        self._own_explorable = np.zeros((k, n), dtype=np.int64)
        self.last_distance = np.zeros((k, n), dtype=np.float64)
        self._best = np.zeros((k, n, N_DIRECTIONS), dtype=np.int64)
        self._everywhere = np.ones(k, dtype=np.bool_)
        self.final: FinalStep | None = None
        """The slots whose episode ended in the last :meth:`step`, else None."""

    # ------------------------------------------------------------------------------ spaces

    @property
    def single_observation_space(self) -> Any:
        return self.template.observation_space(self.possible_agents[0])

    @property
    def single_action_space(self) -> Any:
        return self.template.action_space(self.possible_agents[0])

    @property
    def n_robots(self) -> int:
        return len(self.possible_agents)

    # ------------------------------------------------------------------------------ episodes

    def reset(
        self, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Draw a new episode in every slot: slot k from ``default_rng(seed + k)`` (or
        ``seed[k]`` given K seeds), or, unseeded, from its generator so far (seeded from OS
        entropy on first use). ``options`` fix parts of the episode as in ExplorationEnv."""
        k = self.num_envs
        if seed is not None:
            seeds = self._slot_seeds(seed)
            self.rngs = [np.random.default_rng(s) for s in seeds]
        for slot in range(k):
            self._reset_slot(slot, options)
        self.final = None
        everywhere = self._everywhere
        self._after_step(everywhere, placement=everywhere)
        return self._observations(), self._infos()

    def _slot_seeds(self, seed: int | Sequence[int]) -> list[int]:
        k = self.num_envs
        if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(k)]
        seeds = list(seed)  # type: ignore[arg-type]
        if len(seeds) != k or not all(isinstance(s, int | np.integer) for s in seeds):
            raise ValueError(f"seed must be an int or {k} ints (one per slot), got {seed!r}")
        return [int(s) for s in seeds]

    def _map_tables(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The flat grid, line-of-sight table and explorable mask of a map, made once."""
        tables = self._maps_cache.get(index)
        if tables is None:
            grid = self.ds.map(self.split, index)
            if grid.shape != self.shape:
                raise DatasetError(f"{self.ds.id}: map {index} of {self.split} is not {self.shape}")
            sight = sight_table(grid, self.rules.sensor_range)
            tables = (grid.ravel().astype(np.int8), sight, explorable_mask(grid).ravel())
            self._maps_cache[index] = tables
        return tables

    def _reset_slot(self, k: int, options: dict[str, Any] | None = None) -> None:
        rng = self.rngs[k]
        if rng is None:
            rng = self.rngs[k] = np.random.default_rng()
        key = self.keys[k] = draw_key(rng, self.ds, self.split, self.condition_indices, options)
        truth, sight, explorable = self._map_tables(key.map_index)
        h, w = self.shape
        schedule = make_schedule(
            key.schedule_seed(self.ds.seed), self.rules, self.ds.conditions[key.condition]
        )
        corner = self.ds.manifest.start_corners[key.start]
        self._truth[k], self._sight[k], self._explorable[k] = truth, sight, explorable
        self._n_explorable[k] = int(explorable.sum())
        self._pos[k] = corner_starts(h, w, corner)
        self._maps[k] = UNKNOWN
        self._team_known[k] = False
        self._radio_until[k] = -1
        self._seen_pos[k] = -1
        self._seen_at[k] = -1
        self._act_fail[k], self._act_choice[k] = schedule.act_fail, schedule.act_choice
        self._scan_fail[k], self._comm_fail[k] = schedule.scan_fail, schedule.comm_fail
        self._step[k] = 0
        self._known[k] = 0
        self._rec_collisions[k, 0] = False
        self._rec_act_failed[k, 0] = False
        self._rec_unreachable[k, 0] = False
        bk.place(
            k, h, w, self._truth, self._sight, self._off_r, self._off_c, self._explorable,
            self._pos, self._maps, self._team_known, self._radio_until, self._seen_pos,
            self._seen_at, self._scan_fail, self._comm_fail, self._pairs, self.rules.comm_range,
            self.rules.radio_down_steps, self._known, self._rec_pos, self._rec_known,
            self._rec_in_range, self._rec_exchanged, self._rec_failed,
        )  # fmt: skip

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Play one step in every slot: ``actions`` int[K, N] (moves 0..8, or directions 0..7).
        Returns observations, rewards float64[K, N], terminated bool[K], truncated bool[K] and
        infos; a slot that ended is reset at once (see :attr:`final`)."""
        moves, goals = self._actions(actions)
        before_positions = self._pos.copy()
        before = (self._own_known.copy(), self._own_explorable.copy(), self._known.copy())
        h, w = self.shape
        bk.step_slots(
            self._everywhere, moves, goals, h, w, self._truth, self._sight, self._off_r,
            self._off_c, self._explorable, self._pos, self._maps, self._team_known,
            self._radio_until, self._seen_pos, self._seen_at, self._act_fail, self._act_choice,
            self._scan_fail, self._comm_fail, self._pairs, self.rules.comm_range,
            self.rules.radio_down_steps, self._step, self._known, self._rec_pos,
            self._rec_known, self._rec_in_range, self._rec_exchanged, self._rec_failed,
            self._rec_collisions, self._rec_act_failed, self._rec_unreachable,
        )  # fmt: skip
        self._after_step(self._everywhere, before_positions=before_positions)
        rewards = self._rewards(before)
        complete = self._known >= self._n_explorable
        out_of_time = ~complete & (self._step >= min(self.max_cycles, self.rules.t_max))
        done = np.flatnonzero(complete | out_of_time)
        observations, infos = self._observations(), self._infos(done)
        self.final = None
        if len(done):
            self.final = self._finish(done, observations)
            for slot in done.tolist():
                self._reset_slot(slot)
            mask = np.zeros(self.num_envs, dtype=np.bool_)
            mask[done] = True
            self._after_step(mask, placement=mask)
            self._replace_rows(observations, self._observations(done), done)
        return observations, rewards, complete, out_of_time, infos

    # ------------------------------------------------------------------------------ helpers

    def _actions(self, actions: Any) -> tuple[np.ndarray, np.ndarray]:
        """Moves and goals (flat cells, -1: none) int64[K, N] from the actions, checked."""
        k, n = self.num_envs, self.n_robots
        a = np.asarray(actions)
        if a.shape != (k, n) or not (np.issubdtype(a.dtype, np.integer) or a.dtype == bool):
            if a.shape == (k, n) and np.issubdtype(a.dtype, np.floating) and np.all(a == a // 1):
                a = a.astype(np.int64)
            else:
                raise ValueError(
                    f"actions must be integers of shape ({k}, {n}) (slot, robot), got "
                    f"{a.dtype} of shape {a.shape}"
                )
        a = a.astype(np.int64, copy=False)
        size = N_DIRECTIONS if self.action_format == "directions" else len(MOVES)
        bad = np.argwhere((a < 0) | (a >= size))
        if len(bad):
            slot, robot = (int(v) for v in bad[0])
            what = "direction" if size == N_DIRECTIONS else "move"
            raise ValueError(
                f"slot {slot}, robot {robot}: {what} {int(a[slot, robot])} is not in 0..{size - 1}"
            )
        goals = np.full((k, n), -1, dtype=np.int64)
        if self.action_format == "moves":
            return a, goals
        best = self._best
        cells = self.shape[0] * self.shape[1]
        chosen = np.take_along_axis(best, a[..., None], axis=2)[..., 0]
        masked = chosen == np.iinfo(np.int64).max
        open_any = (best != np.iinfo(np.int64).max).any(axis=2)
        refused = masked & open_any
        if refused.any():
            slot, robot = (int(v) for v in np.argwhere(refused)[0])
            allowed = np.flatnonzero(best[slot, robot] != np.iinfo(np.int64).max).tolist()
            raise ValueError(
                f"slot {slot}, robot {robot}: direction {int(a[slot, robot])} is masked (no "
                f"frontier reachable on its own map in that sector); its action_mask allows "
                f"{allowed}"
            )
        goals = np.where(masked, -1, chosen % cells)
        return np.zeros((k, n), dtype=np.int64), goals

    def _after_step(
        self,
        slots: np.ndarray,
        placement: np.ndarray | None = None,
        before_positions: np.ndarray | None = None,
    ) -> None:
        """What each robot's map knows and how far it moved (0 at placement), and the sectors'
        targets for ``directions``, in the ``slots`` mask."""
        before = self._pos if before_positions is None else before_positions
        bk.tally_slots(
            slots, self._maps, self._explorable, before, self._pos, DISTANCES, self._own_known,
            self._own_explorable, self.last_distance,
        )  # fmt: skip
        if self.action_format == "directions":
            from benchmark.envs.directions import _sector_table

            h, w = self.shape
            bk.best_keys_slots(slots, self._maps, h, w, self._pos, _sector_table(h, w), self._best)

    def _rewards(self, before: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
        known_before, explorable_before, team_before = before
        change = StepChange(
            known_before=known_before, known=self._own_known,
            explorable_before=explorable_before, explorable=self._own_explorable,
            team_before=team_before, team=self._known, moved=self.last_distance,
            cells=self._n_explorable,
        )  # fmt: skip
        return np.asarray(self.reward(change), dtype=np.float64).reshape(self.num_envs, -1)

    def team(self, slots: np.ndarray | None = None) -> TeamBatch:
        """The teams of ``slots`` (default: all) as the encoders read them: what the
        ParallelEnv's world observes, stacked, in fresh arrays."""
        index = slice(None) if slots is None else slots
        k = self.num_envs if slots is None else len(slots)
        n = self.n_robots
        h, w = self.shape
        step = self._step[index]
        mates = self._seen_pos[index].copy()
        own = np.arange(n)
        mates[:, own, own] = self._pos[index]
        at = self._seen_at[index].copy()
        at[:, own, own] = step[:, None]
        rows = np.arange(self.num_envs)[index]
        return TeamBatch(
            step=step + 1,
            local_maps=self._maps[index].reshape(k, n, h, w).copy(),
            positions=self._pos[index].copy(),
            teammate_positions=mates,
            teammate_seen_at=at,
            goal_unreachable=self._rec_unreachable[rows, step].copy(),
        )

    def _observations(self, slots: np.ndarray | None = None) -> Any:
        """The observations of ``slots`` (default: all), stacked: an array [K, N, ...] for the
        array formats, a dict of them for ``dict``; with ``directions``, the mask beside, as
        the ParallelEnv adds it (:func:`benchmark.envs.directions.with_mask`)."""
        stacked = self._format.encode(self.team(slots), self.image_layout)
        if self.action_format != "directions":
            return stacked
        masks = self.action_masks() if slots is None else self.action_masks()[slots]
        if isinstance(stacked, dict):
            return {**stacked, "action_mask": masks}
        return {"observation": stacked, "action_mask": masks}

    def action_masks(self) -> np.ndarray:
        """int8[K, N, 8]: 1 where a sector holds a frontier reachable on the robot's own map
        (``directions``)."""
        return (self._best != np.iinfo(np.int64).max).astype(np.int8)

    def _replace_rows(self, observations: Any, rows: Any, slots: np.ndarray) -> None:
        if isinstance(observations, dict):
            for key, value in observations.items():
                value[slots] = rows[key]
        else:
            observations[slots] = rows

    def state(self) -> np.ndarray:
        """Each slot's centralised state, the ParallelEnv's ``state()`` stacked: [K, ...]."""
        return self._format.state(self.team(), self.image_layout)

    def _infos(self, ended: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The ParallelEnv's infos, each key an array [K, N, ...] (``exchanged_with``
        bool[K, N, N], by robot id); the benchmark's metrics of the slots whose episode
        ``ended`` in this step (-1 elsewhere, :mod:`benchmark.envs.episode_info`)."""
        k, n = self.num_envs, self.n_robots
        cells = self._n_explorable[:, None].astype(np.float64)
        exchanged = self._rec_exchanged[np.arange(k), self._step].astype(np.int64)
        partners = np.zeros((k, n, n), dtype=np.bool_)
        for p, (i, j) in enumerate(self.rules.pairs):
            on = (exchanged >> p) & 1 == 1
            partners[:, i, j] |= on
            partners[:, j, i] |= on
        at = (np.arange(k), self._step)
        return {
            "own_coverage": self._own_explorable / cells,
            "team_coverage": np.repeat(self._known[:, None] / cells, n, axis=1),
            "exchanged_with": partners,
            "collided": self._rec_collisions[at].copy(),
            "action_failed": self._rec_act_failed[at].copy(),
            "goal_unreachable": self._rec_unreachable[at].copy(),
            **self._episode_infos(ended),
        }

    def _episode_infos(self, ended: np.ndarray | None) -> dict[str, np.ndarray]:
        k, n = self.num_envs, self.n_robots
        out = {key: np.full((k, n), NOT_ENDED) for key in EPISODE_INFO_KEYS}
        for slot in [] if ended is None else ended.tolist():
            for key, value in episode_info(self.trajectory(slot), self.rules).items():
                out[key][slot] = value
        return out

    def _finish(self, done: np.ndarray, observations: Any) -> FinalStep:
        trajectories = [self.trajectory(int(k)) for k in done]
        keys = [self.keys[int(k)] for k in done]
        rows = (
            {key: value[done].copy() for key, value in observations.items()}
            if isinstance(observations, dict)
            else observations[done].copy()
        )
        return FinalStep(done, rows, trajectories, keys)  # type: ignore[arg-type]

    def trajectory(self, k: int) -> Trajectory:
        """Slot ``k``'s episode so far, as the world records it."""
        s = int(self._step[k]) + 1
        return Trajectory(
            positions=self._rec_pos[k, :s].copy(),
            known=self._rec_known[k, :s].copy(),
            n_explorable=int(self._n_explorable[k]),
            in_range=self._rec_in_range[k, :s].copy(),
            exchanged=self._rec_exchanged[k, :s].copy(),
            attempt_failed=self._rec_failed[k, :s].copy(),
            collisions=self._rec_collisions[k, :s].copy(),
            act_failed=self._rec_act_failed[k, :s].copy(),
            goal_unreachable=self._rec_unreachable[k, :s].copy(),
            messages=np.zeros(s, dtype=np.int32),
        )
