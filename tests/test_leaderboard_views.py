"""The leaderboard's answers across methods: each condition's leader and every method's paired
difference to it, the aggregate over tasks (performance profiles, probability of improvement),
and the compute each method used; on small arrays whose answers are worked out here."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from benchmark import PACKAGE_ROOT
from benchmark.leaderboard.aggregate import aggregate, data_rng
from benchmark.leaderboard.compute_view import compute_row
from benchmark.leaderboard.leader_view import leader_view
from benchmark.leaderboard.screenshot import stale
from benchmark.scoring.draws import full_protocol_rng
from benchmark.scoring.scores import Ranking, RankRow, Scores
from benchmark.scoring.seeds import runs_paired


def _ranking(track: str, cond: str, steps: dict[str, np.ndarray]) -> Ranking:
    order = sorted(steps, key=lambda n: float(steps[n].mean()))
    rows = [RankRow(rank=i + 1, name=n, tied_with_previous=False, mean=float(steps[n].mean()),
                    low=float(steps[n].min()), high=float(steps[n].max()))
            for i, n in enumerate(order)]  # fmt: skip
    return Ranking(dataset=track, condition=cond, metric="steps", rows=rows)


def _steps(rng: np.random.Generator, centre: float, runs: int = 1) -> np.ndarray:
    """Whole steps, (runs, maps 4, episodes 6)."""
    return np.rint(rng.normal(centre, 8.0, size=(runs, 4, 6))).clip(1, 300)


def test_every_method_is_measured_against_the_leader_as_scoring_compares_them() -> None:
    rng = np.random.default_rng(5)
    steps = {"zeta": _steps(rng, 60), "alpha": _steps(rng, 75, runs=3), "mid": _steps(rng, 62)}
    ranking = _ranking("usar-v1", "comm-0", steps)
    arrays = {(n, "usar-v1"): {"comm-0": a} for n, a in steps.items()}
    scores = Scores.model_construct(seed=7, entries=[])
    view = leader_view("usar-v1", "usar-v1", [ranking], arrays, scores, {})
    assert view.leaders[0][0] == "zeta"
    cells = {row.name: row.cells[0] for row in view.rows}
    assert cells["zeta"] is not None and cells["zeta"].leader
    for name in ("alpha", "mid"):
        # The pair's own comparison (its generator the letters'), turned to method - leader.
        first, second = sorted((name, "zeta"))
        gen = full_protocol_rng("usar-v1", "test", ["comm-0"])  # the letters' generator
        d = runs_paired(steps[first], steps[second], gen, False).difference
        sign = 1.0 if first == name else -1.0
        cell = cells[name]
        assert cell is not None and cell.interval is not None
        assert np.isclose(cell.interval.mean, steps[name].mean() - steps["zeta"].mean())
        bounds = sorted((sign * d.low, sign * d.high))
        assert np.allclose([cell.interval.low, cell.interval.high], bounds)
        assert cell.distinguishable == (bounds[0] > 0 or bounds[1] < 0)
    assert cells["alpha"] is not None and cells["alpha"].distinguishable  # 15 steps behind
    answer = view.answers[0]
    assert answer.startswith("comm-0 (10 % scan and action failures, no message ever arrives")
    assert "fewest steps zeta" in answer and "next mid" in answer


def test_one_episode_per_map_and_one_run_gives_no_interval() -> None:
    """As on large-v1: nothing to resample, so no zero-width interval and no verdict."""
    steps = {"a": np.array([[[100.0], [200.0]]]), "b": np.array([[[150.0], [260.0]]])}
    ranking = _ranking("large-v1", "ideal", steps)
    arrays = {(n, "large-v1"): {"ideal": a} for n, a in steps.items()}
    scores = Scores.model_construct(seed=7, entries=[])
    view = leader_view("large-v1", "large-v1", [ranking], arrays, scores, {})
    cell = next(r.cells[0] for r in view.rows if r.name == "b")
    assert cell is not None and cell.interval is None and not cell.distinguishable
    assert cell.text == "+55.0" and cell.detail == "no interval"
    assert view.answers[0].endswith("next b, +55.0 steps (+36.7 %), no interval.")


def _mann_whitney(x: np.ndarray, y: np.ndarray) -> float:
    """P(a draw of x needs fewer steps than a draw of y), ties one half, over every pair."""
    a, b = x.ravel()[:, None], y.ravel()[None, :]
    return float((a < b).mean() + 0.5 * (a == b).mean())


def test_profiles_and_the_probability_of_improvement_are_rliables_definitions() -> None:
    rng = np.random.default_rng(11)
    tasks = {("usar-v1", "comm-100"): (50, 55, 70), ("floorplan-v1", "ideal"): (200, 190, 260)}
    arrays: dict = {}
    rankings = []
    for (track, cond), centres in tasks.items():
        steps = {n: _steps(rng, c, runs=2 if n == "learned" else 1)
                 for n, c in zip(("ref", "fast", "learned"), centres, strict=True)}  # fmt: skip
        for n, a in steps.items():
            arrays.setdefault((n, track), {})[cond] = a
        rankings.append(_ranking(track, cond, steps))
    agg = aggregate(rankings, arrays, "ref", n_resamples=300)
    assert agg is not None and len(agg.tasks) == 2 and agg.leader == "fast"
    for x, y in (("fast", "ref"), ("learned", "ref"), ("fast", "learned")):
        expected = np.mean([_mann_whitney(arrays[x, t][c], arrays[y, t][c]) for t, c in tasks])
        value, low, high = agg.improvement[x, y]
        assert np.isclose(value, expected) and low <= value <= high
    assert agg.improvement["learned", "ref"][2] < 0.5 < agg.improvement["fast", "ref"][1]
    # The profile at each tau: the share of episodes needing at most tau x the reference's mean.
    f, low, high = agg.profiles["learned"]
    for k in (30, 60, 90):
        tau = agg.taus[k]
        expected = np.mean([(arrays["learned", t][c] <= tau * arrays["ref", t][c].mean()).mean()
                            for t, c in tasks])  # fmt: skip
        assert np.isclose(f[k], expected) and low[k] <= f[k] + 1e-12 and f[k] <= high[k] + 1e-12
    # Seeded from the data: the same steps, the same intervals; other steps, other draws.
    again = aggregate(rankings, arrays, "ref", n_resamples=300)
    assert again is not None and again.improvement == agg.improvement
    steps = {(t, c, m): arrays[m, t][c] for t, c in tasks for m in ("ref", "fast", "learned")}
    moved = dict(steps)
    moved["usar-v1", "comm-100", "fast"] = steps["usar-v1", "comm-100", "fast"] + 1
    assert data_rng(steps).integers(1 << 62) != data_rng(moved).integers(1 << 62)


def test_a_track_without_every_method_is_left_out_of_the_pool() -> None:
    rng = np.random.default_rng(3)
    steps = {n: _steps(rng, c) for n, c in (("ref", 50), ("b", 60), ("c", 40))}
    arrays = {(n, "usar-v1"): {"comm-0": a} for n, a in steps.items()}
    arrays["ref", "large-v1"] = {"ideal": _steps(rng, 100)}
    arrays["b", "large-v1"] = {"ideal": _steps(rng, 110)}
    rankings = [_ranking("usar-v1", "comm-0", steps),
                _ranking("large-v1", "ideal", {n: arrays[n, "large-v1"]["ideal"]
                                               for n in ("ref", "b")})]  # fmt: skip
    agg = aggregate(rankings, arrays, "ref", n_resamples=50)
    assert agg is not None and agg.tasks == [("usar-v1", "comm-0")]
    assert agg.left_out == ["large-v1 (records of 2 of the 3 methods)"]


def test_compute_is_read_from_each_records_timings(tmp_path: Path) -> None:
    from benchmark.scoring.scores import Entry

    for run, walls in (("r0", [1.0, 2.0, 3.0]), ("r1", [5.0])):
        folder = tmp_path / run
        folder.mkdir()
        lines = [json.dumps({"episode": ["test", 0, "comm-0", "top-left", k], "wall_s": w})
                 for k, w in enumerate(walls)]  # fmt: skip
        (folder / "timings.jsonl").write_text("\n".join(lines) + "\n", encoding="utf-8")
    entry = Entry.model_construct(name="m", record="r0", records=["r0", "r1"])
    row = compute_row(entry, tmp_path, "sw-m")
    assert (row.runs, row.episodes) == (2, 4)
    assert (row.wall_median, row.wall_mean, row.wall_total) == ("2.5 s", "2.75 s", "11 s")
    assert row.cpu.startswith("not recorded") and row.machines == "not recorded"
    with (tmp_path / "r1" / "timings.jsonl").open("a", encoding="utf-8") as f:
        f.write(json.dumps({"episode": [], "wall_s": 1.0, "cpu_s": 0.5}) + "\n")
    assert compute_row(entry, tmp_path, "").cpu.startswith("not recorded")  # 1 of 5 has CPU


def test_the_docs_screenshot_shows_the_committed_scores_with_todays_pages() -> None:
    """docs/leaderboard.png is retaken (``mre-bench leaderboard build --screenshot
    docs/leaderboard.png``) whenever the scores or a template or style sheet change."""
    png = PACKAGE_ROOT / "docs" / "leaderboard.png"
    changed = stale(png, PACKAGE_ROOT / "leaderboard" / "scores.json")
    assert not changed, (
        "docs/leaderboard.png is stale: run `mre-bench leaderboard build --screenshot "
        f"docs/leaderboard.png`; changed since: {[line.split()[-1] for line in changed]}"
    )
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
