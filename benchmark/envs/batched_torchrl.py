"""The batched environment as TorchRL's ``EnvBase`` of ``batch_size=[K]``, and BenchMARL's backend.

:class:`BatchedTorchRLEnv` lays its data out as TorchRL's ``PettingZooWrapper(env,
categorical_actions=True, return_state=True)`` lays out one
:class:`~benchmark.envs.exploration.ExplorationEnv`, with the K slots in front: the group
``"robot"`` holds ``observation`` (a tensordict for ``dict``, and ``{"observation": ...}`` for
the array formats with ``directions``), ``action`` (int64, one of n), ``reward``, ``done``,
``terminated``, ``truncated``, ``info`` and, with ``directions``, ``action_mask`` (bool); the
root holds ``state`` (unless ``return_state=False``, as the wrapper's own keyword leaves it out)
and the team's ``done``, ``terminated``, ``truncated``. Its specs are made by
the same TorchRL function from the same per-agent spaces, so code written for the wrapped
ParallelEnv (BenchMARL's MAPPO, ``docs/recipes/``) takes this one with only the batch size
changed, and slot k seeded ``s + k`` plays step for step what a wrapped env seeded ``s + k``
plays (``tests/test_env_batched_torchrl.py``).

The batched env resets a slot in the step that ends its episode; the step here hands out the
episode's last observation, state and infos (``"next"``) and keeps the new episode's first ones
for the ``_reset`` that TorchRL's ``step_and_maybe_reset`` sends for that slot next. This module
needs the ``marl`` extra (TorchRL); nothing else in the environment imports it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Categorical, Composite, OneHot, Unbounded
from torchrl.envs import EnvBase
from torchrl.envs.libs.gym import _gym_to_torchrl_spec_transform, set_gym_backend

from benchmark.envs.batched import BatchedExplorationEnv

GROUP = "robot"
"""The one group of agents, as PettingZooWrapper names it from ``robot_0``, ``robot_1``, ..."""
MASK = "action_mask"


def _spec(space: Any, device: Any, categorical: bool = False) -> Any:
    # TorchRL's own translation of a Gymnasium space, as PettingZooWrapper makes its specs.
    with set_gym_backend("gymnasium"):
        return _gym_to_torchrl_spec_transform(
            space, remap_state_to_observation=False, categorical_action_encoding=categorical,
            device=device,
        )  # fmt: skip


def _tensor(value: np.ndarray, dtype: torch.dtype, classes: int = 0) -> torch.Tensor:
    """``value`` as a tensor of ``dtype``: a view of the array where the dtypes agree (the batched
    env hands out fresh arrays every step), one-hot of ``classes`` for a ``Discrete`` inside a
    ``Dict``, as the spec's ``encode`` makes it."""
    tensor = torch.from_numpy(np.ascontiguousarray(value))
    if classes:
        return torch.nn.functional.one_hot(tensor.long(), classes).to(dtype)
    return tensor if tensor.dtype == dtype else tensor.to(dtype)


def _leaves(spec: Any) -> Any:
    """What :func:`_tensor` makes of each observation array under ``spec``: (dtype, classes),
    nested as the observations are; read once, not at every step."""
    if isinstance(spec, Composite):
        return {key: _leaves(value) for key, value in spec.items()}
    return spec.dtype, spec.space.n if isinstance(spec, OneHot) else 0


def _with_rows(observations: Any, rows: Any, slots: np.ndarray) -> Any:
    """A copy of the step's observations with ``rows`` in the ``slots``."""
    if isinstance(observations, dict):
        return {key: _with_rows(value, rows[key], slots) for key, value in observations.items()}
    out = observations.copy()
    out[slots] = rows
    return out


