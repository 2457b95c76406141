"""The batched environment as a Gymnasium vector env of agents, for SuperSuit/SB3-style learners.

:class:`AgentVectorEnv` turns a :class:`~benchmark.envs.batched.BatchedExplorationEnv` of K
slots and N robots into a ``gymnasium.vector.VectorEnv`` of K*N rows, each row one robot of one
episode, as SuperSuit's ``concat_vec_envs_v1(pettingzoo_env_to_vec_env_v1(env), K)`` lays them
out: row ``k * N + i`` is robot i of slot k (slot-major), slot k is seeded ``seed + k`` (copy k
in SuperSuit), and ``reset()`` without a seed goes on drawing from each slot's generator. One
policy shared by every row then learns from all robots of all episodes, stepped in one compiled
call instead of K ParallelEnvs in turn (``tests/test_env_batched_vector.py`` checks the rows
against SuperSuit's, step for step).

Where Gymnasium 1.x and SuperSuit 3.11 differ, this follows Gymnasium: ``observation_space`` is
the batched space (SuperSuit gives the single one), infos are a dict of arrays [K*N, ...] with a
``_key`` mask beside each (SuperSuit gives a list of dicts), terminations and truncations are
bool (SuperSuit: uint8) and rewards float64 (SuperSuit casts to float32). Autoreset is
``SAME_STEP``: the row of an episode that ended already holds the next episode's first
observation, and ``infos["final_obs"]`` (an object array, None in the other rows) and
``infos["final_info"]`` (a dict of arrays, masked) hold its last observation and infos; the top
level infos of those rows are the new episode's, as Gymnasium documents for that mode.
:class:`~benchmark.envs.batched_sb3.SB3VecEnv` adapts it to Stable-Baselines3.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from benchmark.envs.batched import BatchedExplorationEnv


@dataclass
class RowStep:
    """One step of every row, before any library's packing (:meth:`AgentVectorEnv.play`)."""

    observations: Any
    """[K*N, ...] (a dict of them for dict spaces); an ended row's is its new episode's first."""
    rewards: np.ndarray
    """float64[K*N]."""
    terminated: np.ndarray
    """bool[K*N]: the row's episode explored every explorable cell."""
    truncated: np.ndarray
    """bool[K*N]: the row's episode ran out of steps."""
    infos: dict[str, np.ndarray]
    """The step's infos [K*N, ...]: an ended row's are its episode's last."""
    reset_infos: dict[str, np.ndarray] | None
    """The infos after the resets [K*N, ...] (an ended row's: its new episode's first, the
    others' as ``infos``), or None if no episode ended."""
    ended: np.ndarray
    """int64[E]: the rows whose episode ended, ascending."""
    final_observations: Any
    """[E, ...]: their last observations (a dict of them for dict spaces)."""


