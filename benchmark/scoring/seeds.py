"""Statistics over several independent training runs: pure functions over arrays of shape
(runs, maps, episodes per map), every resample drawn from the generator passed in.

A learned method's result depends on its training seed as much as on the episodes it is tested
on (Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice"), so a method with
several runs is scored with both sources of variation in its interval. Every run plays the same
episodes (runs and episodes are crossed), and the two sources are estimated apart, each as its
count allows (docs/statistics.md):

- **episodes**: the stratified percentile bootstrap of the statistic over every run's scores on
  resampled episodes (the draw of :func:`benchmark.scoring.stats.bootstrap_means`, every run on
  the same draws), whose bounds lie ``e_low`` below and ``e_high`` above the point estimate;
- **runs**: the statistic of each run apart, whose sample variance over R runs, divided by R, is
  the run component's variance ``v_run``, with R - 1 degrees of freedom (a paired difference of
  two methods with several runs each adds both methods' components, each at its own t).

The interval adds the two in quadrature, each at its own quantile: from ``point - sqrt(t^2 *
v_run + e_low^2)`` to ``point + sqrt(t^2 * v_run + e_high^2)``, ``t`` Student's t quantile
with R - 1 degrees of freedom. Where runs dominate, this is the t interval over runs; where
they agree, it is the episode bootstrap's own interval; between, it is wider than either, and
errs on the side of covering: simulated with runs from a known distribution
(:mod:`benchmark.scoring.coverage`, docs/statistics.md), it held the true mean 94.7 to 97.5 %
of the time for R = 3 and 5, where the Welch-Satterthwaite alternative (one t quantile at the
estimated degrees of freedom of the sum) fell to 92.7 % with three runs that disagree. A
percentile bootstrap that also resamples the R runs (what this module did before) gives the run
component about ``1.96 * sqrt((R - 1) / R)`` standard errors where the t interval gives
``t(R - 1)``: for R = 3, 1.60 against 4.30; it held the true mean 78 % of the time there.

With one run, every function here gives exactly the numbers of its one-run counterpart in
:mod:`benchmark.scoring.stats` (same generator, same draws), and the scores flag that its
interval covers episodes only.

The interquartile mean (IQM) is rliable's: the mean of the middle 50 % of the pooled runs x
episodes scores, with ``floor(n / 4)`` scores cut from each end of the sorted ``n``
(``scipy.stats.trim_mean(x, 0.25)``); its run component is the spread of the runs' own IQMs.
rliable itself is not used: its stratified bootstrap draws runs within tasks and has no episode
level, and it would add nine packages to the install.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from benchmark.scoring.stats import (
    N_BOOTSTRAP,
    Estimate,
    Fresh,
    Paired,
    mean_ci,
    paired,
    percentile_interval,
    stratified_picks,
)
from benchmark.scoring.student_t import t_quantile


def _check(scores: np.ndarray, name: str = "scores") -> np.ndarray:
    a = np.asarray(scores, dtype=np.float64)
    if a.ndim != 3 or a.size == 0:
        raise ValueError(
            f"{name} must be a non-empty (runs, maps, episodes) array, got shape {a.shape}"
        )
    if np.isnan(a).any():
        raise ValueError(f"{name} holds NaN: a missing episode is never averaged away")
    return a


def iqm(values: np.ndarray, axis: int | None = None) -> np.ndarray | float:
    """The interquartile mean of every value (or along ``axis``): the mean of the sorted values
    left once ``floor(n / 4)`` are cut from each end."""
    a = np.asarray(values, dtype=np.float64)
    if axis is None:
        flat = np.sort(a, axis=None)
        cut = flat.size // 4
        return float(flat[cut : flat.size - cut].mean())
    ordered = np.sort(a, axis=axis)
    n = ordered.shape[axis]
    return np.take(ordered, np.arange(n // 4, n - n // 4), axis=axis).mean(axis=axis)


_CHUNK_VALUES = 1 << 22
"""Values gathered at once by the IQM's resamples: bounds its memory on large records."""


