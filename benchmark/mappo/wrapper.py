"""TorchRL's ``PettingZooWrapper`` with a faster step for this environment. Needs the ``marl``
extra.

The library's wrapper is general (any grouping, AEC or parallel, agents that leave): per step it
deep-copies the observations and infos, encodes each agent's observation through its spec, and
updates the action spec's mask, about 5 ms a team step on this machine, where the environment
itself takes under 1 ms. Here there is one group (``robot``), every agent stays to the end and
the observation is ``{"observation", "action_mask"}`` (``flat`` or ``image`` with
``directions``), so :class:`FastPettingZooWrapper` fills the same tensordict from stacked
arrays. It is built and seeded by the library's own constructor (the specs, the grouping, the
first reset), and ``tests/test_mappo_training.py`` checks that its reset and step outputs equal
the library's, key by key, on real episodes. One thing it leaves out: the action spec's mask is
not updated each step (only ``rand_action`` reads it; the policy reads ``action_mask``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs.libs.pettingzoo import PettingZooWrapper

GROUP = "robot"


class FastPettingZooWrapper(PettingZooWrapper):
    """``PettingZooWrapper`` whose ``_reset`` and ``_step`` fill one group's tensors at once."""

    def _make_specs(self, env: Any) -> None:
        super()._make_specs(env)
        if list(self.group_map) != [GROUP] or not self.parallel or self.use_mask:
            raise ValueError(f"{type(self).__name__} takes one parallel group {GROUP!r}")
        self._agents_order = list(self.group_map[GROUP])

    def _fill(self, out: TensorDictBase, observations: dict, infos: dict, acting: bool) -> None:
        agents = self._agents_order
        group = out.get(GROUP)
        obs = np.stack([observations[a]["observation"] for a in agents])
        group.set(("observation", "observation"), torch.from_numpy(obs))
        if acting:  # the library's rule: an agent that no longer acts has every action allowed
            masks = np.stack([observations[a]["action_mask"] for a in agents]).astype(bool)
            group.set("action_mask", torch.from_numpy(masks))
        else:
            group.get("action_mask").fill_(True)
        info = group.get("info")
        for key in info.keys():  # noqa: SIM118  (a TensorDict iterates its batch, not keys)
            values = np.array([infos[a][key] for a in agents], dtype=np.float32)
            info.set(key, torch.from_numpy(values))

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        observations, infos = self._env.reset(**kwargs)
        out = self.cached_reset_output_zero.clone()
        self._fill(out, observations, infos, acting=bool(self._env.agents))
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        agents = self._agents_order
        actions = tensordict.get((GROUP, "action")).numpy()
        step = self._env.step({a: actions[i] for i, a in enumerate(agents)})
        observations, rewards, terminations, truncations, infos = step
        out = self.cached_step_output_zero.clone()
        self._fill(out, observations, infos, acting=bool(self._env.agents))
        group = out.get(GROUP)
        reward = np.array([[rewards[a]] for a in agents], dtype=np.float32)
        group.set("reward", torch.from_numpy(reward))
        term = torch.tensor([[bool(terminations[a])] for a in agents])
        trunc = torch.tensor([[bool(truncations[a])] for a in agents])
        group.set("terminated", term)
        group.set("truncated", trunc)
        group.set("done", term | trunc)
        out.set("done", (term | trunc).any().reshape(1))
        out.set("terminated", term.any().reshape(1))
        out.set("truncated", trunc.any().reshape(1))
        return out
