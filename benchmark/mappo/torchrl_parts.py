"""The TorchRL side of MAPPO: the environment wrapped by TorchRL's ``PettingZooWrapper`` (its
faster step: ``benchmark.mappo.wrapper``), the shared actor as a ``ProbabilisticActor`` over a
``MaskedCategorical`` (the env's action mask honoured), the critic as TorchRL's
``MultiAgentMLP`` (centralised for MAPPO, per robot for IPPO), and ``ClipPPOLoss`` with GAE.
Imported only for training: it needs the ``marl`` extra.

Keys: the wrapper groups ``robot_0 .. robot_2`` into the group ``robot``; its flat observation
is ``("robot", "observation", "observation")`` (the env's ``{"observation", "action_mask"}``
dict with the mask moved to ``("robot", "action_mask")``).
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import MaskedCategorical, MultiAgentMLP, ProbabilisticActor
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from benchmark.mappo.config import MappoConfig
from benchmark.mappo.model import Actor, open_mask
from benchmark.mappo.wrapper import FastPettingZooWrapper

GROUP = "robot"
OBSERVATION = (GROUP, "observation", "observation")
MASK = (GROUP, "action_mask")
OPEN = (GROUP, "open_mask")
LOGITS = (GROUP, "logits")
ACTION = (GROUP, "action")
LOG_PROB = (GROUP, "action_log_prob")
VALUE = (GROUP, "state_value")
REWARD = (GROUP, "reward")


def make_env(config: MappoConfig, seed: int) -> FastPettingZooWrapper:
    """The training split's env in the config's formats and reward, its episode generator
    seeded with ``seed`` (every later reset draws from it: ``docs/env.md``, seeding)."""
    from benchmark.envs.exploration import ExplorationEnv

    env = ExplorationEnv(
        config.dataset, config.split, config.conditions, reward=config.reward,
        observation_format=config.observation_format, action_format=config.action_format,
    )  # fmt: skip
    return FastPettingZooWrapper(env, categorical_actions=True, seed=seed)


class _OpenMask(nn.Module):
    def forward(self, mask: torch.Tensor) -> torch.Tensor:
        return open_mask(mask)


class CriticNet(nn.Module):
    """Every robot's value from the scaled observations and masks: ``MultiAgentMLP`` with
    ``centralised`` (each robot's value reads every robot's input: MAPPO) or not (IPPO)."""

    scale: torch.Tensor

    def __init__(self, scale: torch.Tensor, n_robots: int, config: MappoConfig) -> None:
        super().__init__()
        self.register_buffer("scale", scale.clone())
        self.mlp = MultiAgentMLP(
            n_agent_inputs=len(scale) + open_mask(torch.zeros(1, 8)).shape[-1],
            n_agent_outputs=1, n_agents=n_robots, centralized=config.centralised_critic,
            share_params=config.critic_shared, depth=config.depth, num_cells=config.hidden,
            activation_class=nn.Tanh,
        )  # fmt: skip

    def forward(self, observation: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        x = torch.cat([observation * self.scale, mask.to(observation.dtype)], dim=-1)
        return self.mlp(x)


def make_policy(actor: Actor) -> ProbabilisticActor:
    """The actor as TorchRL samples it: logits, then a ``MaskedCategorical`` over the open
    sectors; its log-probability kept for the PPO ratio."""
    logits = TensorDictSequential(
        TensorDictModule(_OpenMask(), in_keys=[MASK], out_keys=[OPEN]),
        TensorDictModule(actor, in_keys=[OBSERVATION, MASK], out_keys=[LOGITS]),
    )
    return ProbabilisticActor(
        logits, in_keys={"logits": LOGITS, "mask": OPEN}, out_keys=[ACTION],
        distribution_class=MaskedCategorical, return_log_prob=True, log_prob_key=LOG_PROB,
    )  # fmt: skip


def make_critic(critic: CriticNet) -> TensorDictModule:
    return TensorDictModule(critic, in_keys=[OBSERVATION, MASK], out_keys=[VALUE])


def make_loss(policy: ProbabilisticActor, critic: TensorDictModule, config: MappoConfig
              ) -> ClipPPOLoss:  # fmt: skip
    loss = ClipPPOLoss(
        actor_network=policy, critic_network=critic, clip_epsilon=config.clip_epsilon,
        entropy_coeff=config.entropy_coef, critic_coeff=config.critic_coef,
        normalize_advantage=True, loss_critic_type="smooth_l1",
    )  # fmt: skip
    loss.set_keys(
        reward=REWARD, action=ACTION, sample_log_prob=LOG_PROB, value=VALUE,
        done=(GROUP, "done"), terminated=(GROUP, "terminated"),
    )  # fmt: skip
    loss.make_value_estimator(ValueEstimators.GAE, gamma=config.gamma, lmbda=config.lmbda)
    return loss
