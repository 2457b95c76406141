"""How often an interval over a few training runs covers the true mean: a simulation with
runs drawn from a known distribution.

``python -m benchmark.scoring.coverage`` prints, for R = 3 and 5 runs and three mixes of the
two sources of variation, the share of simulated methods whose 95 % interval holds the true
mean, for the interval ``score`` uses (:func:`benchmark.scoring.seeds.runs_mean_ci`) and for the
two-way percentile bootstrap it replaced (:func:`pigeonhole_ci`, kept here as the comparison),
and for the Welch-Satterthwaite combination it was chosen over (:func:`satterthwaite_ci`).
docs/statistics.md gives the figures.

The model, per simulated method: ``score[r, m, e] = mu_m + run_r + episode[m, e] + noise[r, m,
e]``, with fixed map means ``mu_m`` (the benchmark's test maps are a fixed set), a training run's
effect ``run_r ~ N(0, run_sd)`` (drawn anew for every method: the training seeds), episodes
``episode[m, e]`` from a skewed gamma distribution of standard deviation ``episode_sd``, centred
(the episodes drawn on each map), and a run-by-episode interaction ``noise ~ N(0, noise_sd)``.
The true mean is the mean of ``mu_m``: what the method's mean steps would be over infinitely
many training runs and episodes of these maps.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from benchmark.scoring.seeds import run_component, runs_mean_ci
from benchmark.scoring.stats import (
    N_BOOTSTRAP,
    Estimate,
    mean_ci,
    percentile_interval,
    stratified_picks,
)
from benchmark.scoring.student_t import t_quantile

Interval = Callable[[np.ndarray, np.random.Generator], Estimate]
"""An interval of the mean of (runs, maps, episodes) scores, from a generator."""
SEED = 20261224


@dataclass(frozen=True)
class Setting:
    """One known distribution of a method's scores (steps-like numbers)."""

    name: str
    run_sd: float
    """Standard deviation of a training run's effect on every episode."""
    episode_sd: float
    """Standard deviation of an episode's score about its map's mean."""
    noise_sd: float = 5.0
    """Standard deviation of the run-by-episode interaction."""
    maps: int = 10
    episodes: int = 12
    """Episodes per map, as usar-v1's 120 test episodes per condition."""


SETTINGS = (
    Setting("runs dominate", run_sd=6.0, episode_sd=10.0),
    Setting("runs and episodes alike", run_sd=1.5, episode_sd=15.0),
    Setting("episodes dominate", run_sd=0.2, episode_sd=15.0),
)
"""From runs that disagree far beyond the episodes' noise to runs that agree (standard errors
of the mean of 3 runs: run component 3.5 / 0.9 / 0.1, episode component 1.0 / 1.4 / 1.4)."""


def pigeonhole_ci(
    scores: np.ndarray, rng: np.random.Generator, alpha: float = 0.05, n_boot: int = N_BOOTSTRAP
) -> Estimate:
    """The interval ``score`` used before (package 0.1.0 to this change): the percentile
    bootstrap that draws, for every resample, the episodes within each map and, apart, R runs
    with replacement (Owen 2007's two-way bootstrap), and takes the mean of every drawn run's
    scores on the drawn episodes."""
    a = np.asarray(scores, dtype=np.float64)
    n_runs, n_maps, per_map = a.shape
    picks = stratified_picks([per_map] * n_maps, rng, n_boot)
    run_means = a.reshape(n_runs, -1)[:, picks].mean(axis=2).T  # resamples x runs
    runs = rng.integers(0, n_runs, size=(n_boot, n_runs))
    boots = np.take_along_axis(run_means, runs, axis=1).mean(axis=1)
    return percentile_interval(float(a.mean()), boots, alpha)


def satterthwaite_ci(
    scores: np.ndarray, rng: np.random.Generator, alpha: float = 0.05, n_boot: int = N_BOOTSTRAP
) -> Estimate:
    """The alternative not chosen: one t quantile, at the Welch-Satterthwaite degrees of freedom
    of the sum of the run variance (R - 1 degrees of freedom) and the episode bootstrap's
    (counted as known), times the square root of the sum."""
    a = np.asarray(scores, dtype=np.float64)
    point = float(a.mean())
    episode = mean_ci(a.mean(axis=0), rng, alpha, n_boot)
    v_run, df_run = run_component(a.mean(axis=(1, 2)))
    z = t_quantile(1 - alpha / 2, math.inf)
    bounds = []
    for e in (point - episode.low, episode.high - point):
        total = v_run + (e / z) ** 2
        df = total**2 / (v_run**2 / df_run) if v_run > 0 else math.inf
        bounds.append(t_quantile(1 - alpha / 2, df) * math.sqrt(total))
    return Estimate(point, point - bounds[0], point + bounds[1])


def simulate(setting: Setting, n_runs: int, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """One method's (runs, maps, episodes) scores under ``setting``, and its true mean."""
    map_means = np.linspace(60.0, 100.0, setting.maps)
    shape = 2.0  # gamma(2): skewed to the right, as steps to full coverage are
    episodes = (rng.gamma(shape, 1.0, (setting.maps, setting.episodes)) - shape) / np.sqrt(shape)
    runs = rng.normal(0.0, setting.run_sd, n_runs)
    noise = rng.normal(0.0, setting.noise_sd, (n_runs, setting.maps, setting.episodes))
    scores = (map_means[None, :, None] + runs[:, None, None]
              + setting.episode_sd * episodes[None] + noise)  # fmt: skip
    return scores, float(map_means.mean())


def coverage(
    interval: Interval, setting: Setting, n_runs: int, trials: int, rng: np.random.Generator
) -> float:
    """The share of ``trials`` simulated methods whose interval holds the true mean. The methods
    come from one generator spawned from ``rng``, the intervals' draws from another, so every
    interval given the same ``rng`` is tried on the same simulated methods."""
    data, draws = rng.spawn(2)
    hits = 0
    for _ in range(trials):
        scores, truth = simulate(setting, n_runs, data)
        est = interval(scores, draws)
        hits += est.low <= truth <= est.high
    return hits / trials


METHODS: dict[str, Interval] = {
    "quadrature t (score)": runs_mean_ci,
    "two-way bootstrap (old)": pigeonhole_ci,
    "Satterthwaite t": satterthwaite_ci,
}


def table(
    trials: int, runs: tuple[int, ...] = (3, 5), seed: int = SEED
) -> list[tuple[str, int, str, float]]:
    """(setting, runs, method, coverage) for every setting, run count and method."""
    rows = []
    for setting in SETTINGS:
        for n_runs in runs:
            for method, interval in METHODS.items():
                rng = np.random.default_rng([seed, n_runs, SETTINGS.index(setting)])
                rows.append(
                    (setting.name, n_runs, method, coverage(interval, setting, n_runs, trials, rng))
                )
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=2000, help="simulated methods per cell")
    args = parser.parse_args(argv)
    print(f"95 % intervals of the mean, {args.trials} simulated methods per row (seed {SEED})")
    for name, n_runs, method, share in table(args.trials):
        print(f"{name:<24} R = {n_runs}  {method:<24} {share:6.1%}", flush=True)


if __name__ == "__main__":
    main()
