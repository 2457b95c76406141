"""The generalisation view: learned methods x test tracks, each cell the method's steps over the
whole track and its paired difference to Nearest Frontier, the track its weights trained on
marked; and the split a learned method's weights came from wherever the site lists it.

The site is built from a small tree of genuine records, relabelled (``training_run_records``):
a learned method ``learner`` with two training runs on usar-v1 (Nearest Frontier's and a random
walk's episodes, so the runs disagree) and DME-DRL's committed large-v1 episodes as its
default-weights record there, a one-run learned method ``solo`` on usar-v1, and Nearest Frontier
on both tracks. Every number the tests expect is computed here from the records' own lines.
"""

from __future__ import annotations

import csv
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from shared_inputs import baseline_records
from test_browser import chromium, open_page, run_layout  # noqa: F401  (chromium: a fixture)
from training_run_records import relabel

from benchmark import PACKAGE_ROOT
from benchmark.dataset import SPECS
from benchmark.leaderboard import build
from benchmark.leaderboard.generalisation import (
    GENERALISATION_CSV,
    generalisation,
    pooled_steps,
    track_score,
)
from benchmark.leaderboard.text import OWN, TRANSFER, method_page, track_page, training_kind
from benchmark.scoring.scores import Scores, read_scores, score, write_scores

NF = "nearest_frontier"
LEARNER_TOML = """name = "{name}"
version = "1.0.0"
authors = ["test"]
description = "A learned method of the generalisation view's tests."
entry_point = "policy:make_policy"
trained = true
{runs}
[trained_on]
{table}
"""
LEARNER = {"usar-v1": "usar-v2/train", "floorplan-v1": "floorplan-v2/train",
           "large-v1": "floorplan-v2/train"}  # fmt: skip
"""The learner's weights per track: floorplan-v1's are named but never recorded."""
SOLO = {"usar-v1": "usar-v1/train"}
COMMITTED = PACKAGE_ROOT / "submissions"


def learned_code(where: Path, name: str, table: dict[str, str], runs: list[int]) -> Path:
    """A trained submission folder (a random walk's code) with a per-track ``trained_on``."""
    folder = where / name
    shutil.copytree(PACKAGE_ROOT / "baselines" / "random_walk", folder,
                    ignore=shutil.ignore_patterns("runs", "__pycache__"))  # fmt: skip
    declared = f'training_runs = {{"usar-v1" = {json.dumps(runs)}}}\n' if runs else ""
    lines = "\n".join(f'"{k}" = "{v}"' for k, v in table.items())
    (folder / "submission.toml").write_text(
        LEARNER_TOML.format(name=name, runs=declared, table=lines), encoding="utf-8"
    )
    return folder


def make_tree(records: Path, root: Path) -> Path:
    """The submissions-like tree of the module's docstring, under ``root / "subs"``."""
    subs = Path(shutil.copytree(records, root / "subs"))
    nf_code = PACKAGE_ROOT / "baselines" / NF
    relabel(COMMITTED / NF / "runs" / "large-v1-test", subs / NF / "runs" / "large-v1-test",
            nf_code, None)  # fmt: skip
    learner = learned_code(root / "code", "learner", LEARNER, [2, 10])
    for seed, baseline in ((2, NF), (10, "random_walk")):
        relabel(records / baseline / "runs" / "usar-v1-test",
                subs / "learner" / "runs" / f"usar-v1-test-run{seed}", learner, seed)  # fmt: skip
    relabel(COMMITTED / "dme_drl" / "runs" / "large-v1-test",
            subs / "learner" / "runs" / "large-v1-test", learner, None)  # fmt: skip
    solo = learned_code(root / "code", "solo", SOLO, [])
    relabel(records / "random_walk" / "runs" / "usar-v1-test",
            subs / "solo" / "runs" / "usar-v1-test", solo, None)  # fmt: skip
    return subs


@pytest.fixture(scope="module")
def tree(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Scores]:
    """(site, records root, scores) of :func:`make_tree`."""
    root = tmp_path_factory.mktemp("generalisation")
    subs = make_tree(baseline_records(tmp_path_factory), root)
    scores = score(subs)
    assert not scores.refused, scores.refused
    write_scores(scores, root / "scores.json")
    build(root / "scores.json", root / "site", subs, replays_per_method=0)
    return root / "site", subs, read_scores(root / "scores.json")


# ------------------------------------------------------------------- computed here, apart


