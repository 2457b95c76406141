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

from benchmark.api.geometry import sight_table
from benchmark.api.protocol import MOVES, corner_starts
from benchmark.api.search import CARD
from benchmark.api.sectors import N_DIRECTIONS
from benchmark.dataset import Dataset, DatasetError
from benchmark.envs.actions import STAY, resolve_directions
from benchmark.envs.draws import draw_key
from benchmark.envs.episode_info import EPISODE_INFO_KEYS, NOT_ENDED, episode_info
from benchmark.envs.rewards import Reward, StepChange
from benchmark.envs.slots import Slots
from benchmark.envs.team_batch import TeamBatch
from benchmark.sim.maps import explorable_mask
from benchmark.sim.schedule import EpisodeKey, make_schedule
from benchmark.sim.trajectory import Trajectory

_OPEN_NONE = np.iinfo(np.int64).max
"""A sector's key where it holds no reachable frontier (the search's UNREACHABLE)."""


def max_threads() -> int:
    """The most threads numba may run (``NUMBA_NUM_THREADS``; the machine's cores by default)."""
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]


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
    states: np.ndarray | None = None
    """Their last centralised states, as :meth:`BatchedExplorationEnv.state` (rows of ``slots``)."""


class BatchedExplorationEnv:
    """K episodes of a dataset split in lockstep; the keywords are ExplorationEnv's."""

    def __init__(
        self,
        num_envs: int,
        dataset: str | Dataset = "usar-v1",
        split: str = "train",
        conditions: list[str] | None = None,
        *,
        threads: int = 1,
        **env_kwargs: Any,
    ) -> None:
        """``env_kwargs`` are ExplorationEnv's keywords (reward, max_cycles, the formats,
        ``strict``, ``info_action_mask``), but ``render_mode``: K episodes draw nothing.
        ``threads`` > 1 steps the slots on that many of numba's threads: faster on idle cores,
        far slower on busy ones (each step waits for its slowest thread; ``docs/env.md``)."""
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive number of episodes, got {num_envs!r}")
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"threads must be a positive number, got {threads!r}")
        if threads > 1:
            import numba

            if threads > max_threads():
                raise ValueError(
                    f"threads={threads}, but numba has {max_threads()} (NUMBA_NUM_THREADS, the "
                    "machine's cores by default)"
                )
            numba.set_num_threads(threads)
        if env_kwargs.get("render_mode") is not None:
            raise ValueError("the batched environment does not render; use ExplorationEnv")
        from benchmark.envs.exploration import ExplorationEnv

        # One ParallelEnv, never stepped, checks the keywords and holds the spaces, formats and
        # reward both envs share.
        self.template = t = ExplorationEnv(dataset, split, conditions, **env_kwargs)
        try:
            t.ds.manifest.generator.shape  # noqa: B018  (raises for maps of several shapes)
        except DatasetError as exc:  # the slots' arrays have one shape
            raise DatasetError(
                f"{t.ds.id}: BatchedExplorationEnv needs maps of one shape, but {exc}; "
                "play it in ExplorationEnv with observation_format='egocentric'"
            ) from None
        self._format, self.image_layout = t._format, t.image_layout
        self.ds, self.split, self.rules, self.shape = t.ds, split, t.ds.rules, t.shape
        self.num_envs = k = int(num_envs)
        self.reward: Reward = t.reward
        self.observation_format, self.action_format = t.observation_format, t.action_format
        self.strict, self.info_action_mask = t.strict, t.info_action_mask
        self.condition_indices, self.max_cycles = t.condition_indices, t.max_cycles
        self.possible_agents = list(t.possible_agents)
        self.slots = Slots(k, self.rules, self.shape, threads)
        self._maps_cache: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.rngs: list[np.random.Generator | None] = [None] * k
        self.keys: list[EpisodeKey | None] = [None] * k
        self.direction_taken = np.full((k, self.n_robots), STAY, dtype=np.int64)
        """The sector each robot's direction took in the last step (``directions``)."""
        self.final: FinalStep | None = None
        """The slots whose episode ended in the last :meth:`step`, else None."""

    @property
    def single_observation_space(self) -> Any:
        return self.template.observation_space(self.possible_agents[0])

    @property
    def single_action_space(self) -> Any:
        return self.template.action_space(self.possible_agents[0])

    @property
    def n_robots(self) -> int:
        return len(self.possible_agents)

    @property
    def last_distance(self) -> np.ndarray:
        """float64[K, N]: the distance each robot moved in the last step."""
        return self.slots.moved

    # ------------------------------------------------------------------------------ episodes

    def reset(
        self,
        seed: int | Sequence[int] | None = None,
        options: dict[str, Any] | Sequence[dict[str, Any]] | None = None,
    ) -> tuple[Any, dict[str, Any]]:
        """Draw a new episode in every slot: slot k from ``default_rng(seed + k)`` (or
        ``seed[k]`` given K seeds), or, unseeded, from its generator so far (seeded from OS
        entropy on first use). ``options`` fix parts of the episode as in ExplorationEnv, the
        same for every slot, or K of them, one per slot (a frozen episode each, for example)."""
        if seed is not None:
            self.rngs = [np.random.default_rng(s) for s in self._slot_seeds(seed)]
        per_slot = options if isinstance(options, Sequence) else [options] * self.num_envs
        if len(per_slot) != self.num_envs:
            raise ValueError(
                f"options must be one dict or {self.num_envs} (one per slot), got {len(per_slot)}"
            )
        for slot, slot_options in enumerate(per_slot):
            self._reset_slot(slot, slot_options)
        self.final = None
        self._count(self.slots.everywhere)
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
        """Slot ``k``'s next episode, drawn from its generator as ExplorationEnv.reset draws."""
        rng = self.rngs[k]
        if rng is None:
            rng = self.rngs[k] = np.random.default_rng()
        key = self.keys[k] = draw_key(rng, self.ds, self.split, self.condition_indices, options)
        truth, sight, explorable = self._map_tables(key.map_index)
        schedule = make_schedule(
            key.schedule_seed(self.ds.seed), self.rules, self.ds.conditions[key.condition]
        )
        starts = corner_starts(*self.shape, self.ds.manifest.start_corners[key.start])
        self.slots.load(k, truth, sight, explorable, starts, schedule)
        self.direction_taken[k] = STAY  # none played yet in the new episode (its reset infos)

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Play one step in every slot: ``actions`` int[K, N] (moves 0..8, or directions 0..7).
        Returns observations, rewards float64[K, N], terminated bool[K], truncated bool[K] and
        infos; a slot that ended is reset at once (see :attr:`final`)."""
        s = self.slots
        moves, goals = self._actions(actions)
        before = (s.own_known.copy(), s.own_explorable.copy(), s.known.copy())
        s.play(moves, goals, self.action_format == "directions")
        rewards = self._rewards(before)
        complete = s.known >= s.n_explorable
        out_of_time = ~complete & (s.step >= self.max_cycles)  # max_cycles <= t_max
        done = np.flatnonzero(complete | out_of_time)
        ended = {int(k): self.trajectory(int(k)) for k in done}
        observations, infos = self._observations(), self._infos(ended)
        self.final = None
        if len(done):
            self.final = self._finish(done, observations, ended)
            for slot in done.tolist():
                self._reset_slot(slot)
            mask = np.zeros(self.num_envs, dtype=np.bool_)
            mask[done] = True
            self._count(mask)
            self._replace_rows(observations, self._observations(done), done)
        return observations, rewards, complete, out_of_time, infos

    # ------------------------------------------------------------------------------ helpers

    def _count(self, mask: np.ndarray) -> None:
        self.slots.count(mask, self.action_format == "directions")

    def _actions(self, actions: Any) -> tuple[np.ndarray, np.ndarray]:
        """Moves and goals (flat cells, -1: none) int64[K, N] from the actions, checked."""
        k, n = self.num_envs, self.n_robots
        a = np.asarray(actions)
        integral = np.issubdtype(a.dtype, np.integer) or (
            np.issubdtype(a.dtype, np.floating) and bool(np.all(a == np.floor(a)))
        )
        if a.shape != (k, n) or not integral:
            raise ValueError(
                f"actions must be integers of shape ({k}, {n}) (slot, robot), got {a.dtype} of "
                f"shape {a.shape}"
            )
        a = a.astype(np.int64, copy=False)
        directions = self.action_format == "directions"
        size = N_DIRECTIONS if directions else len(MOVES)
        bad = np.argwhere((a < 0) | (a >= size))
        if len(bad):
            slot, robot = (int(v) for v in bad[0])
            raise ValueError(
                f"slot {slot}, robot {robot}: {'direction' if directions else 'move'} "
                f"{int(a[slot, robot])} is not in 0..{size - 1}"
            )
        if not directions:
            return a, np.full((k, n), -1, dtype=np.int64)
        masks = self.action_masks()
        taken = self.direction_taken = resolve_directions(a, masks)
        if self.strict and (redirected := (taken != a) & (taken != STAY)).any():
            slot, robot = (int(v) for v in np.argwhere(redirected)[0])
            raise ValueError(
                f"slot {slot}, robot {robot}: direction {int(a[slot, robot])} is masked (no "
                "frontier reachable on its own map in that sector); its action_mask allows "
                f"{np.flatnonzero(masks[slot, robot]).tolist()}"
            )
        cells = self.shape[0] * self.shape[1]
        best = np.take_along_axis(self.slots.best, np.maximum(taken, 0)[..., None], axis=2)
        goals = np.where(taken == STAY, -1, best[..., 0] % cells)
        return np.zeros((k, n), dtype=np.int64), goals

    def _rewards(self, before: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
        known_before, explorable_before, team_before = before
        s = self.slots
        change = StepChange(
            known_before=known_before, known=s.own_known,
            explorable_before=explorable_before, explorable=s.own_explorable,
            team_before=team_before, team=s.known, moved=s.moved, cells=s.n_explorable,
        )  # fmt: skip
        return np.asarray(self.reward(change), dtype=np.float64).reshape(self.num_envs, -1)

    def team(self, slots: np.ndarray | None = None) -> TeamBatch:
        """The teams of ``slots`` (default: all) as the encoders read them."""
        return self.slots.team(slots)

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

    def sector_distances(self) -> np.ndarray:
        """float64[K, N, 8]: each sector's nearest frontier's path distance on the robot's own
        map, inf where the sector is masked; what :func:`benchmark.api.sectors.sector_targets`
        gives (the same integer costs over ``search.CARD``)."""
        best = self.slots.best
        costs = (best // (self.shape[0] * self.shape[1])).astype(np.float64) / CARD
        return np.where(best == _OPEN_NONE, np.inf, costs)

    def action_masks(self) -> np.ndarray:
        """int8[K, N, 8]: 1 where a sector holds a frontier reachable on the robot's own map
        (``directions``)."""
        return (self.slots.best != _OPEN_NONE).astype(np.int8)

    def _replace_rows(self, observations: Any, rows: Any, slots: np.ndarray) -> None:
        if isinstance(observations, dict):
            for key, value in observations.items():
                value[slots] = rows[key]
        else:
            observations[slots] = rows

    def state(self) -> np.ndarray:
        """Each slot's centralised state, the ParallelEnv's ``state()`` stacked: [K, ...]."""
        return self._format.state(self.team(), self.image_layout)

    def infos(self) -> dict[str, np.ndarray]:
        """The infos of every slot now: after a step, for the slots it reset, their new
        episode's first (what a reset returns); elsewhere the step's, metrics not filled."""
        return self._infos()

    def _infos(self, ended: dict[int, Trajectory] | None = None) -> dict[str, np.ndarray]:
        """The ParallelEnv's infos, each key an array [K, N, ...] (``exchanged_with``
        bool[K, N, N], by robot id); the benchmark's metrics of the slots whose episode
        ``ended`` in this step, from their trajectories (-1 elsewhere,
        :mod:`benchmark.envs.episode_info`)."""
        s, n = self.slots, self.n_robots
        cells = s.n_explorable[:, None].astype(np.float64)
        return {
            "own_coverage": s.own_explorable / cells,
            "team_coverage": np.repeat(s.known[:, None] / cells, n, axis=1),
            "exchanged_with": s.partners(),
            "collided": s.now(s.rec_collisions).copy(),
            "action_failed": s.now(s.rec_act_failed).copy(),
            "goal_unreachable": s.now(s.rec_unreachable).copy(),
            **self._episode_infos(ended),
            **self._direction_infos(),
        }

    def _direction_infos(self) -> dict[str, np.ndarray]:
        """``direction_taken`` (-1 at a reset), and with ``info_action_mask`` the mask."""
        if self.action_format != "directions":
            return {}
        out = {"direction_taken": self.direction_taken.copy()}
        if self.info_action_mask:
            out["action_mask"] = self.action_masks()
        return out

    def _episode_infos(self, ended: dict[int, Trajectory] | None) -> dict[str, np.ndarray]:
        k, n = self.num_envs, self.n_robots
        out = {key: np.full((k, n), NOT_ENDED) for key in EPISODE_INFO_KEYS}
        for slot, trajectory in (ended or {}).items():
            for key, value in episode_info(trajectory, self.rules).items():
                out[key][slot] = value
        return out

    def _finish(
        self, done: np.ndarray, observations: Any, ended: dict[int, Trajectory]
    ) -> FinalStep:
        trajectories = list(ended.values())
        keys = [self.keys[int(k)] for k in done]
        rows = (
            {key: value[done].copy() for key, value in observations.items()}
            if isinstance(observations, dict)
            else observations[done].copy()
        )
        states = self._format.state(self.team(done), self.image_layout)
        return FinalStep(done, rows, trajectories, keys, states)  # type: ignore[arg-type]

    def trajectory(self, k: int) -> Trajectory:
        """Slot ``k``'s episode so far, as the world records it."""
        return self.slots.trajectory(k)
