"""The leaderboard shows a method's training runs: how many in every ranking table (and its
CSV), which seeds and records on its page, and each run's mean on the per-condition figures."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import pytest
from shared_inputs import baseline_records
from training_run_records import NAME, two_run_tree

from benchmark.leaderboard import build, plots
from benchmark.leaderboard.builder import method_page, sorted_page
from benchmark.leaderboard.plot_style import method_styles
from benchmark.leaderboard.tables import seeds_text
from benchmark.scoring.scores import (
    ConditionScores,
    Entry,
    Scores,
    read_scores,
    score,
    write_scores,
)


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Scores]:
    """A site of the reference baselines and a method with two training runs (seeds 2, 10)."""
    records = baseline_records(tmp_path_factory)
    root = tmp_path_factory.mktemp("two-run-site")
    subs = two_run_tree(records, root)
    write_scores(score(subs), root / "scores.json")
    build(root / "scores.json", root / "site", subs, replays_per_method=0)
    return root / "site", read_scores(root / "scores.json")


def runs_cells(html: str) -> dict[str, str]:
    """Method -> the text of its runs cell, from the first ranking table of a page."""
    table = html[html.index('<table class="ranking"') :]
    table = table[: table.index("</table>")]
    rows = re.findall(r'<tr data-method="([^"]+)".*?data-key="runs"[^>]*>(.*?)</td>', table, re.S)
    return {name: re.sub(r"<[^>]+>", "", text).strip() for name, text in rows}


@pytest.mark.slow  # scores and builds a site
def test_tables_count_each_methods_runs(two_runs: tuple[Path, Scores]) -> None:
    site, _ = two_runs
    track = site / sorted_page("rank", "usar-v1")  # the track's page holds its rankings
    cells = runs_cells(track.read_text(encoding="utf-8"))
    assert cells[NAME].startswith("2 runs") and "seeds 2, 10" in cells[NAME]
    assert cells["nearest_frontier"] == "1 run"
    # The table's caption counts one run's episodes, whichever method comes last.
    assert "· 120 episodes per method" in track.read_text(encoding="utf-8")
    csv_file = next((site / "csv").glob("usar-v1--comm-100.csv"))
    rows = {r["method"]: r for r in csv.DictReader(csv_file.open())}
    assert rows[NAME]["runs"] == "2" and rows["random_walk"]["runs"] == "1"
    # Sorted by runs without JavaScript: the method with the most runs first.
    by_runs = (site / sorted_page("runs", "usar-v1")).read_text(encoding="utf-8")
    assert next(iter(runs_cells(by_runs))) == NAME


def test_seeds_are_written_short() -> None:
    assert seeds_text([0, 1, 2, 3, 4]) == "seeds 0–4"
    assert seeds_text([2, 10]) == "seeds 2, 10" and seeds_text([0, 1]) == "seeds 0, 1"
    assert seeds_text([3]) == "seed 3" and seeds_text([]) == ""


@pytest.mark.slow  # scores and builds a site
def test_the_method_page_names_its_seeds_records_and_per_run_means(
    two_runs: tuple[Path, Scores],
) -> None:
    site, scores = two_runs
    text = (site / method_page(NAME)).read_text(encoding="utf-8")
    assert "2 runs, seeds 2, 10" in text
    assert f"{NAME}/runs/usar-v1-test-run2" in text and f"{NAME}/runs/usar-v1-test-run10" in text
    entry = next(e for e in scores.entries if e.name == NAME)
    runs = entry.conditions[0].metrics["steps"].runs
    assert runs is not None
    assert f"{entry.conditions[0].condition}: {runs.per_run[0]:.1f}, {runs.per_run[1]:.1f}" in text
    nf = (site / method_page("nearest_frontier")).read_text(encoding="utf-8")
    assert (
        "1 run (the default weights): its intervals cover the episodes&#39; variation only" in (nf)
        or "1 run (the default weights): its intervals cover the episodes' variation only" in nf
    )


def without_runs(entry: Entry) -> Entry:
    def bare(cond: ConditionScores) -> ConditionScores:
        metrics = {k: m.model_copy(update={"runs": None}) for k, m in cond.metrics.items()}
        return cond.model_copy(update={"metrics": metrics})

    return entry.model_copy(update={"conditions": [bare(c) for c in entry.conditions]})


@pytest.mark.slow  # scores and builds a site
def test_per_condition_figures_mark_each_runs_mean(
    two_runs: tuple[Path, Scores], tmp_path: Path
) -> None:
    _, scores = two_runs
    seeded = next(e for e in scores.entries if e.name == NAME)
    nf = next(e for e in scores.entries if e.name == "nearest_frontier" and e.dataset == "usar-v1")
    at = [(c.condition, float(i)) for i, c in enumerate(seeded.conditions)]
    xs, ys = plots.run_points(seeded, "steps", at, spread=0.2)
    assert xs == pytest.approx([x + d for _, x in at for d in (-0.1, 0.1)])
    assert ys == [v for c in seeded.conditions for v in c.metrics["steps"].runs.per_run]  # type: ignore[union-attr]
    assert plots.run_points(nf, "steps", at, spread=0.2) == ([], [])
    # Drawn: the figure with the runs has one marker more per run, condition and metric panel.
    styles = method_styles([seeded.name])

    def markers(entry: Entry, name: str) -> int:
        path = tmp_path / f"{name}.svg"
        plots.metric_bars([entry], ["steps", "distance"], styles, path)
        return path.read_text().count("<use ")

    assert markers(seeded, "with") - markers(without_runs(seeded), "without") == 2 * 4 * 2
