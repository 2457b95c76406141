"""Statistics of scores: pure functions over arrays of shape (maps, episodes per map).

Every interval is a stratified percentile bootstrap: each resample draws, within every map, as
many episodes as that map has, with replacement, so a map's weight never changes. Every resample
comes from the ``numpy.random.Generator`` passed in, so the same scores and seed always give the
same interval. Missing episodes are never averaged away: NaN in an input is an error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_BOOTSTRAP = 2000
"""Resamples per interval: the Monte Carlo error of a 95 % bound is then well under its width."""


@dataclass(frozen=True, slots=True)
class Estimate:
    mean: float
    low: float
    high: float
    """The (1 - alpha) percentile bootstrap interval of the mean."""


def _check(scores: np.ndarray, name: str = "scores") -> np.ndarray:
    a = np.asarray(scores, dtype=np.float64)
    if a.ndim != 2 or a.size == 0:
        raise ValueError(f"{name} must be a non-empty (maps, episodes) array, got shape {a.shape}")
    if np.isnan(a).any():
        raise ValueError(f"{name} holds NaN: a missing episode is never averaged away")
    return a


def bootstrap_means(
    scores: np.ndarray, rng: np.random.Generator, n_boot: int = N_BOOTSTRAP
) -> np.ndarray:
    """float[n_boot]: the mean of each stratified resample of ``scores`` (maps, episodes)."""
    a = _check(scores)
    n_maps, per_map = a.shape
    picks = rng.integers(0, per_map, size=(n_boot, n_maps, per_map))
    resampled = np.take_along_axis(a[None, :, :], picks, axis=2)
    return resampled.mean(axis=(1, 2))


def mean_ci(
    scores: np.ndarray, rng: np.random.Generator, alpha: float = 0.05, n_boot: int = N_BOOTSTRAP
) -> Estimate:
    """The mean over all episodes and its stratified bootstrap interval."""
    a = _check(scores)
    boots = bootstrap_means(a, rng, n_boot)
    low, high = np.quantile(boots, [alpha / 2, 1 - alpha / 2])
    return Estimate(float(a.mean()), float(low), float(high))


@dataclass(frozen=True, slots=True)
class Paired:
    """A method against a reference over identical episodes."""

    difference: Estimate
    """Mean of (method - reference) per episode, with its interval."""
    relative: float
    """Mean difference over the reference's mean."""
    won: float
    """Share of episodes where the method is strictly better."""
    tied: float
    """Share of episodes with equal scores."""

    @property
    def distinguishable(self) -> bool:
        """The interval of the difference excludes zero."""
        return self.difference.low > 0 or self.difference.high < 0


def paired(
    method: np.ndarray,
    reference: np.ndarray,
    rng: np.random.Generator,
    higher_is_better: bool,
    alpha: float = 0.05,
    n_boot: int = N_BOOTSTRAP,
) -> Paired:
    """Paired comparison: both arrays hold the same episodes in the same (maps, episodes) cells."""
    a, b = _check(method, "method"), _check(reference, "reference")
    if a.shape != b.shape:
        raise ValueError(f"paired scores need one shape, got {a.shape} and {b.shape}")
    d = a - b
    better = d > 0 if higher_is_better else d < 0
    ref_mean = float(b.mean())
    return Paired(
        difference=mean_ci(d, rng, alpha, n_boot),
        relative=float(d.mean() / ref_mean) if ref_mean else float("nan"),
        won=float(better.mean()),
        tied=float((d == 0).mean()),
    )


def rank_groups(
    names: list[str],
    scores: dict[str, np.ndarray],
    rng: np.random.Generator,
    higher_is_better: bool,
    alpha: float = 0.05,
) -> list[tuple[int, str, bool]]:
    """Rank methods by mean; (rank, name, tied_with_previous) per method, best first.

    A method shares the rank of the method above it when their paired difference cannot be told
    from zero at level ``alpha``: "tied" means not distinguishable, not equal.
    """
    order = sorted(names, key=lambda n: float(np.mean(scores[n])), reverse=higher_is_better)
    ranked: list[tuple[int, str, bool]] = []
    for i, name in enumerate(order):
        if i == 0:
            ranked.append((1, name, False))
            continue
        above = order[i - 1]
        tied = not paired(scores[name], scores[above], rng, higher_is_better, alpha).distinguishable
        ranked.append((ranked[-1][0] if tied else i + 1, name, tied))
    return ranked
