"""MAPPO's actor: one MLP shared by every robot (parameter sharing), plain PyTorch, so the shipped
policy runs without TorchRL. It reads the robot's ``flat`` observation, each number scaled by the
bound of its observation space (the image planes are 0/1 already; positions reach 19, steps 300)
and the direction mask, and gives 8 direction logits. The critic, used only in training, is
TorchRL's ``MultiAgentMLP`` (``benchmark.mappo.torchrl_parts``)."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from benchmark.api.sectors import N_DIRECTIONS

LAST_GAIN = 0.01
"""The output layer starts small, so the untrained actor is near uniform over the open sectors
(the usual PPO initialisation)."""


def input_scale(shape: tuple[int, int], n_robots: int, t_max: int) -> torch.Tensor:
    """float32[L]: one over each flat number's largest magnitude (1 where the bound is 0 or 1),
    from the env's own observation space (training and the untrained control only: a shipped
    actor's scale is in its weights, and the policy process has no env)."""
    from benchmark.envs.arrays import flat_space

    space = flat_space(shape, n_robots, t_max)
    bound = np.maximum(np.maximum(np.abs(space.low), np.abs(space.high)), 1.0)
    return torch.from_numpy((1.0 / bound).astype(np.float32))


def open_mask(mask: torch.Tensor) -> torch.Tensor:
    """The mask as booleans, direction 0 allowed where none is: with every sector closed every
    direction stays (the env's rule), so the choice carries nothing to learn and a fixed one
    keeps the distribution defined."""
    mask = mask.bool()
    none = ~mask.any(dim=-1, keepdim=True)
    first = torch.zeros_like(mask)
    first[..., 0] = True
    return mask | (none & first)


class Actor(nn.Module):
    """Direction logits from a robot's flat observation and its mask (unmasked logits: the
    distribution or the argmax applies the mask)."""

    scale: torch.Tensor

    def __init__(self, scale: torch.Tensor, hidden: int, depth: int) -> None:
        super().__init__()
        self.register_buffer("scale", scale.clone())
        layers: list[nn.Module] = []
        width = len(scale) + N_DIRECTIONS
        for _ in range(depth):
            layers += [nn.Linear(width, hidden), nn.Tanh()]
            width = hidden
        last = nn.Linear(width, N_DIRECTIONS)
        with torch.no_grad():
            last.weight.mul_(LAST_GAIN)
            last.bias.zero_()
        self.net = nn.Sequential(*layers, last)

    def forward(self, observation: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        x = torch.cat([observation * self.scale, mask.to(observation.dtype)], dim=-1)
        return self.net(x)


def masked_logits(actor: Actor, observation: np.ndarray, mask: np.ndarray) -> torch.Tensor:
    """float32[8]: the actor's logits, -inf where the sector is closed (as ``open_mask``)."""
    with torch.no_grad():
        m = torch.from_numpy(np.asarray(mask))
        logits = actor(torch.from_numpy(observation)[None], m[None])[0]
        return logits.masked_fill(~open_mask(m), -torch.inf)


def best_direction(actor: Actor, observation: np.ndarray, mask: np.ndarray) -> int:
    """The actor's most likely allowed direction (the caller stays if no sector is open)."""
    return int(torch.argmax(masked_logits(actor, observation, mask)))


def sample_direction(
    actor: Actor, observation: np.ndarray, mask: np.ndarray, rng: np.random.Generator
) -> int:
    """A direction drawn from the actor's distribution over the open sectors, as in training
    (``MaskedCategorical``), with ``rng``."""
    probs = torch.softmax(masked_logits(actor, observation, mask).double(), dim=0).numpy()
    return int(rng.choice(N_DIRECTIONS, p=probs / probs.sum()))