def steps_of(folder: Path, t_max: int) -> dict[tuple[int, str, str, int], float]:
    """(map, condition, start, replicate) -> steps, as scored (a failed episode at T_max)."""
    out = {}
    for text in (folder / "episodes.jsonl").read_text(encoding="utf-8").splitlines():
        line = json.loads(text)
        steps = t_max if line.get("error") else line["metrics"]["steps"]
        out[line["map"], line["condition"], line["start"], line["replicate"]] = float(steps)
    return out


def runs_of(subs: Path, name: str, track: str) -> list[dict]:
    folders = sorted((subs / name / "runs").glob(f"{track}-test*"))
    return [steps_of(f, SPECS[track].rules.t_max) for f in folders]


T_975 = {1: 12.7062, 2: 4.3027, 3: 3.1824, 4: 2.7764}
"""Student's t 97.5 % quantiles by degrees of freedom (any table of the t distribution)."""


def bootstrap_difference(
    method: list[dict], reference: list[dict], seed: int, n_boot: int = 2000
) -> tuple[float, float]:
    """A 95 % interval of mean(method) - mean(reference), written out apart from the package as
    docs/statistics.md states it: the per-episode difference of the two methods' run means
    resampled within each (map, condition), each bound's distance to the mean widened in
    quadrature by every method's run component, t(R - 1)^2 x (variance of its runs' means / R)."""
    rng = np.random.default_rng(seed)
    keys = sorted(method[0])
    strata: dict[tuple[int, str], list[int]] = {}
    for i, key in enumerate(keys):
        strata.setdefault((key[0], key[1]), []).append(i)
    cells = np.array(list(strata.values()))  # strata x episodes: every stratum is as large
    a = np.array([[run[k] for k in keys] for run in method])
    b = np.array([[run[k] for k in keys] for run in reference])
    d = a.mean(axis=0) - b.mean(axis=0)  # per episode
    drawn = rng.integers(0, cells.shape[1], size=(n_boot, *cells.shape))
    picks = np.take_along_axis(np.broadcast_to(cells, drawn.shape), drawn, axis=2)
    boots = d[picks.reshape(n_boot, -1)].mean(axis=1)
    point = float(d.mean())
    low, high = np.quantile(boots, [0.025, 0.975])
    runs = sum(
        T_975[len(x) - 1] ** 2 * x.mean(axis=1).var(ddof=1) / len(x) for x in (a, b) if len(x) > 1
    )
    return point - float(np.sqrt(runs + (point - low) ** 2)), point + float(
        np.sqrt(runs + (high - point) ** 2)
    )


def cell_html(html: str, method: str, track: str) -> str:
    row = re.search(rf'<tr data-method="{method}"[^>]*>(.*?)</tr>', table_html(html), re.S)
    assert row, method
    found = re.search(rf'<td class="([^"]*)" data-track="{track}"[^>]*>(.*?)</td>', row[1], re.S)
    assert found, (method, track)
    return found[1] + " || " + re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", found[2])).strip()


def table_html(html: str) -> str:
    start = html.index('<table class="generalisation"')
    return html[start : html.index("</table>", start)]


# ------------------------------------------------------------------------------ the tests


@pytest.mark.slow  # scores records and builds a site
def test_each_cell_is_the_tracks_mean_and_its_paired_difference_to_nearest_frontier(
    tree: tuple[Path, Path, Scores],
) -> None:
    site, subs, _ = tree
    html = (site / "index.html").read_text(encoding="utf-8")
    rows = {
        (r["method"], r["track"]): r for r in csv.DictReader((site / GENERALISATION_CSV).open())
    }
    for method, track in (("learner", "usar-v1"), ("solo", "usar-v1"), ("learner", "large-v1")):
        mine, ref = runs_of(subs, method, track), runs_of(subs, NF, track)
        mean = float(np.mean([list(run.values()) for run in mine]))
        ref_mean = float(np.mean(list(ref[0].values())))
        row = rows[method, track]
        assert float(row["steps_mean"]) == pytest.approx(mean, abs=1e-9)
        assert float(row["diff_steps_mean"]) == pytest.approx(mean - ref_mean, abs=1e-9)
        assert float(row["relative"]) == pytest.approx((mean - ref_mean) / ref_mean, abs=1e-12)
        text = cell_html(html, method, track)
        assert f"{mean:.1f}" in text and f"Δ {mean - ref_mean:+.1f}" in text
        assert f"({100 * (mean - ref_mean) / ref_mean:+.1f} %)" in text
    nf = float(np.mean(list(runs_of(subs, NF, "large-v1")[0].values())))
    assert f"{nf:.1f}" in cell_html(html, NF, "large-v1")


