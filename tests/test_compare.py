"""`mre-bench compare`: two real run folders paired over the episodes they share, whatever their
subset or completeness; refusals name both folders and why; the same records give the same bytes."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from shared_inputs import REFERENCE_BASELINES, baseline_records
from typer.testing import CliRunner

from benchmark.cli.app import app
from benchmark.dataset import load_dataset
from benchmark.harness.records import EPISODES_FILE, PROVENANCE_FILE, read_episodes
from benchmark.harness.runner import default_options, run_submission
from benchmark.scoring.compare import (
    OVERALL,
    CompareError,
    Comparison,
    GroupComparison,
    compare,
)
from benchmark.scoring.scores import METRICS, score
from benchmark.scoring.stats import strata_mean_ci

ROOT = Path(__file__).resolve().parents[1]
NF, RW = ROOT / "baselines" / "nearest_frontier", ROOT / "baselines" / "random_walk"
runner = CliRunner()


def play(code: Path, out: Path, dataset: str = "usar-v1", split: str = "test", **changes) -> Path:
    options = default_options(load_dataset(dataset), split, **changes)
    run_submission(code, options, out)
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Small real runs; tests copy one before changing it. In canonical order the first 12
    episodes are map 0 under comm-100, the next 12 map 0 under comm-80."""
    base = tmp_path_factory.mktemp("runs")
    return {
        "nf30": play(NF, base / "nf30", limit=30),
        "rw20": play(RW, base / "rw20", limit=20),
        "nf-comm100": play(NF, base / "nf-comm100", conditions=["comm-100"], maps=[0]),
    }


def copy(run: Path, where: Path) -> Path:
    return Path(shutil.copytree(run, where / run.name))


def group(result: Comparison, condition: str) -> GroupComparison:
    return next(g for g in result.groups if g.condition == condition)


def cli(*args: str | Path) -> tuple[int, str]:
    result = runner.invoke(app, ["compare", *map(str, args)], env={"COLUMNS": "400"})
    return result.exit_code, " ".join(result.output.split())


def steps(lines: list) -> list[float]:
    return [float(line.metrics.steps) for line in lines]


# ------------------------------------------------------------------------------ results


def test_sign_convention_nearest_frontier_beats_random_walk_on_steps(runs: dict) -> None:
    ab = compare(runs["nf30"], runs["rw20"])
    ba = compare(runs["rw20"], runs["nf30"])
    for g_ab, g_ba in zip(ab.groups, ba.groups, strict=True):
        s = g_ab.metrics[0]
        assert s.metric == "steps" and not s.higher_is_better
        assert s.difference.high < 0 and s.mean_a < s.mean_b  # fewer steps: A (NF) better
        assert s.a_better > 0.9
        objective = next(m for m in g_ab.metrics if m.metric == "objective")
        assert objective.higher_is_better and objective.difference.low > 0
        for m, r in zip(g_ab.metrics, g_ba.metrics, strict=True):  # B - A is minus A - B
            assert (r.mean_a, r.mean_b) == (m.mean_b, m.mean_a)
            assert r.difference.mean == pytest.approx(-m.difference.mean)
            assert (r.difference.low, r.difference.high) == pytest.approx(
                (-m.difference.high, -m.difference.low)
            )
            assert r.a_better == pytest.approx(1 - m.a_better - m.tied)


def test_a_run_compared_with_itself_differs_by_zero(runs: dict) -> None:
    result = compare(runs["nf30"], runs["nf30"])
    assert result.shared == result.a.recorded == 30
    for g in result.groups:
        for m in g.metrics:
            assert (m.difference.mean, m.difference.low, m.difference.high) == (0, 0, 0)
            assert (m.a_better, m.tied, m.mean_a) == (0, 1, m.mean_b)


def test_runs_of_different_episode_sets_compare_on_the_intersection(runs: dict) -> None:
    result = compare(runs["nf30"], runs["rw20"])
    assert (result.a.recorded, result.b.recorded, result.shared) == (30, 20, 20)
    assert [(g.condition, g.episodes, g.maps) for g in result.groups] == [
        ("comm-100", 12, 1), ("comm-80", 8, 1), (OVERALL, 20, 1),
    ]  # fmt: skip
    nf, _ = read_episodes(runs["nf30"])
    rw, _ = read_episodes(runs["rw20"])
    overall = group(result, OVERALL).metrics[0]
    assert overall.mean_a == pytest.approx(np.mean(steps(nf[:20])))  # A's 10 others left out
    assert overall.mean_b == pytest.approx(np.mean(steps(rw)))
    comm80 = group(result, "comm-80").metrics[0]
    assert comm80.mean_a == pytest.approx(np.mean(steps(nf[12:20])))


