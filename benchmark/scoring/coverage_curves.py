"""Coverage reached by each team distance (the thesis' figure 23), with its 95 % band.

Per condition, every episode's coverage is read off at :data:`COVERAGE_POINTS` team distances
(past the episode's end the team stops: coverage stays at its last value). The band at each
distance is the interval ``score`` gives any mean: the stratified bootstrap over episodes
(drawn from the episodes' own generator, :mod:`benchmark.scoring.draws`) and, for a method with
several training runs, the runs' t component beside it (:func:`benchmark.scoring.seeds.combined`).
"""

from __future__ import annotations

import numpy as np

from benchmark.harness.records import EpisodeLine
from benchmark.scoring.score_models import CoverageCurve
from benchmark.scoring.seeds import combined, run_component
from benchmark.scoring.stats import Estimate, stratified_picks
from benchmark.sim.metrics import step_distances
from benchmark.sim.trajectory import Trajectory

COVERAGE_POINTS = 41
"""Team-distance grid of the coverage-against-distance curves."""
BAND_RESAMPLES = 500
"""Resamples of the band: a figure's band, drawn at 41 distances, needs fewer than an interval."""


def _curve(line: EpisodeLine, grid: np.ndarray) -> np.ndarray:
    traj = Trajectory.from_compact(line.trajectory.model_dump())
    distance = np.cumsum(step_distances(traj.positions).sum(axis=1))
    coverage = traj.known / traj.n_explorable
    return np.interp(grid, distance, coverage, right=coverage[-1])


def coverage_curve(
    runs: list[list[EpisodeLine]], n_maps: int, max_distance: float, rng: np.random.Generator
) -> CoverageCurve:
    """The mean curve over every run's episodes of one condition, with its band. ``runs``: each
    training run's lines of the condition, in canonical order (map by map), the same episodes."""
    grid = np.linspace(0.0, max_distance, COVERAGE_POINTS)
    # runs x maps x episodes x grid
    curves = np.array([[_curve(line, grid) for line in lines] for lines in runs])
    curves = curves.reshape(len(runs), n_maps, -1, COVERAGE_POINTS)
    per_episode = curves.mean(axis=0).reshape(-1, COVERAGE_POINTS)  # the runs' mean per episode
    picks = stratified_picks([curves.shape[2]] * n_maps, rng, BAND_RESAMPLES)
    boots = per_episode[picks].mean(axis=1)  # resamples x grid
    low, high = np.quantile(boots, [0.025, 0.975], axis=0)
    mean = curves.mean(axis=(0, 1, 2))
    if len(runs) > 1:
        per_run = curves.mean(axis=(1, 2))  # runs x grid
        bands = [
            combined(float(mean[i]), Estimate(float(mean[i]), float(low[i]), float(high[i])),
                     [run_component(per_run[:, i])])
            for i in range(COVERAGE_POINTS)
        ]  # fmt: skip
        low = np.array([b.low for b in bands])
        high = np.array([b.high for b in bands])
    return CoverageCurve(
        distance=grid.tolist(), mean=mean.tolist(), low=low.tolist(), high=high.tolist()
    )
