"""The statistics: stratified bootstrap intervals, paired differences, rankings with ties."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.scoring.stats import (
    bootstrap_means,
    mean_ci,
    paired,
    rank_groups,
    strata_mean_ci,
    stratified_picks,
)


def test_same_seed_same_interval_and_the_seed_matters() -> None:
    scores = np.random.default_rng(0).normal(100, 10, size=(10, 12))
    a = mean_ci(scores, np.random.default_rng(1))
    b = mean_ci(scores, np.random.default_rng(1))
    c = mean_ci(scores, np.random.default_rng(2))
    assert a == b
    assert a != c
    assert a.low < a.mean < a.high
    assert a.mean == pytest.approx(scores.mean())


def test_resampling_is_stratified_by_map() -> None:
    # Every episode of a map scores the same: resampling within maps cannot move the mean, so the
    # interval has no width. Pooled resampling across maps would give a wide one.
    scores = np.repeat(np.arange(10.0)[:, None] * 10, 12, axis=1)
    boots = bootstrap_means(scores, np.random.default_rng(0), n_boot=500)
    assert np.all(boots == scores.mean())
    pooled = np.random.default_rng(0).choice(scores.ravel(), size=(500, 120)).mean(axis=1)
    assert pooled.std() > 1.0


def test_interval_covers_the_true_mean_about_95_percent_of_the_time() -> None:
    rng = np.random.default_rng(42)
    hits = 0
    for _ in range(200):
        scores = rng.normal(50.0, 5.0, size=(10, 12))
        est = mean_ci(scores, rng, n_boot=1000)
        hits += est.low <= 50.0 <= est.high
    assert 0.88 <= hits / 200 <= 0.99


def test_interval_narrows_with_more_episodes() -> None:
    rng = np.random.default_rng(3)
    few = mean_ci(rng.normal(0, 1, size=(10, 3)), np.random.default_rng(0))
    many = mean_ci(rng.normal(0, 1, size=(10, 300)), np.random.default_rng(0))
    assert many.high - many.low < (few.high - few.low) / 4


def test_missing_episodes_are_an_error_not_averaged_away() -> None:
    scores = np.ones((10, 12))
    scores[3, 4] = np.nan
    with pytest.raises(ValueError, match="missing episode"):
        mean_ci(scores, np.random.default_rng(0))
    with pytest.raises(ValueError, match="shape"):
        mean_ci(np.ones(12), np.random.default_rng(0))


def test_paired_difference_wins_ties_and_distinguishability() -> None:
    rng = np.random.default_rng(0)
    ref = rng.normal(100, 10, size=(10, 12))
    same = paired(ref.copy(), ref, np.random.default_rng(0), higher_is_better=False)
    assert same.difference.mean == 0 and same.tied == 1 and same.won == 0
    assert not same.distinguishable
    faster = paired(ref - 5, ref, np.random.default_rng(0), higher_is_better=False)
    assert faster.won == 1 and faster.distinguishable
    assert faster.difference.high == pytest.approx(-5) and faster.relative < 0
    # Higher-is-better flips what winning means.
    assert paired(ref - 5, ref, np.random.default_rng(0), higher_is_better=True).won == 0
    with pytest.raises(ValueError, match="one shape"):
        paired(ref[:5], ref, rng, higher_is_better=False)


def test_ranking_shares_a_rank_only_when_methods_cannot_be_told_apart() -> None:
    rng = np.random.default_rng(7)
    base = rng.normal(100, 10, size=(10, 12))
    scores = {
        "fast": base - 20,
        "fast_twin": base - 20 + rng.normal(0, 0.5, size=base.shape),
        "slow": base,
    }
    ranked = rank_groups(
        list(scores), scores, lambda: np.random.default_rng(0), higher_is_better=False
    )
    by_name = {name: (rank, tied) for rank, name, tied in ranked}
    assert by_name["slow"] == (3, False)
    assert {by_name["fast"][0], by_name["fast_twin"][0]} == {1}
    assert ranked[1][2] is True


def test_maps_of_any_size_resample_within_themselves_as_equal_ones_do() -> None:
    picks = stratified_picks([3, 1, 2], np.random.default_rng(0), n_boot=400)
    assert picks.shape == (400, 6)
    # Stratum 0 is episodes 0-2, stratum 1 episode 3, stratum 2 episodes 4-5.
    assert set(np.unique(picks[:, :3])) == {0, 1, 2} and np.all(picks[:, 3] == 3)
    assert set(np.unique(picks[:, 4:])) == {4, 5}
    scores = np.random.default_rng(1).normal(50, 5, size=(4, 6))
    by_map = strata_mean_ci(list(scores), np.random.default_rng(2))
    assert by_map == mean_ci(scores, np.random.default_rng(2))
    with pytest.raises(ValueError, match="one or more episodes"):
        stratified_picks([3, 0], np.random.default_rng(0))