class AgentVectorEnv(VectorEnv):
    """K*N agents of a batched env as one Gymnasium vector env (row ``k * N + i``: robot i of
    slot k); see the module's docstring for its seeding, infos and autoreset."""

    def __init__(self, env: BatchedExplorationEnv) -> None:
        if not isinstance(env, BatchedExplorationEnv):
            raise TypeError(f"env must be a BatchedExplorationEnv, got {type(env).__name__}")
        self.env = env
        """The batched env whose slots' robots are the rows."""
        self.num_slots, self.n_robots = env.num_envs, env.n_robots
        self.num_envs = self.num_slots * self.n_robots
        self.single_observation_space = env.single_observation_space
        self.single_action_space = env.single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {**env.template.metadata, "autoreset_mode": AutoresetMode.SAME_STEP}
        self.render_mode = None

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Draw a new episode in every slot: slot k (rows ``k * N .. k * N + N - 1``) seeded
        ``seed + k``, or ``seed[k]`` given one seed per slot (K, not K*N), or, unseeded, from
        its generator so far. ``options`` fix parts of every slot's episode, as
        ``ExplorationEnv.reset``'s do."""
        if options is not None and "reset_mask" in options:
            raise ValueError(
                "options['reset_mask'] is not supported: each slot resets itself in the step its "
                "episode ends (autoreset SAME_STEP), so reset() always resets every slot"
            )
        observations, infos = self.start(seed, options)
        return observations, _masked(infos, self.num_envs)

    def start(
        self, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, np.ndarray]]:
        """:meth:`reset`'s observations and infos as rows [K*N, ...], the infos unmasked."""
        observations, infos = self.env.reset(seed=seed, options=options)
        return self.rows(observations), self.rows(infos)

    def play(self, actions: Any) -> RowStep:
        """One step of every row with ``actions`` int[K*N] (row ``k * N + i``: robot i of slot
        k), unpacked; :meth:`step` and the SB3 adapter pack it each their library's way."""
        a = np.asarray(actions)
        if a.shape != (self.num_envs,):
            raise ValueError(
                f"actions must be one per row, shape ({self.num_envs},) (row k * "
                f"{self.n_robots} + i: robot i of slot k), got shape {a.shape}"
            )
        observations, rewards, terminated, truncated, infos = self.env.step(
            a.reshape(self.num_slots, self.n_robots)
        )
        final, n = self.env.final, self.n_robots
        reset_infos, ended, last = None, np.zeros(0, dtype=np.int64), None
        if final is not None:
            # The batched env's infos of an ended slot are its episode's last; those of its new
            # episode are what it reads now (every other slot's are unchanged by the resets).
            reset_infos = self.rows(self.env.infos())
            ended = (final.slots[:, None] * n + np.arange(n)).ravel()
            last = self.rows(final.observations)
        return RowStep(
            self.rows(observations),
            np.asarray(rewards, dtype=np.float64).reshape(-1),
            np.repeat(np.asarray(terminated, dtype=np.bool_), n),
            np.repeat(np.asarray(truncated, dtype=np.bool_), n),
            self.rows(infos),
            reset_infos,
            ended,
            last,
        )

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Gymnasium's step of every row: observations, rewards float64[K*N], terminations and
        truncations bool[K*N], infos (``final_obs`` and ``final_info`` where an episode
        ended)."""
        played = self.play(actions)
        rows = self.num_envs
        infos = _masked(played.infos if played.reset_infos is None else played.reset_infos, rows)
        if len(played.ended):
            ended = np.zeros(rows, dtype=np.bool_)
            ended[played.ended] = True
            final_obs = np.full(rows, None, dtype=object)
            for j, row in enumerate(played.ended.tolist()):
                final_obs[row] = row_of(played.final_observations, j)
            final_info: dict[str, Any] = {}
            for key, value in played.infos.items():
                kept = np.zeros_like(value)
                kept[ended] = value[ended]
                final_info[key], final_info[f"_{key}"] = kept, ended.copy()
            infos.update(final_obs=final_obs, _final_obs=ended, final_info=final_info)
            infos["_final_info"] = ended.copy()
        return played.observations, played.rewards, played.terminated, played.truncated, infos

    def rows(self, value: Any) -> Any:
        """An array [K, N, ...] (or a dict of them) as rows [K*N, ...]: views, no copies."""
        if isinstance(value, dict):
            return {key: self.rows(v) for key, v in value.items()}
        array = np.asarray(value)
        if array.ndim < 2 or array.shape[1] != self.n_robots:
            raise ValueError(
                f"expected an array [slots, {self.n_robots}, ...] from the batched env, got "
                f"shape {array.shape}"
            )
        return array.reshape(len(array) * self.n_robots, *array.shape[2:])


def row_of(observations: Any, row: int) -> Any:
    """Row ``row`` of stacked observations (of each key, for a dict): one agent's observation."""
    if isinstance(observations, dict):
        return {key: value[row] for key, value in observations.items()}
    return observations[row]


def _masked(infos: dict[str, np.ndarray], rows: int) -> dict[str, Any]:
    """Gymnasium's vector infos: every key beside a ``_key`` mask (here every row has each)."""
    out: dict[str, Any] = {}
    for key, value in infos.items():
        out[key], out[f"_{key}"] = value, np.ones(rows, dtype=np.bool_)
    return out