@pytest.mark.slow  # scores records and builds a site
def test_intervals_pool_the_conditions_and_take_the_runs_in(
    tree: tuple[Path, Path, Scores],
) -> None:
    """Each interval agrees with a bootstrap written out here (another generator: within a
    tenth of its width); the learner's two runs that disagree widen it far beyond one run's."""
    site, subs, _ = tree
    rows = {
        (r["method"], r["track"]): r for r in csv.DictReader((site / GENERALISATION_CSV).open())
    }
    ref = runs_of(subs, NF, "usar-v1")
    for method in ("learner", "solo"):
        low, high = bootstrap_difference(runs_of(subs, method, "usar-v1"), ref, seed=7)
        row = rows[method, "usar-v1"]
        width = high - low
        assert float(row["diff_steps_low"]) == pytest.approx(low, abs=0.1 * width)
        assert float(row["diff_steps_high"]) == pytest.approx(high, abs=0.1 * width)
        assert row["intervals"] == "bootstrap"
        verdict = "same" if low <= 0 <= high else "better" if high < 0 else "worse"
        assert row["vs_reference"] == verdict
    learner = float(rows["learner", "usar-v1"]["diff_steps_high"]) - float(
        rows["learner", "usar-v1"]["diff_steps_low"]
    )
    solo = float(rows["solo", "usar-v1"]["diff_steps_high"]) - float(
        rows["solo", "usar-v1"]["diff_steps_low"]
    )
    assert learner > 5 * solo


@pytest.mark.slow  # scores records and builds a site
def test_large_v1_has_nothing_to_resample_so_no_interval_and_no_mark(
    tree: tuple[Path, Path, Scores],
) -> None:
    site, _, _ = tree
    html = (site / "index.html").read_text(encoding="utf-8")
    text = cell_html(html, "learner", "large-v1")
    assert "no interval" in text and "▲" not in text and "▼" not in text
    row = next(r for r in csv.DictReader((site / GENERALISATION_CSV).open())
               if r["method"] == "learner" and r["track"] == "large-v1")  # fmt: skip
    assert row["vs_reference"] == "" and row["intervals"].startswith("zero width")
    # Nor does the track's overview mark a difference it has no interval for, nor its leaders.
    overview = html[html.index('id="large-v1--overview-table"') :]
    overview = overview[: overview.index("</table>")]
    assert "▼" not in overview and "▲" not in overview and 'class="num none' in overview
    assert set(re.findall(r'<span class="letters">([a-z]+)</span>', overview)) == {"a"}
    page = (site / track_page("large-v1")).read_text(encoding="utf-8")
    leaders = page[page.index('id="large-v1--leader-table"') :]
    assert "no interval" in leaders[: leaders.index("</table>")]


@pytest.mark.slow  # scores records and builds a site
def test_the_training_track_is_marked_and_empty_cells_say_no_record(
    tree: tuple[Path, Path, Scores],
) -> None:
    site, _, scores = tree
    html = (site / "index.html").read_text(encoding="utf-8")
    header = re.findall(r'<th scope="col" class="num" data-track="([^"]+)"', table_html(html))
    assert header[:3] == ["usar-v1", "floorplan-v1", "large-v1"]
    methods = re.findall(r'<tr data-method="([^"]+)"', table_html(html))
    assert methods == ["learner", "solo", NF]  # learned methods by name, the reference last
    for track, split in LEARNER.items():
        classes, text = cell_html(html, "learner", track).split(" || ")
        kind = OWN if track.split("-")[0] == split.split("-")[0] else TRANSFER
        assert kind in classes.split() and f"weights: {split}" in text
        assert ("trained here" if kind == OWN else "transferred") in text
        recorded = any(e.name == "learner" and e.dataset == track for e in scores.entries)
        assert ("no record" in text) != recorded
    for track in ("floorplan-v1", "large-v1"):
        _, text = cell_html(html, "solo", track).split(" || ")
        assert text == "no record (its manifest names no weights for this track)"
    assert cell_html(html, NF, "floorplan-v1").endswith(" || no record")


