"""MAPPO's networks, plain PyTorch, so that the shipped actor runs without any training code.

Both are the paper's MLP (Yu et al. 2022): the input normalised by a LayerNorm (its "feature
normalisation", here without a learned gain and bias, which the next layer absorbs), then
``layers`` of Linear, ReLU and LayerNorm, orthogonal weights; optionally a GRU after them
(rMAPPO). The actor, shared by every robot, gives 8 direction logits (the last layer's gain
0.01, so it starts near uniform over the open sectors); the critic one value. Every network
takes a sequence, ``[L, B, ...]`` with the recurrent state at its start and where episodes
start in it; the MLP ignores both, so one training code serves the two.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from benchmark.api.sectors import N_DIRECTIONS

LAST_GAIN = 0.01
"""The actor's output layer gain (the paper's ``gain``)."""
SECTOR_NUMBERS = 3
"""Numbers per direction at the input's end (:data:`benchmark.mappo.features.SECTOR_FEATURES`
is 3 x 8)."""


def _init(layer: nn.Linear, gain: float, generator: torch.Generator | None) -> nn.Linear:
    nn.init.orthogonal_(layer.weight, gain=gain, generator=generator)
    nn.init.zeros_(layer.bias)
    return layer


class Trunk(nn.Module):
    """LayerNorm, ``layers`` x (Linear, ReLU, LayerNorm), then a GRU if ``recurrent``."""

    def __init__(self, inputs: int, hidden: int, layers: int, recurrent: bool,
                 generator: torch.Generator | None = None) -> None:  # fmt: skip
        super().__init__()
        gain = nn.init.calculate_gain("relu")
        # The input's LayerNorm has no gain and bias of its own: the first Linear absorbs any
        # per-input affine map exactly, and that LayerNorm's backward cost 2/3 of the actor's
        # update (measured: 0.47 against 0.26 s for 14,400 inputs, one core).
        parts: list[nn.Module] = [nn.LayerNorm(inputs, elementwise_affine=False)]
        width = inputs
        for _ in range(layers):
            parts += [_init(nn.Linear(width, hidden), gain, generator), nn.ReLU(),
                      nn.LayerNorm(hidden)]  # fmt: skip
            width = hidden
        self.mlp = nn.Sequential(*parts)
        self.hidden = hidden
        self.gru: nn.GRUCell | None = None
        if recurrent:
            self.gru = nn.GRUCell(hidden, hidden)
            for weight in (self.gru.weight_ih, self.gru.weight_hh):
                nn.init.orthogonal_(weight, generator=generator)
            nn.init.zeros_(self.gru.bias_ih)
            nn.init.zeros_(self.gru.bias_hh)
            self.gru_norm = nn.LayerNorm(hidden)

    def forward(
        self, x: torch.Tensor, state: torch.Tensor, starts: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``x`` [L, B, inputs], ``state`` [B, hidden] before the first step, ``starts`` bool
        [L, B] (an episode starts there: the state is zeroed first). Returns [L, B, hidden] and
        the state after the last step."""
        out = self.mlp(x)
        if self.gru is None:
            return out, state
        steps = []
        for t in range(out.shape[0]):
            state = self.gru(out[t], state * (~starts[t]).to(state.dtype)[:, None])
            steps.append(state)
        return self.gru_norm(torch.stack(steps)), state


class Actor(nn.Module):
    """Direction logits (unmasked: the distribution or the argmax applies the mask).

    With ``sector_head`` each direction's logit also gets one linear function of that
    direction's own three sector numbers (open, closeness, taken last), the same function for
    all 8: a preference such as "nearer is better" or "keep going" is then learned once for
    every direction instead of eight times through the MLP. It starts at zero, so the untrained
    actor is as near uniform as without it."""

    def __init__(self, inputs: int, hidden: int, layers: int, recurrent: bool = False,
                 generator: torch.Generator | None = None,
                 sector_head: bool = False) -> None:  # fmt: skip
        super().__init__()
        self.inputs = inputs
        self.trunk = Trunk(inputs, hidden, layers, recurrent, generator)
        self.head = _init(nn.Linear(hidden, N_DIRECTIONS), LAST_GAIN, generator)
        self.sector: nn.Linear | None = None
        if sector_head:
            self.sector = nn.Linear(SECTOR_NUMBERS, 1)
            nn.init.zeros_(self.sector.weight)
            nn.init.zeros_(self.sector.bias)

    def forward(
        self, x: torch.Tensor, state: torch.Tensor, starts: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        out, state = self.trunk(x, state, starts)
        logits = self.head(out)
        if self.sector is not None:
            # The input ends with 3 x 8 numbers: masks, closenesses, last direction.
            numbers = x[..., -SECTOR_NUMBERS * N_DIRECTIONS :]
            per_direction = numbers.unflatten(-1, (SECTOR_NUMBERS, N_DIRECTIONS)).transpose(-1, -2)
            logits = logits + self.sector(per_direction)[..., 0]
        return logits, state


class Critic(nn.Module):
    """One value per robot, in the value normaliser's units."""

    def __init__(self, inputs: int, hidden: int, layers: int, recurrent: bool = False,
                 generator: torch.Generator | None = None) -> None:  # fmt: skip
        super().__init__()
        self.trunk = Trunk(inputs, hidden, layers, recurrent, generator)
        self.head = _init(nn.Linear(hidden, 1), 1.0, generator)

    def forward(
        self, x: torch.Tensor, state: torch.Tensor, starts: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        out, state = self.trunk(x, state, starts)
        return self.head(out)[..., 0], state


def open_mask(mask: torch.Tensor) -> torch.Tensor:
    """The mask as booleans, direction 0 allowed where none is: with every sector closed every
    direction stays (the env's rule), so the choice carries nothing to learn and a fixed one
    keeps the distribution defined."""
    mask = mask.bool()
    none = ~mask.any(dim=-1, keepdim=True)
    first = torch.zeros_like(mask)
    first[..., 0] = True
    return mask | (none & first)


def open_probabilities(logits: torch.Tensor, mask: torch.Tensor) -> np.ndarray:
    """float64[..., 8]: the actor's distribution over the open sectors (0 where closed)."""
    return torch.softmax(masked_logits(logits, mask).double(), dim=-1).numpy()


def draw(probabilities: np.ndarray, rng: np.random.Generator) -> int:
    """A direction drawn from one robot's ``probabilities`` with its generator: what the
    shipped policy and the validation that chose it both draw."""
    return int(rng.choice(len(probabilities), p=probabilities / probabilities.sum()))


def masked_logits(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Logits with closed sectors at a large negative value (finite, so that the entropy's
    ``p log p`` is 0 there, not NaN)."""
    return logits.masked_fill(~open_mask(mask), -1e9)
