"""``mre_exploration_v1`` as a BenchMARL task, added the way BenchMARL documents for a new task:
a :class:`~benchmarl.environments.TaskClass` that builds the environment (through TorchRL's
``PettingZooWrapper``) and says where its observations, state, masks and infos are, and a
:class:`~benchmarl.environments.Task` enum naming it.

    from benchmark.envs.benchmarl_task import ExplorationTask
    task = ExplorationTask.EXPLORATION.get_task(config={"observation_format": "flat"})

The config is :class:`~benchmark.envs.exploration.ExplorationEnv`'s keywords (``dataset`` an id).
BenchMARL's models take every observation leaf as [agents, features] (its MLP) or [agents, X, Y,
C] (its CNN, which casts to float and never scales), so the task hands them over through TorchRL
transforms (:meth:`ExplorationTaskClass.get_env_transforms`): ``dict`` leaves and state
flattened to float vectors, hwc planes (uint8, 0 to 255) as float 0 to 1. This module needs
the ``marl`` extra (BenchMARL, TorchRL); nothing else in the package imports it, so the
environment itself never needs them. ``docs/env.md`` ("Recipes") trains MAPPO on it.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import torch
from benchmarl.environments import Task, TaskClass
from tensordict.utils import NestedKey
from torchrl.data import Composite
from torchrl.envs import EnvBase, PettingZooWrapper
from torchrl.envs.transforms import (
    DTypeCastTransform,
    FlattenObservation,
    ObservationNorm,
    Transform,
)

from benchmark.envs.mre_exploration_v1 import parallel_env

ENV_NAME = "mre_exploration"

BACKENDS = ("batched", "pettingzoo")
"""What the task config's ``backend`` may name (default: the first)."""
"""The environment's name to BenchMARL (its folder of task configs, were there one)."""


def _only(env: EnvBase, key: str) -> Composite:
    """The observation spec with only ``key`` left in each group (the state dropped)."""
    spec = env.full_observation_spec_unbatched.clone()  # BenchMARL's specs are per episode
    for group in env.group_map:
        for name in list(spec[group].keys()):
            if name != key:
                del spec[group][name]
        if spec[group].is_empty():
            del spec[group]
    if "state" in spec:
        del spec["state"]
    return spec


def _model_inputs(env: EnvBase) -> dict[NestedKey, int]:
    """Each observation leaf and the state, with the dimensions before its features (the
    batched backend's slots, then for a group's leaves the agents), the action mask and infos
    left out."""
    episodes = len(env.batch_size)  # the batched backend's slots come first
    spec = env.observation_spec
    inputs: dict[NestedKey, int] = {"state": episodes} if "state" in spec else {}
    for group in env.group_map:
        leaves = spec[group, "observation"]
        if not isinstance(leaves, Composite):  # one array, not a Dict
            inputs[(group, "observation")] = episodes + 1
            continue
        for key in leaves.keys(True, True):
            path = (group, "observation", *((key,) if isinstance(key, str) else key))
            inputs[path] = episodes + 1
    return inputs


def model_transforms(env: EnvBase, observation_format: str) -> list[Transform]:
    """What BenchMARL's models need of ``env`` (a ``PettingZooWrapper`` of the environment):
    in ``dict``, every leaf flattened to one feature dimension and cast to float32 (its MLP
    refuses a leaf of another rank, ``local_map`` [3, H, W] among them, and multiplies no
    integers); uint8 planes (the hwc layout) cast to float32 and scaled to 0 .. 1."""
    spec, out = env.observation_spec, []
    for key, batch_dims in _model_inputs(env).items():
        leaf = spec[key]
        if observation_format == "dict":
            if len(leaf.shape) - batch_dims > 1:
                out.append(FlattenObservation(batch_dims - len(leaf.shape), -1, in_keys=[key]))
            if leaf.dtype != torch.float32:
                out.append(DTypeCastTransform(leaf.dtype, torch.float32, in_keys=[key]))
        elif leaf.dtype == torch.uint8:
            out.append(DTypeCastTransform(torch.uint8, torch.float32, in_keys=[key]))
            out.append(ObservationNorm(loc=0.0, scale=1 / 255, in_keys=[key]))
    return out


class ExplorationTaskClass(TaskClass):
    """Builds the environment from the task's config (``ExplorationEnv``'s keywords).

    Discrete actions only (``moves`` or ``directions``); the state is ``state()``, the action
    mask the ``directions`` format's, and the infos TorchRL's reading of the env's infos. Not
    rendered: TorchRL's loggers write BenchMARL's videos with torchvision, whose pinned wheel
    does not import on a CPU machine, and training needs no frames (``render()`` has them).
    """

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        """The ``batched`` backend (the default): one
        :class:`~benchmark.envs.batched_torchrl.BatchedTorchRLEnv` of ``num_envs`` slots, which
        BenchMARL then uses as it is (its batch size is not empty); ``pettingzoo``: one wrapped
        ParallelEnv, which BenchMARL copies ``num_envs`` times into a Serial/ParallelEnv. Both
        play v1's default reward unless the config names one."""
        config = copy.deepcopy(self.config)
        backend = config.pop("backend", "batched")
        if backend not in BACKENDS:
            raise ValueError(f"task config 'backend' is {backend!r}, not one of {BACKENDS}")
        if backend == "batched":
            from benchmark.envs.batched_torchrl import make_env

            if not {"reward", "w_new", "w_dist"} & set(config):
                config["reward"] = "explore"  # what mre_exploration_v1.parallel_env defaults to
            return lambda: make_env(num_envs, device, seed, **config)
        return lambda: PettingZooWrapper(
            parallel_env(**config),
            categorical_actions=True,
            return_state=True,
            seed=seed,
            device=device,
        )

    def supports_continuous_actions(self) -> bool:
        return False

    def supports_discrete_actions(self) -> bool:
        return True

    def get_env_transforms(self, env: EnvBase) -> list[Transform]:
        """:func:`model_transforms`, which BenchMARL applies before reading the specs."""
        return model_transforms(env, self.config.get("observation_format", "dict"))

    def max_steps(self, env: EnvBase) -> int:
        return int(env.max_cycles)  # PettingZooWrapper passes attributes through to the env

    def has_render(self, env: EnvBase) -> bool:
        return False

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return dict(env.group_map)

    def observation_spec(self, env: EnvBase) -> Composite:
        return _only(env, "observation")

    def info_spec(self, env: EnvBase) -> Composite | None:
        return _only(env, "info")

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite({"state": env.full_observation_spec_unbatched["state"].clone()})

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        spec = _only(env, "action_mask")
        return None if spec.is_empty() else spec

    @staticmethod
    def env_name() -> str:
        return ENV_NAME


class ExplorationTask(Task):
    """BenchMARL's enum of this environment's tasks: one, the environment as configured."""

    EXPLORATION = None

    @staticmethod
    def associated_class() -> type[TaskClass]:
        return ExplorationTaskClass