@pytest.mark.slow  # scores records and builds a site
def test_every_list_of_the_site_names_a_learned_methods_weights(
    tree: tuple[Path, Path, Scores],
) -> None:
    site, _, _ = tree
    html = (site / "index.html").read_text(encoding="utf-8")
    # The overview of each track, and its rankings on the track's page, under the method's name.
    usar = html[html.index('id="usar-v1--overview"') : html.index('id="floorplan-v1--overview"')]
    assert '<span class="weights">trained on usar-v2/train</span>' in usar
    page = (site / track_page("large-v1")).read_text(encoding="utf-8")
    large = page[page.index('id="large-v1--comm-80"') :]
    large = large[: large.index("</table>")]
    assert "trained on floorplan-v2/train (transferred)" in large
    assert "trained on" not in re.search(rf'<tr data-method="{NF}".*?</tr>', large, re.S)[0]  # type: ignore[index]
    # The methods listed once, each track with its weights.
    methods = html[html.index('<section id="methods">') :]
    assert (
        "usar-v1 test, trained on usar-v2/train; large-v1 test, trained on floorplan-v2/train "
        "(transferred)" in methods
    )
    # The ranking CSVs and the method's page.
    rows = {r["method"]: r for r in csv.DictReader((site / "csv" / "large-v1--ideal.csv").open())}
    assert rows["learner"]["trained_on"] == "floorplan-v2/train" and rows[NF]["trained_on"] == ""
    page = (site / method_page("learner")).read_text(encoding="utf-8")
    assert 'usar-v2/train <span class="tag own"' in page
    assert 'floorplan-v2/train <span class="tag transfer"' in page


@pytest.mark.slow  # scores records and builds a site
def test_without_readable_records_the_cells_keep_the_means_and_say_so(
    tree: tuple[Path, Path, Scores], tmp_path: Path
) -> None:
    _, subs, scores = tree
    view = generalisation(scores, tmp_path, {}, {})
    exact = generalisation(scores, subs, _arrays(scores, subs), {})
    for row, same in zip(view.rows, exact.rows, strict=True):
        for cell, good in zip(row.cells, same.cells, strict=True):
            assert (cell.score is None) == (good.score is None)
            if cell.score is None or good.score is None:
                continue
            assert cell.score.steps.mean == pytest.approx(good.score.steps.mean, abs=1e-9)
            assert cell.steps[1] == "no interval" and cell.verdict == ""
            if good.score.difference is not None:
                assert "could not be read" in cell.note
                assert cell.score.difference is not None
                assert cell.score.difference.mean == pytest.approx(good.score.difference.mean)


def _arrays(scores: Scores, subs: Path) -> dict:
    from benchmark.leaderboard.letters_view import record_steps

    return record_steps(scores, subs)


@pytest.mark.slow  # scores records and builds a site
def test_the_view_is_readable_in_a_browser_at_1280_px(
    chromium: str,  # noqa: F811  (the fixture imported above)
    tree: tuple[Path, Path, Scores],
    tmp_path: Path,
) -> None:
    site, _, _ = tree
    out = run_layout(chromium, site / "index.html", tmp_path)
    assert out["scrollWidth"] <= out["clientWidth"] and out["wide"] == [], out["wide"][:5]
    dom = open_page(chromium, tmp_path / "profile", (site / "index.html").as_uri(), "--dump-dom")
    table = table_html(dom.stdout)
    assert table.count('data-kind="own"') == 3 and table.count('data-kind="transfer"') == 1


# ------------------------------------------------------------------------------ the pieces


@pytest.mark.parametrize(
    ("track", "split", "kind"),
    [("usar-v1", "usar-v2/train", OWN), ("floorplan-v1", "floorplan-v1/train", OWN),
     ("large-v1", "floorplan-v2/train", TRANSFER), ("usar-v1", "floorplan-v2/train", TRANSFER),
     ("usar-v1", None, "")],
)  # fmt: skip
def test_a_split_is_the_tracks_own_when_it_is_of_the_same_family(
    track: str, split: str | None, kind: str
) -> None:
    assert training_kind(track, split) == kind


def test_pooled_steps_keep_each_condition_and_map_a_stratum() -> None:
    rng = np.random.default_rng(0)
    arrays = {"a": rng.random((2, 3, 4)), "b": rng.random((2, 3, 4))}
    pooled = pooled_steps(arrays, ["a", "b"])
    assert pooled is not None and pooled.shape == (2, 6, 4)
    assert np.array_equal(pooled[:, 3:], arrays["b"])
    assert pooled_steps(arrays, ["a", "c"]) is None
    assert pooled_steps({"a": arrays["a"], "b": rng.random((2, 3, 5))}, ["a", "b"]) is None
    # One episode per stratum and one run: nothing to resample, whatever the values.
    single = track_score(rng.random((1, 6, 1)), rng.random((1, 6, 1)), 1, "t", "m", NF)
    assert not single.spread and single.verdict == ""
    many = track_score(pooled, pooled + 1.0, 1, "t", "m", NF)
    assert many.spread and many.verdict == "better"
    assert many.difference is not None and many.difference.mean == pytest.approx(-1.0)