def run_component(per_run: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """(variance, degrees of freedom) of the mean of R independent runs' statistics: their
    sample variance over R, with R - 1 degrees of freedom; (0, inf) for one run."""
    x = np.asarray(per_run, dtype=np.float64)
    if x.size < 2:
        return 0.0, math.inf
    return float(x.var(ddof=1) / x.size), float(x.size - 1)


def combined(
    point: float,
    episode: Estimate,
    runs: Sequence[tuple[float, float]],
    alpha: float = 0.05,
) -> Estimate:
    """``point`` with the episodes' bootstrap interval ``episode`` (about the same point) and
    the run components ``runs`` ((variance, degrees of freedom) each) added in quadrature: each
    side's half-width ``sqrt(sum(t(df)^2 * v) + e^2)``, ``e`` the bootstrap's own half-width on
    that side. Without run variance, exactly ``episode``."""
    if not any(v > 0 for v, _ in runs):
        return Estimate(point, episode.low, episode.high)
    q = 1 - alpha / 2
    run_part = sum(t_quantile(q, df) ** 2 * v for v, df in runs if v > 0)
    below = math.sqrt(run_part + (point - episode.low) ** 2)
    above = math.sqrt(run_part + (episode.high - point) ** 2)
    return Estimate(point, point - below, point + above)


def runs_mean_ci(
    scores: np.ndarray, rng: np.random.Generator, alpha: float = 0.05, n_boot: int = N_BOOTSTRAP
) -> Estimate:
    """The mean over every run's episodes, with the episodes' bootstrap and the runs' t
    component combined (:func:`combined`); with one run, exactly
    :func:`benchmark.scoring.stats.mean_ci` of that run."""
    a = _check(scores)
    if a.shape[0] == 1:
        return mean_ci(a[0], rng, alpha, n_boot)
    point = float(a.mean())
    episode = mean_ci(a.mean(axis=0), rng, alpha, n_boot)
    return combined(point, Estimate(point, episode.low, episode.high),
                    [run_component(a.mean(axis=(1, 2)))], alpha)  # fmt: skip


def runs_iqm_ci(
    scores: np.ndarray, rng: np.random.Generator, alpha: float = 0.05, n_boot: int = N_BOOTSTRAP
) -> Estimate:
    """The IQM of the pooled runs x episodes scores: the episodes' bootstrap of the pooled IQM
    (every run on each resample's drawn episodes) and the runs' component from each run's own
    IQM, combined (:func:`combined`)."""
    a = _check(scores)
    n_runs, n_maps, per_map = a.shape
    picks = stratified_picks([per_map] * n_maps, rng, n_boot)
    flat = a.reshape(n_runs, -1)
    chunk = max(1, _CHUNK_VALUES // a.size)
    boots = np.empty(n_boot)
    for start in range(0, n_boot, chunk):
        stop = min(start + chunk, n_boot)
        drawn = flat[:, picks[start:stop]]  # runs x resamples x episodes
        boots[start:stop] = iqm(drawn.transpose(1, 0, 2).reshape(stop - start, -1), axis=1)
    point = float(iqm(a))
    per_run = [float(iqm(run)) for run in a] if n_runs > 1 else []
    return combined(point, percentile_interval(point, boots, alpha), [run_component(per_run)],
                    alpha)  # fmt: skip


def runs_paired(
    method: np.ndarray,
    reference: np.ndarray,
    rng: np.random.Generator,
    higher_is_better: bool,
    alpha: float = 0.05,
    n_boot: int = N_BOOTSTRAP,
) -> Paired:
    """Paired by episode: both arrays hold the same episodes in the same (maps, episodes) cells,
    each with its own runs. The episodes' component is the bootstrap of the per-episode
    difference of the two methods' run means (the pairing); each method with several runs adds
    its run component (Welch); with one run each, exactly
    :func:`benchmark.scoring.stats.paired`. With several, ``won`` and ``tied`` are shares of
    (method run, reference run, episode) triples."""
    a, b = _check(method, "method"), _check(reference, "reference")
    if a.shape[1:] != b.shape[1:]:
        raise ValueError(f"paired scores need the same episodes, got {a.shape} and {b.shape}")
    if a.shape[0] == b.shape[0] == 1:
        return paired(a[0], b[0], rng, higher_is_better, alpha, n_boot)
    point = float(a.mean() - b.mean())
    episode = mean_ci(a.mean(axis=0) - b.mean(axis=0), rng, alpha, n_boot)
    runs = [run_component(x.mean(axis=(1, 2))) for x in (a, b)]
    d = a[:, None] - b[None, :]  # every method run against every reference run, per episode
    better = d > 0 if higher_is_better else d < 0
    ref_mean = float(b.mean())
    return Paired(
        difference=combined(point, Estimate(point, episode.low, episode.high), runs, alpha),
        relative=point / ref_mean if ref_mean else float("nan"),
        won=float(better.mean()),
        tied=float((d == 0).mean()),
    )


def rank_runs(
    names: list[str],
    scores: dict[str, np.ndarray],
    fresh: Fresh,
    higher_is_better: bool,
    alpha: float = 0.05,
) -> list[tuple[int, str, bool]]:
    """:func:`benchmark.scoring.stats.rank_groups` over (runs, maps, episodes) arrays: a method
    shares the rank of the one above it when their run-aware paired difference cannot be told
    from zero. With one run each, exactly ``rank_groups``."""
    order = sorted(names, key=lambda n: float(np.mean(scores[n])), reverse=higher_is_better)
    ranked: list[tuple[int, str, bool]] = []
    for i, name in enumerate(order):
        if i == 0:
            ranked.append((1, name, False))
            continue
        above = order[i - 1]
        pair = runs_paired(scores[name], scores[above], fresh(), higher_is_better, alpha)
        tied = not pair.distinguishable
        ranked.append((ranked[-1][0] if tied else i + 1, name, tied))
    return ranked
