"""The batched environment's agents as a Stable-Baselines3 ``VecEnv`` (needs the ``marl`` extra).

:class:`SB3VecEnv` hands SB3 the rows of an :class:`~benchmark.envs.batched_vector.AgentVectorEnv`
(row ``k * N + i``: robot i of slot k) in SB3's own terms, those of its ``DummyVecEnv``:
``reset()`` returns the observations only (the infos go to ``reset_infos``), ``step`` returns
observations, rewards, dones and a list of infos, one dict a row; the row of an episode that
ended holds the next episode's first observation, and its info the episode's last infos with
``terminal_observation`` (its last observation) and ``TimeLimit.truncated`` (truncated, not
terminated: SB3 then bootstraps the value of the last observation), its new infos in
``reset_infos``. SuperSuit's SB3 wrapper differs on two of these: it sets no
``TimeLimit.truncated`` (SB3 takes a truncation for a termination) and its done row's info is
the new episode's. ``seed(s)`` seeds the next ``reset()``: slot k with ``s + k``, as SuperSuit
seeds copy k. Kept apart from the vector env so that it imports without SB3.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from benchmark.envs.batched_vector import AgentVectorEnv, row_of


class SB3VecEnv(VecEnv):
    """An :class:`AgentVectorEnv` for SB3 (``PPO("MlpPolicy", SB3VecEnv(vector))``); its rows
    share one batched env, so attributes and methods are the batched env's, for all rows."""

    def __init__(self, vector: AgentVectorEnv) -> None:
        if not isinstance(vector, AgentVectorEnv):
            raise TypeError(f"vector must be an AgentVectorEnv, got {type(vector).__name__}")
        self.vector = vector
        """The Gymnasium vector env whose rows these are."""
        self._actions: np.ndarray | None = None
        self._next_seed: int | None = None
        self._next_options: dict[str, Any] | None = None
        super().__init__(
            vector.num_envs, vector.single_observation_space, vector.single_action_space
        )

    # ------------------------------------------------------------------------------ stepping

    def reset(self) -> Any:
        """Every slot's next episode (seeded as :meth:`seed` asked, once), observations only."""
        observations, infos = self.vector.start(self._next_seed, self._next_options)
        self.reset_infos = _row_dicts(infos, self.num_envs)
        self._next_seed = self._next_options = None
        return observations

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("call step_async(actions) before step_wait()")
        played = self.vector.play(self._actions)
        self._actions = None
        dones = played.terminated | played.truncated
        infos = _row_dicts(played.infos, self.num_envs)
        late = (played.truncated & ~played.terminated).tolist()
        for info, truncated in zip(infos, late, strict=True):
            info["TimeLimit.truncated"] = truncated
        if played.reset_infos is not None:
            fresh = _row_dicts(played.reset_infos, self.num_envs)
            for j, row in enumerate(played.ended.tolist()):
                infos[row]["terminal_observation"] = row_of(played.final_observations, j)
                self.reset_infos[row] = fresh[row]
        return played.observations, played.rewards.astype(np.float32), dones, infos

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next :meth:`reset`: slot k (its N rows) with ``seed + k``; None leaves every
        slot drawing from its generator. The rows' seeds, as SB3 asks."""
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)):
            raise ValueError(f"seed must be an int or None, got {seed!r}")
        self._next_seed = None if seed is None else int(seed)
        if seed is None:
            return [None] * self.num_envs
        n = self.vector.n_robots
        return [int(seed) + row // n for row in range(self.num_envs)]

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        """Options of the next :meth:`reset`, one dict for every slot (a list of equal ones is
        taken too: the slots reset together)."""
        if isinstance(options, list):
            if any(o != options[0] for o in options):
                raise ValueError(
                    "options must be the same for every row (the slots reset together), got "
                    f"{len({repr(o) for o in options})} different dicts"
                )
            options = options[0] if options else None
        self._next_options = dict(options) if options else None

    def close(self) -> None:
        self.vector.close()

    # ------------------------------------------------------------------------------ attributes

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The attribute of the vector env (else of the batched env), once per asked row."""
        owner = self.vector if hasattr(self.vector, attr_name) else self.vector.env
        value = getattr(owner, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the batched env, which all rows share (so only for all rows)."""
        self._all_rows(indices, "set_attr")
        setattr(self.vector.env, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **kwargs: Any
    ) -> list[Any]:
        """Call a method of the batched env once (all rows share it); its result for each row."""
        self._all_rows(indices, "env_method")
        result = getattr(self.vector.env, method_name)(*method_args, **kwargs)
        return [result] * self.num_envs

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """False for every row: no Gymnasium wrapper is below (the rows are no ``gym.Env``)."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs  # no render mode

    def _all_rows(self, indices: VecEnvIndices, what: str) -> None:
        if indices is not None and sorted(self._get_indices(indices)) != list(range(self.num_envs)):
            raise ValueError(
                f"{what} with indices={indices!r}: the {self.num_envs} rows share one batched "
                "env, so it applies to all rows (indices=None) or none"
            )


def _row_dicts(infos: dict[str, np.ndarray], rows: int) -> list[dict[str, Any]]:
    """Infos [R, ...] as one dict a row, SB3's form (a scalar as a Python value, an array as
    the row's view)."""
    keys = list(infos)
    columns = [v.tolist() if v.ndim == 1 else list(v) for v in infos.values()]
    if not keys:
        return [{} for _ in range(rows)]
    return [dict(zip(keys, values, strict=True)) for values in zip(*columns, strict=True)]
