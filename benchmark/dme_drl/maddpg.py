"""MADDPG (Lowe et al. 2017) over DME-DRL's directions: one actor and one centralised critic
per robot, Gumbel-softmax actions, soft target updates.

Decisions are asynchronous (a robot decides only when its target needs replacing), so the
critic of robot i scores the team's current directions at each decision event, and actor i is
improved only on the events where robot i decided. At the next event, a robot that decides there
is given its target actor's direction; one that holds keeps its direction.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from benchmark.dme_drl.config import TrainingConfig
from benchmark.dme_drl.features import DecisionInputs
from benchmark.dme_drl.model import (
    Actor,
    Critic,
    critic_planes,
    decision_logits,
    initialise,
    masked,
)
from benchmark.dme_drl.sectors import N_DIRECTIONS


def gumbel_softmax(logits: torch.Tensor, temperature: float, generator: torch.Generator
                   ) -> torch.Tensor:  # fmt: skip
    """A one-hot sample with the gradient of its relaxation (straight-through); the noise comes
    from ``generator``, not the global one."""
    u = torch.rand(logits.shape, generator=generator).to(logits.device)
    gumbel = -torch.log((-torch.log(u.clamp_min(1e-10))).clamp_min(1e-10))
    soft = F.softmax((logits + gumbel) / temperature, dim=-1)
    hard = F.one_hot(soft.argmax(-1), logits.shape[-1]).to(soft.dtype)
    return hard + soft - soft.detach()


def one_hot(actions: torch.Tensor) -> torch.Tensor:
    """[..., 8] one-hot of direction indices; all zeros for -1 (no direction)."""
    return F.one_hot(actions.clamp_min(0), N_DIRECTIONS).float() * (actions >= 0).unsqueeze(-1)


_STATE = ("actors", "critics", "target_actors", "target_critics", "actor_optims", "critic_optims")
"""What a checkpoint holds of the agent."""


@dataclass
class Losses:
    actor: float
    critic: float


class MADDPG:
    def __init__(
        self,
        config: TrainingConfig,
        n_robots: int,
        n_extras: int,
        generator: torch.Generator,
        device: str = "cpu",
    ) -> None:
        self.config, self.n, self.device = config, n_robots, torch.device(device)
        self.actors: list[Actor] = []
        self.critics: list[Critic] = []
        for _ in range(n_robots):
            actor = Actor(n_extras, config.lstm_hidden)
            critic = Critic(n_robots, n_extras, config.critic_hidden)
            initialise(actor, generator)
            initialise(critic, generator)
            self.actors.append(actor.to(self.device))
            self.critics.append(critic.to(self.device))
        self.target_actors = [copy.deepcopy(a) for a in self.actors]
        self.target_critics = [copy.deepcopy(c) for c in self.critics]
        self.actor_optims = [torch.optim.Adam(a.parameters(), config.actor_lr) for a in self.actors]
        self.critic_optims = [
            torch.optim.Adam(c.parameters(), config.critic_lr) for c in self.critics
        ]

    # ------------------------------------------------------------------------------ acting

    def explore(self, robot: int, inputs: DecisionInputs, generator: torch.Generator) -> int:
        """A direction sampled from the actor's Gumbel-softmax over the allowed directions."""
        with torch.no_grad():
            logits = decision_logits(self.actors[robot], inputs, self.device)
            noisy = gumbel_softmax(logits, 1.0, generator)
        return int(noisy.argmax(-1).item())

    # ------------------------------------------------------------------------------ learning

    def update(self, batch: dict[str, np.ndarray], generator: torch.Generator) -> Losses:
        c = self.config
        t = {k: torch.from_numpy(v).to(self.device) for k, v in batch.items()}
        actions = one_hot(t["action"])
        now, after = critic_planes(t["frames"]), critic_planes(t["next_frames"])
        with torch.no_grad():
            next_actions = actions.clone()
            for j, target in enumerate(self.target_actors):
                chosen = masked(target(t["next_frames"][:, j], t["next_extras"][:, j]),
                                t["next_mask"][:, j]).argmax(-1)  # fmt: skip
                fresh = F.one_hot(chosen, N_DIRECTIONS).float()
                decides = t["next_decided"][:, j].unsqueeze(-1)
                next_actions[:, j] = torch.where(decides, fresh, actions[:, j])
        critic_losses, actor_losses = [], []
        for i in range(self.n):
            with torch.no_grad():
                future = self.target_critics[i](after, t["next_extras"], next_actions)
                y = t["reward"][:, i] + c.gamma * (~t["done"]).float() * future
            q = self.critics[i](now, t["extras"], actions)
            critic_loss = F.mse_loss(q, y)
            self._step(self.critic_optims[i], self.critics[i], critic_loss)
            critic_losses.append(critic_loss.item())

            decided = t["decided"][:, i]
            if decided.sum() < 2:
                continue
            logits = self.actors[i](t["frames"][decided, i], t["extras"][decided, i])
            sample = gumbel_softmax(masked(logits, t["mask"][decided, i]),
                                    c.gumbel_temperature, generator)  # fmt: skip
            joint = actions[decided].clone()
            joint[:, i] = sample
            value = self.critics[i](now[decided], t["extras"][decided], joint)
            actor_loss = -value.mean() + c.logit_penalty * (logits**2).mean()
            self._step(self.actor_optims[i], self.actors[i], actor_loss)
            actor_losses.append(actor_loss.item())
        nets: list[nn.Module] = [*self.actors, *self.critics]
        shadows: list[nn.Module] = [*self.target_actors, *self.target_critics]
        for net, shadow in zip(nets, shadows, strict=True):
            soft_update(shadow, net, c.tau)
        return Losses(
            float(np.mean(actor_losses)) if actor_losses else float("nan"),
            float(np.mean(critic_losses)),
        )

    def _step(self, optim: torch.optim.Optimizer, net: nn.Module, loss: torch.Tensor) -> None:
        optim.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(net.parameters(), self.config.grad_clip)
        optim.step()

    # ------------------------------------------------------------------------------ state

    def state_dict(self) -> dict[str, list[dict]]:
        return {name: [m.state_dict() for m in getattr(self, name)] for name in _STATE}

    def load_state_dict(self, state: dict[str, list[dict]]) -> None:
        for name, states in state.items():
            for module, s in zip(getattr(self, name), states, strict=True):
                module.load_state_dict(s)


def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    with torch.no_grad():
        for t, s in zip(target.parameters(), source.parameters(), strict=True):
            t.mul_(1.0 - tau).add_(s, alpha=tau)