def test_an_interrupted_run_with_a_torn_last_line_compares_what_it_recorded(
    runs: dict, tmp_path: Path
) -> None:
    torn = copy(runs["nf30"], tmp_path)
    lines = (torn / EPISODES_FILE).read_bytes().splitlines(keepends=True)
    (torn / EPISODES_FILE).write_bytes(b"".join(lines[:15]) + lines[15][:100])  # killed mid-write
    result = compare(torn, runs["rw20"])
    assert result.a.torn_tail and not result.b.torn_tail
    assert (result.a.recorded, result.a.selected, result.shared) == (15, 30, 15)
    assert [(g.condition, g.episodes) for g in result.groups] == [
        ("comm-100", 12), ("comm-80", 3), (OVERALL, 15),
    ]  # fmt: skip
    code, out = cli(torn, runs["rw20"])
    assert code == 0, out
    assert "15 of 30 episodes (partial; its cut-short last line left out)" in out
    assert "20 of 20 episodes (complete)" in out


def test_maps_with_unequal_shared_episodes_keep_their_weight(runs: dict, tmp_path: Path) -> None:
    partial = play(NF, tmp_path / "nf", conditions=["comm-80"], maps=[0, 1], limit=18)
    full = play(RW, tmp_path / "rw", conditions=["comm-80"], maps=[0, 1])
    result = compare(partial, full)
    g = group(result, "comm-80")
    assert (result.shared, g.episodes, g.maps) == (18, 18, 2)  # 12 on map 0, 6 on map 1
    s = g.metrics[0]
    assert s.difference.low <= s.difference.mean <= s.difference.high < 0
    # No spread within a map: a resample that keeps each map's weight can only give the mean.
    flat = strata_mean_ci([np.full(12, 1.0), np.full(6, 4.0)], np.random.default_rng(0))
    assert (flat.mean, flat.low, flat.high) == pytest.approx((2.0, 2.0, 2.0))


