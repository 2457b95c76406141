"""Intervals over a few training runs: Student's t quantiles, and coverage near 95 % for 3 and 5
runs drawn from a known distribution, where the two-way bootstrap used before covered far less."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from benchmark.scoring.coverage import SETTINGS, coverage, pigeonhole_ci, simulate
from benchmark.scoring.seeds import runs_mean_ci
from benchmark.scoring.student_t import t_quantile


@pytest.mark.parametrize(
    ("df", "expected"),
    # Published two-sided 95 % critical values (any t table), and the normal's.
    [(1, 12.7062047), (2, 4.3026527), (3, 3.1824463), (4, 2.7764451), (10, 2.2281389),
     (30, 2.0422725), (math.inf, 1.9599640)],
)  # fmt: skip
def test_t_quantiles_match_the_tables(df: float, expected: float) -> None:
    assert t_quantile(0.975, df) == pytest.approx(expected, abs=1e-6)
    assert t_quantile(0.025, df) == pytest.approx(-expected, abs=1e-6)


def test_fractional_degrees_of_freedom_lie_between_their_neighbours() -> None:
    assert t_quantile(0.975, 3) < t_quantile(0.975, 2.5) < t_quantile(0.975, 2)
    assert t_quantile(0.5, 7.3) == 0.0
    with pytest.raises(ValueError, match="degrees of freedom"):
        t_quantile(0.975, 0)
    with pytest.raises(ValueError, match=r"\(0, 1\)"):
        t_quantile(1.0, 3)


def test_the_simulated_truth_is_the_mean_of_infinitely_many_runs() -> None:
    setting = SETTINGS[0]
    rng = np.random.default_rng(0)
    means = [simulate(setting, 200, rng) for _ in range(40)]
    grand = np.mean([scores.mean() for scores, _ in means])
    assert grand == pytest.approx(means[0][1], abs=0.25)


# Runs that disagree beyond the episodes' noise: where the old interval was too narrow.
RUNS_DOMINATE = SETTINGS[0]
TRIALS = 400
"""Simulated methods per check: a 95 % coverage is then measured to about +-1.1 %."""
N_BOOT = 400
"""Fewer resamples than scoring's 2,000: the run component, not the bootstrap's, is tested."""


@pytest.mark.parametrize("n_runs", [3, 5])
def test_the_scores_interval_covers_about_95_percent_of_the_time(n_runs: int) -> None:
    rng = np.random.default_rng([20261224, n_runs])
    share = coverage(
        functools.partial(runs_mean_ci, n_boot=N_BOOT), RUNS_DOMINATE, n_runs, TRIALS, rng
    )
    assert 0.92 <= share <= 0.99, share


def test_the_two_way_bootstrap_it_replaced_fails_the_same_check() -> None:
    rng = np.random.default_rng([20261224, 3])
    share = coverage(functools.partial(pigeonhole_ci, n_boot=N_BOOT), RUNS_DOMINATE, 3, TRIALS, rng)
    assert share < 0.88, share
