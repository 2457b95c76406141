"""The paper's value normalisation (Yu et al. 2022, "ValueNorm"): the critic learns returns
standardised by running statistics, an exponential moving average of their mean and mean
square with a debiasing term, so that the value loss keeps one scale while returns move from
-300 (an untrained team that never finishes) towards 0 over training."""

from __future__ import annotations

import torch

BETA = 0.99999
"""The statistics' decay per update (the paper's code's value)."""
EPS = 1e-5


class ValueNorm:
    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled
        self.mean = torch.zeros((), dtype=torch.float64)
        self.mean_sq = torch.zeros((), dtype=torch.float64)
        self.debias = torch.zeros((), dtype=torch.float64)

    def update(self, values: torch.Tensor) -> None:
        if not self.enabled:
            return
        v = values.detach().double().cpu()
        self.mean = BETA * self.mean + (1 - BETA) * v.mean()
        self.mean_sq = BETA * self.mean_sq + (1 - BETA) * (v**2).mean()
        self.debias = BETA * self.debias + (1 - BETA)

    def _stats(self) -> tuple[float, float]:
        debias = max(float(self.debias), EPS)
        mean = float(self.mean) / debias
        var = max(float(self.mean_sq) / debias - mean**2, 1e-2)
        return mean, var**0.5

    def normalise(self, values: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return values
        mean, std = self._stats()
        return (values - mean) / std

    def denormalise(self, values: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return values
        mean, std = self._stats()
        return values * std + mean

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"mean": self.mean, "mean_sq": self.mean_sq, "debias": self.debias}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.mean, self.mean_sq, self.debias = state["mean"], state["mean_sq"], state["debias"]