class BatchedTorchRLEnv(EnvBase):
    """K episodes of :class:`~benchmark.envs.batched.BatchedExplorationEnv` as one TorchRL env;
    ``seed`` seeds slot k with ``seed + k`` (``config``: the batched env's keywords).
    ``return_state=False`` leaves out the centralised ``state``, as PettingZooWrapper's keyword
    does: half the bytes a collector copies at every step in ``flat``, for learners whose
    critics read the observations (BenchMARL's MAPPO concatenates them where there is none).

    ``reset()`` draws a new episode in every slot (``seed``: reseeded first); a partial reset
    (a ``"_reset"`` mask, as collectors send) hands out the episodes the last step began in the
    slots it ended, and refuses a slot whose episode had not ended: a slot's episode is cut by
    ``max_cycles``, not by a collector's ``max_frames_per_traj``.
    """

    def __init__(
        self, num_envs: int, *, seed: int | None = None, device: Any = "cpu",
        return_state: bool = True, **config: Any,
    ) -> None:  # fmt: skip
        if not isinstance(return_state, bool):
            raise ValueError(f"return_state must be True or False, got {return_state!r}")
        self.return_state = return_state
        self.core = BatchedExplorationEnv(num_envs, **config)
        super().__init__(device=device, batch_size=torch.Size([self.core.num_envs]))
        self.group_map = {GROUP: list(self.core.possible_agents)}
        self._pending: TensorDictBase | None = None
        """What the slots that ended in the last step start their next episode with."""
        self._pending_slots = np.zeros(self.core.num_envs, dtype=bool)
        _, infos = self.core.reset(seed=seed)
        self._make_specs(infos)

    @property
    def max_cycles(self) -> int:
        """Steps after which an episode is truncated (BenchMARL's ``max_steps`` reads it)."""
        return int(self.core.max_cycles)

    # ------------------------------------------------------------------------------ specs

    def _make_specs(self, infos: dict[str, np.ndarray]) -> None:
        core, k, device = self.core, self.core.num_envs, self.device
        n, agent = core.n_robots, core.possible_agents[0]
        observation = _spec(core.template.observation_space(agent), device)
        self.has_action_mask = isinstance(observation, Composite) and MASK in observation
        group = Composite(shape=(n,), device=device)
        action = _spec(core.template.action_space(agent), device, categorical=True)
        if self.has_action_mask:
            del observation[MASK]
            group[MASK] = Categorical(2, shape=(n, action.space.n), dtype=torch.bool, device=device)
        group["observation"] = observation.expand(n, *observation.shape)
        info = {key: Unbounded(shape=value.shape[1:], device=device)
                for key, value in infos.items() if key != MASK}  # fmt: skip
        if info:
            group["info"] = Composite(info, shape=(n,), device=device)
        state = _spec(core.template.state_space, device)
        root = {"state": state.expand(k, *state.shape)} if self.return_state else {}
        self.observation_spec = Composite(
            {GROUP: group.expand(k, n), **root}, shape=(k,), device=device
        )
        self.action_spec = Composite(
            {GROUP: Composite({"action": action.expand(k, n)}, shape=(k, n), device=device)},
            shape=(k,), device=device,
        )  # fmt: skip
        self.reward_spec = Composite(
            {GROUP: Composite(
                {"reward": Unbounded(shape=(k, n, 1), device=device)}, shape=(k, n), device=device
            )},
            shape=(k,), device=device,
        )  # fmt: skip
        flags = ("done", "terminated", "truncated")

        def done(*shape: int) -> Any:
            return Categorical(2, shape=(*shape, 1), dtype=torch.bool, device=device)

        self.done_spec = Composite(
            {**{f: done(k) for f in flags},
             GROUP: Composite({f: done(k, n) for f in flags}, shape=(k, n), device=device)},
            shape=(k,), device=device,
        )  # fmt: skip
        self._observation_leaves = _leaves(self.observation_spec[GROUP, "observation"])
        self._state_leaf = _leaves(state)
        self._info_keys = list(info)

    # ------------------------------------------------------------------------------ episodes

    def _set_seed(self, seed: int | None) -> None:
        """Reseed every slot (slot k with ``seed + k``) and draw its episode, as
        PettingZooWrapper's seeding resets its env; the next ``reset()`` draws the next one."""
        self.core.reset(seed=seed)
        self._pending, self._pending_slots[:] = None, False

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        reset = None if tensordict is None else tensordict.get("_reset", None)
        if reset is not None and self._pending is not None and "seed" not in kwargs:
            asked = reset.reshape(self.core.num_envs).cpu().numpy()
            mid_episode = asked & ~self._pending_slots
            if not mid_episode.any():
                return self._pending.clone(False)
            if not asked.all():
                raise ValueError(
                    f"_reset: slots {np.flatnonzero(mid_episode).tolist()} are mid-episode; a "
                    f"slot resets only when its episode ends (max_cycles cuts episodes)"
                )
        elif reset is not None and not bool(reset.all()):
            raise ValueError(
                f"_reset: slots {np.flatnonzero(reset.reshape(-1).cpu().numpy()).tolist()} are "
                f"mid-episode; a slot resets only when its episode ends (max_cycles cuts episodes)"
            )
        observations, infos = self.core.reset(kwargs.get("seed"), kwargs.get("options"))
        self._pending, self._pending_slots[:] = None, False
        self._mask_actions(observations)
        return self._output(observations, self._state(), infos)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = tensordict.get((GROUP, "action")).cpu().numpy()
        observations, rewards, terminated, truncated, infos = self.core.step(actions)
        state, final = self._state(), self.core.final
        self._mask_actions(observations)
        self._pending, self._pending_slots[:] = None, False
        if final is not None:
            slots = final.slots
            self._pending_slots[slots] = True
            # The new episodes' first observations wait for the collector's reset of the slots.
            self._pending = self._output(observations, state, self.core.infos())
            observations = _with_rows(observations, final.observations, slots)
            if self.has_action_mask:  # PettingZooWrapper's mask of agents no longer acting
                observations[MASK][slots] = 1
            if state is not None:
                assert final.states is not None
                state = state.copy()
                state[slots] = final.states
        n = rewards.shape[1]
        root: dict[str, Any] = {}
        group: dict[str, Any] = {"reward": torch.from_numpy(rewards.astype(np.float32)[..., None])}
        for flag, value in (("done", terminated | truncated), ("terminated", terminated),
                            ("truncated", truncated)):  # fmt: skip
            root[flag] = torch.from_numpy(value[:, None])
            group[flag] = torch.from_numpy(np.repeat(value[:, None, None], n, axis=1))
        return self._output(observations, state, infos, root, group)

    # ------------------------------------------------------------------------------ helpers

    def _state(self) -> np.ndarray | None:
        return self.core.state() if self.return_state else None

    def _mask_actions(self, observations: Any) -> None:
        """Mask the action spec with the next actions' mask, as PettingZooWrapper does, so that
        ``rand_action`` samples open directions only; a robot with none open may take any (each
        stays), where TorchRL's sampling fails on an all-closed mask."""
        if self.has_action_mask:
            mask = torch.from_numpy(observations[MASK].astype(bool))
            mask |= ~mask.any(-1, keepdim=True)
            self.action_spec[GROUP, "action"].update_mask(mask.to(self.device))

    def _output(
        self, observations: Any, state: np.ndarray | None, infos: dict[str, Any],
        root: dict[str, Any] | None = None, group: dict[str, Any] | None = None,
    ) -> TensorDict:  # fmt: skip
        """A step's or reset's output from the batched env's arrays (and the step's ``root`` and
        ``group`` tensors: rewards, done flags). Its leaves are views of those arrays where the
        dtypes agree, and the tensordicts are made unchecked, as TorchRL's Brax env makes its
        own: the specs are checked once (``tests/test_env_batched_torchrl.py``), and a checked
        ``TensorDict`` cost more than the rest of this wrapper's step."""
        k, n = self.core.num_envs, self.core.n_robots
        leaves = self._observation_leaves
        group = {} if group is None else group
        if isinstance(observations, dict):
            if MASK in observations:
                group[MASK] = torch.from_numpy(observations[MASK].astype(bool))
            group["observation"] = {
                key: _tensor(value, *leaves[key]) for key, value in observations.items()
                if key != MASK
            }  # fmt: skip
        else:
            group["observation"] = _tensor(observations, *leaves)
        if self._info_keys:
            group["info"] = {key: torch.from_numpy(np.asarray(infos[key], dtype=np.float32))
                             for key in self._info_keys}  # fmt: skip
        cpu = torch.device("cpu")
        source = {} if root is None else root
        source[GROUP] = TensorDict._new_unsafe(group, batch_size=torch.Size((k, n)), device=cpu)
        if state is not None:
            source["state"] = _tensor(state, *self._state_leaf)
        out = TensorDict._new_unsafe(source, batch_size=self.batch_size, device=cpu)
        return out if self.device == cpu else out.to(self.device)


def make_env(
    num_envs: int, device: Any = "cpu", seed: int | None = None, return_state: bool = True,
    **config: Any,
) -> BatchedTorchRLEnv:  # fmt: skip
    """The batched env for BenchMARL's task class: ``num_envs`` slots seeded ``seed + k``, its
    tensors on ``device``; ``config`` is the task's config, ExplorationEnv's keywords (but
    ``render_mode``)."""
    return BatchedTorchRLEnv(
        num_envs, seed=seed, device=device, return_state=return_state, **config
    )
