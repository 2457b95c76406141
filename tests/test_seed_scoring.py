"""Scoring a method over its training runs: the episodes' bootstrap and the runs' t component,
the IQM, and `score` grouping a submission's run records by training run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from shared_inputs import baseline_records
from training_run_records import NAME, relabel, two_run_tree

from benchmark.harness.verify import inspect_record
from benchmark.scoring import scores as scores_module
from benchmark.scoring.scores import score
from benchmark.scoring.seeds import (
    combined,
    iqm,
    rank_runs,
    runs_iqm_ci,
    runs_mean_ci,
    runs_paired,
)
from benchmark.scoring.stats import Estimate, mean_ci, paired, rank_groups

# ---------------------------------------------------------------------------- the estimators


def test_iqm_is_the_mean_of_the_middle_half_by_hand() -> None:
    # 8 values: cut 2 from each end of the sorted (0 1 2 3 4 5 6 100): mean of 2 3 4 5.
    assert iqm(np.array([100.0, 0, 5, 1, 4, 2, 6, 3])) == 3.5
    # 10 values: floor(10 / 4) = 2 cut from each end: mean of 3..8 (scipy's trim_mean).
    assert iqm(np.arange(1.0, 11.0)) == pytest.approx(5.5)
    assert iqm(np.array([1.0, 2, 3, 4, 5, 6, 7, 1000, 1000, 1000])) == pytest.approx(
        (3 + 4 + 5 + 6 + 7 + 1000) / 6
    )
    # Over runs x episodes, pooled: (2 runs, 1 map, 4 episodes) = 8 values.
    runs = np.array([[[0.0, 1, 2, 3]], [[10.0, 11, 12, 13]]])
    assert iqm(runs) == pytest.approx((2 + 3 + 10 + 11) / 4)
    # Row-wise, as the bootstrap uses it.
    rows = iqm(np.array([[100.0, 0, 5, 1, 4, 2, 6, 3], [1.0, 1, 1, 1, 9, 9, 9, 9]]), axis=1)
    assert rows.tolist() == [3.5, 5.0]


def test_one_run_gives_exactly_the_one_run_statistics() -> None:
    rng = np.random.default_rng(7)
    a, b = rng.normal(70, 10, (10, 12)), rng.normal(75, 10, (10, 12))
    assert runs_mean_ci(a[None], np.random.default_rng(1)) == mean_ci(a, np.random.default_rng(1))
    assert runs_iqm_ci(a[None], np.random.default_rng(2)) == runs_iqm_ci(
        a[None], np.random.default_rng(2)
    )
    one = runs_paired(a[None], b[None], np.random.default_rng(3), False)
    ref = paired(a, b, np.random.default_rng(3), False)
    assert (one.difference, one.won, one.tied, one.relative) == (
        ref.difference, ref.won, ref.tied, ref.relative,
    )  # fmt: skip
    names = ["a", "b", "c"]
    arrays = {"a": a, "b": b, "c": a + 0.01}
    fresh = lambda: np.random.default_rng(4)  # noqa: E731
    assert rank_runs(names, {n: v[None] for n, v in arrays.items()}, fresh, False) == rank_groups(
        names, arrays, fresh, False
    )


def width(e: object) -> float:
    return e.high - e.low  # type: ignore[attr-defined]


def test_the_interval_widens_when_runs_disagree() -> None:
    noise = np.random.default_rng(11).normal(0, 5, (3, 10, 12))
    agree = 70 + noise
    disagree = 70 + noise + np.array([-15.0, 0.0, 15.0])[:, None, None]
    assert agree.mean() == pytest.approx(disagree.mean())
    narrow = runs_mean_ci(agree, np.random.default_rng(0))
    wide = runs_mean_ci(disagree, np.random.default_rng(0))
    assert width(wide) > 4 * width(narrow)
    # Runs that agree: near the interval of their pooled episodes. Wider all the same: with
    # three runs, the part of the run means' spread due to the episodes cannot be told from a
    # training seed's effect, and is counted at t(2) = 4.3 standard errors.
    pooled = mean_ci(agree.transpose(1, 0, 2).reshape(10, -1), np.random.default_rng(0))
    assert width(pooled) < width(narrow) < 3 * width(pooled)
    assert width(runs_iqm_ci(disagree, np.random.default_rng(0))) > 4 * width(
        runs_iqm_ci(agree, np.random.default_rng(0))
    )


def test_paired_difference_takes_the_runs_variation_in() -> None:
    rng = np.random.default_rng(5)
    reference = rng.normal(70, 10, (1, 10, 12))
    # One run as good as the reference, one far worse: the mean is much worse, but with two
    # seeds that cannot be told from chance, and the pairing by episode says so.
    method = np.concatenate([reference, reference + 40])
    pr = runs_paired(method, reference, np.random.default_rng(0), higher_is_better=False)
    assert pr.difference.mean == pytest.approx(20.0)
    assert pr.difference.low <= 0 <= pr.difference.high and not pr.distinguishable
    assert pr.won == 0.0 and pr.tied == 0.5
    # Both runs worse, by 40 and by 45: distinguishable.
    both = np.concatenate([reference + 40, reference + 45])
    worse = runs_paired(both, reference, np.random.default_rng(0), higher_is_better=False)
    assert worse.distinguishable and worse.difference.low > 0


def test_draws_come_from_the_generator_passed_in() -> None:
    x = np.random.default_rng(3).normal(size=(4, 5, 6))
    assert runs_mean_ci(x, np.random.default_rng(9)) == runs_mean_ci(x, np.random.default_rng(9))
    assert runs_iqm_ci(x, np.random.default_rng(9)) == runs_iqm_ci(x, np.random.default_rng(9))
    assert runs_mean_ci(x, np.random.default_rng(9)) != runs_mean_ci(x, np.random.default_rng(8))
    with pytest.raises(ValueError, match="NaN"):
        runs_mean_ci(np.full((2, 2, 2), np.nan), np.random.default_rng(0))
    with pytest.raises(ValueError, match="runs, maps, episodes"):
        runs_mean_ci(np.zeros((2, 2)), np.random.default_rng(0))


def test_the_run_component_is_student_s_t_over_the_runs() -> None:
    # Three runs whose episodes agree exactly within each run: no episode spread at all, so the
    # interval is the t interval of the three run means, t(2) = 4.3027 standard errors.
    runs = np.array([70.0, 76.0, 82.0])[:, None, None] * np.ones((3, 4, 5))
    est = runs_mean_ci(runs, np.random.default_rng(0))
    se = np.std([70.0, 76.0, 82.0], ddof=1) / np.sqrt(3)
    assert est.mean == pytest.approx(76.0)
    assert (est.low, est.high) == pytest.approx((76 - 4.302653 * se, 76 + 4.302653 * se))
    # Beside an episode interval, in quadrature on each side.
    both = combined(10.0, Estimate(10.0, 7.0, 14.0), [(1.0, 4.0)])
    t4 = 2.776445
    assert (both.low, both.high) == pytest.approx(
        (10 - np.sqrt(t4**2 + 9), 10 + np.sqrt(t4**2 + 16))
    )
    assert combined(10.0, Estimate(10.0, 7.0, 14.0), [(0.0, 4.0)]) == Estimate(10.0, 7.0, 14.0)


# ------------------------------------------------------------------------------- scoring


@pytest.fixture(scope="module")
def records(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return baseline_records(tmp_path_factory)


@pytest.fixture(scope="module")
def two_runs(records: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return two_run_tree(records, tmp_path_factory.mktemp("two-runs"))


@pytest.mark.slow  # scores whole records
def test_two_runs_are_scored_as_one_entry_in_seed_order(two_runs: Path) -> None:
    scores = score(two_runs)
    assert not scores.refused
    by_name = {e.name: e for e in scores.entries}
    seeded, nf, rw = by_name[NAME], by_name["nearest_frontier"], by_name["random_walk"]
    # Seed 10's folder sorts before seed 2's; the runs are in seed order all the same.
    assert seeded.training_runs == [2, 10]
    assert seeded.records == [f"{NAME}/runs/usar-v1-test-run2", f"{NAME}/runs/usar-v1-test-run10"]
    assert seeded.record == seeded.records[0]
    for cond in seeded.conditions:
        steps = cond.metrics["steps"]
        nf_steps = next(c for c in nf.conditions if c.condition == cond.condition)
        rw_steps = next(c for c in rw.conditions if c.condition == cond.condition)
        runs = steps.runs
        assert runs is not None and runs.n_runs == 2 and not runs.episodes_only
        assert runs.per_run == pytest.approx(
            [nf_steps.metrics["steps"].estimate.mean, rw_steps.metrics["steps"].estimate.mean]
        )
        assert steps.estimate.mean == pytest.approx(sum(runs.per_run) / 2)
        assert cond.episodes == 240
        # The runs disagree: the interval is far wider than either run's own.
        assert width(steps.estimate) > 5 * width(nf_steps.metrics["steps"].estimate)
        # One of its runs is the reference itself: not distinguishable from it.
        vs = steps.vs_reference
        assert vs is not None and not vs.distinguishable
        assert vs.difference.mean == pytest.approx(steps.estimate.mean - runs.per_run[0])
    # Single-run entries say so.
    for entry in (nf, rw):
        assert entry.training_runs == [None] and entry.records == [entry.record]
        for cond in entry.conditions:
            runs = cond.metrics["steps"].runs
            assert runs is not None and runs.n_runs == 1 and runs.episodes_only
            assert runs.per_run == [cond.metrics["steps"].estimate.mean]


@pytest.mark.slow  # scores whole records
def test_one_run_entries_keep_the_numbers_they_had(records: Path, two_runs: Path) -> None:
    """Every field a one-run entry had before training runs were scored is unchanged by a
    multi-run method beside it, and its estimate is the one-run bootstrap of its record."""
    alone = {e.name: e for e in score(records).entries}
    beside = {e.name: e for e in score(two_runs).entries}
    for name in ("nearest_frontier", "random_walk"):
        a, b = alone[name].model_dump(), beside[name].model_dump()
        assert a == b
    nf = alone["nearest_frontier"]
    cond = nf.conditions[0]
    check = inspect_record(records / "nearest_frontier" / "runs" / "usar-v1-test")
    steps = np.array([
        line.metrics.steps for line in check.lines if line.condition == cond.condition
    ], dtype=float).reshape(10, -1)  # fmt: skip
    expected = mean_ci(steps, scores_module.condition_rng(check, cond.condition)())
    got = cond.metrics["steps"].estimate
    assert (got.mean, got.low, got.high) == (expected.mean, expected.low, expected.high)


@pytest.mark.slow  # scores whole records
def test_rankings_take_the_runs_variation_in(two_runs: Path) -> None:
    for ranking in score(two_runs).rankings:
        rows = {r.name: r for r in ranking.rows}
        assert [r.name for r in ranking.rows] == ["nearest_frontier", NAME, "random_walk"]
        # Its runs are the two methods either side of it: tied with both.
        assert rows[NAME].tied_with_previous and rows["random_walk"].tied_with_previous


@pytest.mark.slow  # scores whole records
def test_the_default_record_beside_numbered_runs_is_set_aside(
    records: Path, two_runs: Path, tmp_path: Path
) -> None:
    import shutil

    subs = Path(shutil.copytree(two_runs, tmp_path / "subs"))
    code = Path(json.loads((subs / NAME / "runs" / "usar-v1-test-run2" / "provenance.json")
                           .read_text())["submission"]["folder"])  # fmt: skip
    source = records / "random_walk" / "runs" / "usar-v1-test"
    relabel(source, subs / NAME / "runs" / "usar-v1-test", code, None)
    scores = score(subs)
    assert not scores.refused
    seeded = next(e for e in scores.entries if e.name == NAME)
    assert seeded.training_runs == [2, 10]
    assert seeded.set_aside == [
        f"{NAME}/runs/usar-v1-test: the default weights' record, beside numbered training runs"
    ]


@pytest.mark.slow  # scores whole records
def test_undeclared_and_repeated_training_runs_are_refused(
    records: Path, two_runs: Path, tmp_path: Path
) -> None:
    import shutil

    subs = Path(shutil.copytree(two_runs, tmp_path / "subs"))
    run2 = subs / NAME / "runs" / "usar-v1-test-run2"
    code = Path(json.loads((run2 / "provenance.json").read_text())["submission"]["folder"])
    source = records / "nearest_frontier" / "runs" / "usar-v1-test"
    relabel(source, subs / NAME / "runs" / "usar-v1-test-run7", code, 7)
    relabel(source, subs / NAME / "runs" / "usar-v1-test-run2b", code, 2)
    scores = score(subs)
    reasons = {r.record: " ".join(r.reasons) for r in scores.refused}
    assert "field 'options.training_run' is 7" in reasons[f"{NAME}/runs/usar-v1-test-run7"]
    assert "'training_runs' has [2, 10]" in reasons[f"{NAME}/runs/usar-v1-test-run7"]
    assert (
        "a second record of seeded on usar-v1 test training run 2"
        in (reasons[f"{NAME}/runs/usar-v1-test-run2b"])
    )
    seeded = next(e for e in scores.entries if e.name == NAME)
    assert seeded.training_runs == [2, 10]
