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


TIE = 1e-4
"""Relative gap between a row's two best logits below which the target actors' directions are
taken from the whole batch's forward pass (:meth:`MADDPG._next_actions`). Two batch sizes' logits
differ by a few float32 roundings (about 1e-7 of the largest), three orders below this."""


def near_tie(logits: torch.Tensor) -> bool:
    """Whether any row's two best (masked) logits are within :data:`TIE` of each other."""
    if logits.shape[-1] < 2:
        return False
    top = logits.topk(2, dim=-1).values
    scale = top[:, 0].abs().clamp_min(1.0)
    return bool(((top[:, 0] - top[:, 1]) < TIE * scale).any())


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
        # foreach: one call per step for all of a network's tensors (PyTorch's default on a
        # GPU; on the CPU the same arithmetic, tensor by tensor, without the per-tensor calls).
        self.actor_optims = [
            torch.optim.Adam(a.parameters(), config.actor_lr, foreach=True) for a in self.actors
        ]
        self.critic_optims = [
            torch.optim.Adam(c.parameters(), config.critic_lr, foreach=True) for c in self.critics
        ]

    # ------------------------------------------------------------------------------ acting

    def explore(self, robot: int, inputs: DecisionInputs, generator: torch.Generator) -> int:
        """A direction sampled from the actor's Gumbel-softmax over the allowed directions."""
        with torch.no_grad():
            logits = decision_logits(self.actors[robot], inputs, self.device)
            noisy = gumbel_softmax(logits, 1.0, generator)
        return int(noisy.argmax(-1).item())

    def explore_batch(self, robot: int, frames: np.ndarray, extras: np.ndarray, mask: np.ndarray,
                      generator: torch.Generator) -> np.ndarray:  # fmt: skip
        """:meth:`explore` for B decisions of robot ``robot`` at once (frames int8[B, HISTORY,
        H, W], extras [B, E], mask bool[B, 8]): int64[B] directions. A batch of one is
        :meth:`explore` exactly (the same tensors, the same draw of noise)."""
        with torch.no_grad():
            logits = masked(
                self.actors[robot](self._tensor(frames), self._tensor(extras)),
                self._tensor(mask),
            )
            noisy = gumbel_softmax(logits, 1.0, generator)
        return noisy.argmax(-1).cpu().numpy()

    def _tensor(self, array: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(array).to(self.device)

    # ------------------------------------------------------------------------------ learning

    def update(self, batch: dict[str, np.ndarray], generator: torch.Generator) -> Losses:
        c = self.config
        t = {k: self._tensor(v) for k, v in batch.items()}
        actions = one_hot(t["action"])
        now, after = critic_planes(t["frames"]), critic_planes(t["next_frames"])
        next_actions = self._next_actions(t, actions)
        critic_losses, actor_losses = [], []
        for i in range(self.n):
            with torch.no_grad():
                future = self.target_critics[i](after, t["next_extras"], next_actions)
                y = t["reward"][:, i] + c.gamma * (~t["done"]).float() * future
            q = self.critics[i](now, t["extras"], actions)
            critic_loss = F.mse_loss(q, y)
            self._step(self.critic_optims[i], self.critics[i], critic_loss)
            critic_losses.append(critic_loss.item())
            actor_loss = self._improve_actor(i, t, now, actions, generator)
            if actor_loss is not None:
                actor_losses.append(actor_loss)
        nets: list[nn.Module] = [*self.actors, *self.critics]
        shadows: list[nn.Module] = [*self.target_actors, *self.target_critics]
        for net, shadow in zip(nets, shadows, strict=True):
            soft_update(shadow, net, c.tau)
        return Losses(
            float(np.mean(actor_losses)) if actor_losses else float("nan"),
            float(np.mean(critic_losses)),
        )

    def _next_actions(self, t: dict[str, torch.Tensor], actions: torch.Tensor) -> torch.Tensor:
        """Every robot's direction at the next event: its target actor's best allowed one where
        it decides there, else the one it holds. The target actor plays only the rows where its
        robot decides (its best direction elsewhere is never used); a row whose two best
        logits are within :data:`TIE` of each other is decided by the whole batch's forward
        pass instead, as it always was (another batch size may round otherwise), so the
        directions are the whole batch's."""
        next_actions = actions.clone()
        with torch.no_grad():
            for j, target in enumerate(self.target_actors):
                rows = t["next_decided"][:, j].nonzero()[:, 0]
                if len(rows) == 0:
                    continue
                frames, extras, mask = (t[k][:, j] for k in ("next_frames", "next_extras",
                                                             "next_mask"))  # fmt: skip
                logits = masked(target(frames[rows], extras[rows]), mask[rows])
                if near_tie(logits):
                    logits = masked(target(frames, extras), mask)[rows]
                next_actions[rows, j] = F.one_hot(logits.argmax(-1), N_DIRECTIONS).float()
        return next_actions

    def _improve_actor(
        self, i: int, t: dict[str, torch.Tensor], now: torch.Tensor, actions: torch.Tensor,
        generator: torch.Generator,
    ) -> float | None:  # fmt: skip
        """One step of actor ``i`` on the events where robot ``i`` decided (None with fewer than
        two). The critic's weights take no gradient here: only the actor's are stepped, and the
        critic's gradients were cleared before its next step anyway, so the actor's step is what
        it was, bit for bit, without the critic's backward pass through its weights."""
        c = self.config
        decided = t["decided"][:, i]
        if decided.sum() < 2:
            return None
        logits = self.actors[i](t["frames"][decided, i], t["extras"][decided, i])
        sample = gumbel_softmax(masked(logits, t["mask"][decided, i]),
                                c.gumbel_temperature, generator)  # fmt: skip
        joint = actions[decided].clone()
        joint[:, i] = sample
        critic = self.critics[i]
        critic.requires_grad_(False)
        try:
            value = critic(now[decided], t["extras"][decided], joint)
            actor_loss = -value.mean() + c.logit_penalty * (logits**2).mean()
            self._step(self.actor_optims[i], self.actors[i], actor_loss)
        finally:
            critic.requires_grad_(True)
        return actor_loss.item()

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
