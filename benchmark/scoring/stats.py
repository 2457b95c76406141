"""Statistics of scores: pure functions over arrays of shape (maps, episodes per map).

Every interval is a stratified percentile bootstrap: each resample draws, within every map, as
many episodes as that map has, with replacement, so a map's weight never changes. Every resample
comes from the ``numpy.random.Generator`` passed in, so the same scores and seed always give the
same interval; the callers derive it from the episodes resampled (``benchmark.scoring.draws``).
The draw is one for equal and unequal maps (:func:`stratified_picks`), so a complete record's
(maps, episodes) array and the same episodes given map by map resample alike. Missing episodes
are never averaged away: NaN in an input is an error.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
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


def stratified_picks(
    sizes: Sequence[int], rng: np.random.Generator, n_boot: int = N_BOOTSTRAP
) -> np.ndarray:
    """int[n_boot, episodes]: each resample's draws, as indices into the strata's episodes laid
    end to end (stratum 0's first): within every stratum as many as it has, with replacement."""
    n = np.asarray(sizes, dtype=np.int64)
    if n.ndim != 1 or n.size == 0 or (n < 1).any():
        raise ValueError(f"strata need one or more episodes each, got sizes {list(n)}")
    first = np.repeat(np.cumsum(n) - n, n)
    # One bound for equal strata: the same draws as per-stratum bounds would be, four times faster.
    high = int(n[0]) if (n == n[0]).all() else np.repeat(n, n)
    return first + rng.integers(0, high, size=(n_boot, int(n.sum())))


def bootstrap_means(
    scores: np.ndarray, rng: np.random.Generator, n_boot: int = N_BOOTSTRAP
) -> np.ndarray:
    """float[n_boot]: the mean of each stratified resample of ``scores`` (maps, episodes)."""
    a = _check(scores)
    picks = stratified_picks([a.shape[1]] * a.shape[0], rng, n_boot)
    return a.ravel()[picks].mean(axis=1)


def percentile_interval(point: float, boots: np.ndarray, alpha: float = 0.05) -> Estimate:
    """``point`` with the (alpha / 2, 1 - alpha / 2) quantiles of its resampled values."""
    low, high = np.quantile(boots, [alpha / 2, 1 - alpha / 2])
    return Estimate(float(point), float(low), float(high))


def mean_ci(
    scores: np.ndarray, rng: np.random.Generator, alpha: float = 0.05, n_boot: int = N_BOOTSTRAP
) -> Estimate:
    """The mean over all episodes and its stratified bootstrap interval."""
    a = _check(scores)
    return percentile_interval(float(a.mean()), bootstrap_means(a, rng, n_boot), alpha)


def strata_mean_ci(
    by_map: Sequence[np.ndarray],
    rng: np.random.Generator,
    alpha: float = 0.05,
    n_boot: int = N_BOOTSTRAP,
) -> Estimate:
    """:func:`mean_ci` of maps of any sizes, one array of episodes per map (a partial record):
    the mean over all episodes, each map resampled within itself. With equal maps, exactly
    ``mean_ci`` of their (maps, episodes) array and the same generator."""
    flat = np.concatenate([np.asarray(m, dtype=np.float64).ravel() for m in by_map])
    if np.isnan(flat).any():
        raise ValueError("scores hold NaN: a missing episode is never averaged away")
    picks = stratified_picks([np.asarray(m).size for m in by_map], rng, n_boot)
    return percentile_interval(float(flat.mean()), flat[picks].mean(axis=1), alpha)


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


Fresh = Callable[[], np.random.Generator]
"""Gives a new generator, the same every call: each comparison of a ranking draws afresh, so a
pair's verdict does not depend on which comparisons came before it."""


def rank_groups(
    names: list[str],
    scores: dict[str, np.ndarray],
    fresh: Fresh,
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
        pair = paired(scores[name], scores[above], fresh(), higher_is_better, alpha)
        tied = not pair.distinguishable
        ranked.append((ranked[-1][0] if tied else i + 1, name, tied))
    return ranked
