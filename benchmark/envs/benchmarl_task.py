"""``mre_exploration_v1`` as a BenchMARL task, added the way BenchMARL documents for a new task:
a :class:`~benchmarl.environments.TaskClass` that builds the environment (through TorchRL's
``PettingZooWrapper``) and says where its observations, state, masks and infos are, and a
:class:`~benchmarl.environments.Task` enum naming it.

    from benchmark.envs.benchmarl_task import ExplorationTask
    task = ExplorationTask.EXPLORATION.get_task(config={"observation_format": "flat"})

The config is :class:`~benchmark.envs.exploration.ExplorationEnv`'s keywords (``dataset`` an id).
This module needs the ``marl`` extra (BenchMARL, TorchRL); nothing else in the package imports
it, so the environment itself never needs them. ``docs/env.md`` ("Recipes") trains MAPPO on it.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

from benchmarl.environments import Task, TaskClass
from torchrl.data import Composite
from torchrl.envs import EnvBase, PettingZooWrapper

from benchmark.envs.mre_exploration_v1 import parallel_env

ENV_NAME = "mre_exploration"
"""The environment's name to BenchMARL (its folder of task configs, were there one)."""


def _only(env: EnvBase, key: str) -> Composite:
    """The observation spec with only ``key`` left in each group (the state dropped)."""
    spec = env.observation_spec.clone()
    for group in env.group_map:
        for name in list(spec[group].keys()):
            if name != key:
                del spec[group][name]
        if spec[group].is_empty():
            del spec[group]
    if "state" in spec:
        del spec["state"]
    return spec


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
        config = copy.deepcopy(self.config)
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
        return Composite({"state": env.observation_spec["state"].clone()})

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec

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