@pytest.mark.slow  # 480-episode records, scored both ways: 10 s
def test_full_records_agree_with_the_scores_paired_difference(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    records = baseline_records(tmp_path_factory)
    nf, rw = (records / name / "runs" / "usar-v1-test" for name in REFERENCE_BASELINES)
    result = compare(rw, nf)
    entry = next(e for e in score(records).entries if e.name == "random_walk")
    assert [g.condition for g in result.groups] == [c.condition for c in entry.conditions] + [
        OVERALL
    ]
    for cond in entry.conditions:
        g = group(result, cond.condition)
        assert g.episodes == cond.episodes and g.maps == 10
        for m in g.metrics:
            scored = cond.metrics[m.metric]
            vs = scored.vs_reference
            assert vs is not None
            assert m.mean_a == pytest.approx(scored.estimate.mean)
            assert m.difference.mean == pytest.approx(vs.difference.mean)
            assert (m.a_better, m.tied) == pytest.approx((vs.won, vs.tied))
            # One comparison, one interval: both draw from the condition's episodes.
            assert (m.difference.low, m.difference.high) == (vs.difference.low, vs.difference.high)


# ------------------------------------------------------------------------------ output


def test_output_is_identical_when_run_again_and_json_matches_the_table(
    runs: dict, tmp_path: Path
) -> None:
    first, again = tmp_path / "first.json", tmp_path / "again.json"
    code, out = cli(runs["nf30"], runs["rw20"], "--json", first)
    code2, out2 = cli(runs["nf30"], runs["rw20"], "--json", again)
    assert code == code2 == 0, out
    assert first.read_bytes() == again.read_bytes()
    assert out.replace(str(first), "") == out2.replace(str(again), "")
    data = json.loads(first.read_text())
    assert data["compare_version"] == 2 and data["difference"] == "A - B"
    assert "episode keys" in data["draws"]
    assert set(data["metrics"]) == set(METRICS)
    assert (data["a"]["name"], data["b"]["name"]) == ("nearest_frontier", "random_walk")
    assert data["shared"] == 20
    steps80 = data["groups"][1]["metrics"]["steps"]
    assert data["groups"][1]["condition"] == "comm-80"
    assert steps80["distinguishable"] and steps80["difference"]["high"] < 0
    assert "comm-80: 8 shared episodes on 1 map" in out
    d = steps80["difference"]
    row = f"steps ↓ {steps80['mean_a']:.1f} {steps80['mean_b']:.1f} {d['mean']:+.1f}"
    assert f"{row} [{d['low']:+.1f}, {d['high']:+.1f}]" in out


def test_an_interval_does_not_depend_on_the_other_conditions_compared(runs: dict) -> None:
    both = compare(runs["nf30"], runs["rw20"])
    one = compare(runs["nf-comm100"], runs["rw20"])
    assert [g.condition for g in one.groups] == ["comm-100", OVERALL]
    assert group(one, "comm-100") == group(both, "comm-100")
    # Other episodes, other draws: the overall groups (30 and 12 episodes) resample differently.
    assert group(one, OVERALL) != group(both, OVERALL)


def test_the_order_episodes_were_recorded_in_does_not_change_an_interval(
    runs: dict, tmp_path: Path
) -> None:
    shuffled = copy(runs["nf30"], tmp_path)
    lines = (shuffled / EPISODES_FILE).read_bytes().splitlines(keepends=True)
    (shuffled / EPISODES_FILE).write_bytes(b"".join(lines[::-1]))
    assert compare(shuffled, runs["rw20"]).groups == compare(runs["nf30"], runs["rw20"]).groups


# ------------------------------------------------------------------------------ refusals


def refused(a: Path, b: Path) -> str:
    """The command's error for comparing ``a`` with ``b``: exit 2, both folders named."""
    code, out = cli(a, b)
    assert code == 2, out
    assert f"error: cannot compare {a} with {b}:" in out
    assert "Traceback" not in out
    with pytest.raises(CompareError):
        compare(a, b)
    return out


def test_a_folder_that_is_not_a_run_folder_is_refused_naming_the_missing_file(
    runs: dict, tmp_path: Path
) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    assert f"{empty / PROVENANCE_FILE}: missing; not a run folder" in refused(runs["nf30"], empty)
    lone = copy(runs["rw20"], tmp_path)
    (lone / EPISODES_FILE).unlink()
    out = refused(lone, runs["nf30"])
    assert f"{lone / EPISODES_FILE}: missing; the run recorded no episode" in out
    assert f"{tmp_path / 'nowhere'}: not a folder" in refused(runs["nf30"], tmp_path / "nowhere")


def test_runs_of_other_datasets_or_protocols_are_refused(runs: dict, tmp_path: Path) -> None:
    floorplan = play(NF, tmp_path / "fp", dataset="floorplan-v1", limit=1)
    out = refused(runs["nf30"], floorplan)
    assert "different datasets: usar-v1 in A, floorplan-v1 in B" in out
    for field, value, what in [
        (("dataset", "manifest_sha256"), "0" * 64, "different dataset manifests"),
        (("protocol_version",), "v0", "different protocol versions: v1 in A, v0 in B"),
    ]:
        changed = copy(runs["rw20"], tmp_path / field[-1])
        prov = json.loads((changed / PROVENANCE_FILE).read_text())
        holder = prov
        for key in field[:-1]:
            holder = holder[key]
        holder[field[-1]] = value
        (changed / PROVENANCE_FILE).write_text(json.dumps(prov))
        assert what in refused(runs["nf30"], changed)


def test_runs_sharing_no_episode_are_refused_saying_what_each_holds(
    runs: dict, tmp_path: Path
) -> None:
    train = play(NF, tmp_path / "train", split="train", limit=2)
    out = refused(train, runs["rw20"])
    assert "no shared episodes (A: 2 episodes of split train, B: 20 of split test)" in out
    other_map = play(RW, tmp_path / "map9", maps=[9], limit=2)
    assert "no shared episodes" in refused(runs["nf30"], other_map)


def test_tampered_records_are_refused_by_the_projects_own_checks(
    runs: dict, tmp_path: Path
) -> None:
    edited = copy(runs["rw20"], tmp_path / "edited")
    text = (edited / EPISODES_FILE).read_text().splitlines(keepends=True)
    text[3] = text[3].replace('"replicate":0', '"replicate":1', 1)  # not resealed
    (edited / EPISODES_FILE).write_text("".join(text))
    out = refused(runs["nf30"], edited)
    assert f"{edited / EPISODES_FILE}: line 4: field 'checksum' does not match the line" in out

    resealed = copy(runs["rw20"], tmp_path / "resealed")
    lines, _ = read_episodes(resealed)
    lines[2] = lines[2].model_copy(
        update={"metrics": dataclasses.replace(lines[2].metrics, steps=lines[2].metrics.steps - 1)}
    )
    (resealed / EPISODES_FILE).write_text("".join(line.to_line() for line in lines))
    out = refused(resealed, runs["nf30"])
    assert "1 of 20 episodes disagree with their recorded trajectories (first: line 3" in out

    unasked = copy(runs["nf30"], tmp_path / "unasked")
    prov = json.loads((unasked / PROVENANCE_FILE).read_text())
    prov["options"]["limit"] = 10  # the record holds 30 episodes, the options select 10
    (unasked / PROVENANCE_FILE).write_text(json.dumps(prov))
    out = refused(unasked, runs["rw20"])
    assert f"{unasked / EPISODES_FILE}: line 11, episode" in out and "options select" in out


def test_the_command_s_help_and_argument_errors_load_no_library() -> None:
    from test_startup import HEAVY, _loaded, _too_heavy

    for argv in (["compare", "--help"], ["compare", "only-one-folder"]):
        modules = _loaded(
            f"sys.argv = ['mre-bench', *{argv!r}]\nfrom benchmark.cli import main\nmain()"
        )
        assert "benchmark.cli.compare" in modules
        assert _too_heavy(modules, HEAVY) == []
