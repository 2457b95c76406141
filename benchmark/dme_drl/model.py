"""DME-DRL's networks, scaled from the original's 100x100 maps to any map size.

Actor: each of the last ``HISTORY`` frames through a conv stack, an LSTM over the frames (zero
initial state on every forward pass; the original drew it at random each time), then a linear
layer over the LSTM's last output and the extra features, giving 8 direction logits.

Original conv stack on 100x100: Conv2d(1, 16, 8, stride 4), ReLU, Conv2d(16, 32, 4, stride 2),
ReLU (feature maps 24x24, then 11x11). Here both kernels and strides are halved where that stays
meaningful: Conv2d(3, 16, 4, stride 2), ReLU, Conv2d(16, 32, 3, stride 2), ReLU, which on 20x20
gives 9x9 then 4x4 maps, each final cell seeing 10x10 cells (half the map; the original's saw
36x36, a third). Larger maps' final feature maps are averaged down to that 4x4 grid
(``POOLED``), so one network takes any map size: on 40x40 each pooled cell averages about 2x2
conv cells, on 200x200 about 12x12. The LSTM's hidden size is a parameter (original 256).

Critic (one per robot, training only): every robot's latest frame as input planes, the same conv
shape, then an MLP over the conv features, every robot's extras and every robot's one-hot action.
The issue asked for every robot's whole stack; a robot's map only grows, so its latest frame
holds everything its earlier ones did but its past positions, and the stack would make the
first layer six times wider, which is most of an update's time on a CPU.
"""

from __future__ import annotations

import torch
from torch import nn

from benchmark.dme_drl.features import PLANES, SELF, DecisionInputs
from benchmark.dme_drl.sectors import N_DIRECTIONS

POOLED = (4, 4)
"""Every map's conv features are averaged down to this grid: the 20x20 maps' own size there, so
pooling changes nothing on them, and larger maps need no larger network."""

CONV_FEATURES = 32 * POOLED[0] * POOLED[1]


class Pool(nn.AdaptiveAvgPool2d):
    """The average pooling to :data:`POOLED`, skipped where the features have that size already
    (20x20 maps): there each output cell averages one input cell, so the pooling is the identity
    bit for bit, and skipping it saves its forward and backward passes (a tenth of an update's
    time on a CPU). No weights: the networks' state dicts are unchanged."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if tuple(x.shape[-2:]) == POOLED:
            return x
        return super().forward(x)


def conv_stack(in_planes: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(in_planes, 16, 4, stride=2),
        nn.ReLU(),
        nn.Conv2d(16, 32, 3, stride=2),
        nn.ReLU(),
        Pool(POOLED),
        nn.Flatten(),
    )


def to_planes(frames: torch.Tensor) -> torch.Tensor:
    """float32[..., PLANES, H, W] from int8 frame codes [..., H, W]."""
    free = (frames == 0) | (frames == SELF)
    return torch.stack([free, frames == 1, frames == SELF], dim=-3).float()


def masked(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    return logits.masked_fill(~mask, -1e9)


def decision_logits(actor: Actor, inputs: DecisionInputs, device: str | torch.device = "cpu"
                    ) -> torch.Tensor:  # fmt: skip
    """The actor's masked logits [1, 8] for one decision (a batch of one, on ``device``)."""
    frames = torch.from_numpy(inputs.frames).unsqueeze(0).to(device)
    extras = torch.from_numpy(inputs.extras).unsqueeze(0).to(device)
    return masked(actor(frames, extras), torch.from_numpy(inputs.mask).unsqueeze(0).to(device))


class Actor(nn.Module):
    def __init__(self, n_extras: int, hidden: int) -> None:
        super().__init__()
        self.conv = conv_stack(PLANES)
        self.lstm = nn.LSTM(CONV_FEATURES, hidden, batch_first=True)
        self.head = nn.Linear(hidden + n_extras, N_DIRECTIONS)

    def forward(self, frames: torch.Tensor, extras: torch.Tensor) -> torch.Tensor:
        """Direction logits [B, 8] from frames int8[B, HISTORY, H, W] and extras [B, E]."""
        b, t, h, w = frames.shape
        x = self.conv(to_planes(frames.reshape(b * t, h, w))).reshape(b, t, -1)
        out, _ = self.lstm(x)  # no state given: zeros, the same on every call
        return self.head(torch.cat([out[:, -1], extras], dim=1))


class Critic(nn.Module):
    def __init__(self, n_robots: int, n_extras: int, hidden: int) -> None:
        super().__init__()
        self.conv = conv_stack(n_robots * PLANES)
        inputs = CONV_FEATURES + n_robots * (n_extras + N_DIRECTIONS)
        self.mlp = nn.Sequential(
            nn.Linear(inputs, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
            nn.Linear(hidden, 1),
        )  # fmt: skip

    def forward(
        self, planes: torch.Tensor, extras: torch.Tensor, actions: torch.Tensor
    ) -> torch.Tensor:
        """Q [B] from every robot's latest frame as planes [B, N * PLANES, H, W] (see
        :func:`critic_planes`), extras [B, N, E] and one-hot actions [B, N, 8]."""
        x = self.conv(planes)
        b = x.shape[0]
        return self.mlp(torch.cat([x, extras.reshape(b, -1), actions.reshape(b, -1)], 1))[:, 0]


def critic_planes(frames: torch.Tensor) -> torch.Tensor:
    """The critic's input from every robot's stack int8[B, N, HISTORY, H, W]."""
    b, n, _, h, w = frames.shape
    return to_planes(frames[:, :, -1]).reshape(b, n * PLANES, h, w)


def initialise(module: nn.Module, generator: torch.Generator) -> None:
    """Fresh weights drawn from ``generator`` instead of PyTorch's global one, with the bounds
    of PyTorch's default schemes: +-1/sqrt(fan_in) for conv and linear layers, +-1/sqrt(hidden)
    for LSTMs."""
    with torch.no_grad():
        for layer in module.modules():
            if isinstance(layer, nn.Conv2d | nn.Linear):
                bound = float(layer.weight[0].numel()) ** -0.5
                params = [p for p in (layer.weight, layer.bias) if p is not None]
            elif isinstance(layer, nn.LSTM):
                bound = float(layer.hidden_size) ** -0.5
                params = list(layer.parameters())
            else:
                continue
            for p in params:
                p.uniform_(-bound, bound, generator=generator)
