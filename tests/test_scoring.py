"""`mre-bench score`: only complete, untampered full-protocol records are scored."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from shared_inputs import baseline_records
from typer.testing import CliRunner

from benchmark.cli.app import app
from benchmark.dataset import load_dataset
from benchmark.harness.records import EPISODES_FILE, PROVENANCE_FILE, RecordError
from benchmark.harness.runner import default_options, run_submission
from benchmark.scoring.scores import METRICS, read_scores, score, write_scores

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def records(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Full-protocol records of the two reference baselines, in a submissions-like tree: the
    leaderboard tests' own, played once a run (tests copy it before changing anything)."""
    return baseline_records(tmp_path_factory)


def copy_tree(records: Path, tmp_path: Path) -> Path:
    target = tmp_path / "subs"
    shutil.copytree(records, target)
    return target


def test_scores_are_complete_and_identical_when_re_run(records: Path) -> None:
    first, second = score(records), score(records)
    assert first.model_dump_json() == second.model_dump_json()
    assert not first.refused
    assert {e.name for e in first.entries} == {"nearest_frontier", "random_walk"}
    for entry in first.entries:
        assert [c.condition for c in entry.conditions] == [
            "comm-100",
            "comm-80",
            "comm-50",
            "comm-0",
        ]
        for cond in entry.conditions:
            assert cond.episodes == 120 and set(cond.metrics) == set(METRICS)
            steps = cond.metrics["steps"]
            assert len(steps.per_map) == 10
            assert steps.estimate.low <= steps.estimate.mean <= steps.estimate.high


def test_paired_difference_and_ranking_against_nearest_frontier(records: Path) -> None:
    scores = score(records)
    nf = next(e for e in scores.entries if e.name == "nearest_frontier")
    rw = next(e for e in scores.entries if e.name == "random_walk")
    assert all(m.vs_reference is None for c in nf.conditions for m in c.metrics.values())
    for cond in rw.conditions:
        vs = cond.metrics["steps"].vs_reference
        assert vs is not None and vs.distinguishable and vs.difference.low > 0
        # The difference is exactly the difference of the means over the same episodes.
        nf_mean = next(c for c in nf.conditions if c.condition == cond.condition)
        expected = cond.metrics["steps"].estimate.mean - nf_mean.metrics["steps"].estimate.mean
        assert vs.difference.mean == pytest.approx(expected)
    for ranking in scores.rankings:
        assert [r.name for r in ranking.rows] == ["nearest_frontier", "random_walk"]
        assert [r.rank for r in ranking.rows] == [1, 2]


def test_time_to_full_coverage_is_censored_at_t_max(records: Path) -> None:
    rw = next(e for e in score(records).entries if e.name == "random_walk")
    comm0 = next(c for c in rw.conditions if c.condition == "comm-0")
    # Random walk almost never completes: "never" counts as T_max = 300, not as missing.
    assert comm0.metrics["completion"].estimate.mean < 0.05
    assert comm0.metrics["time_to_100"].estimate.mean > 295


def test_incomplete_tampered_and_mixed_records_are_refused_with_reasons(
    records: Path, tmp_path: Path
) -> None:
    root = copy_tree(records, tmp_path)
    # Incomplete: the last episode's line removed.
    nf = root / "nearest_frontier" / "runs" / "usar-v1-test"
    lines = (nf / EPISODES_FILE).read_text().splitlines(keepends=True)
    (nf / EPISODES_FILE).write_text("".join(lines[:-1]))
    # Tampered: a digit changed inside a line.
    rw = root / "random_walk" / "runs" / "usar-v1-test"
    text = (rw / EPISODES_FILE).read_text()
    (rw / EPISODES_FILE).write_text(text.replace('"steps":300', '"steps":299', 1))
    # Mixed: a record claiming another dataset digest.
    other = root / "copy" / "runs" / "usar-v1-test"
    shutil.copytree(records / "nearest_frontier" / "runs" / "usar-v1-test", other)
    prov = json.loads((other / PROVENANCE_FILE).read_text())
    prov["dataset"]["manifest_sha256"] = "0" * 64
    (other / PROVENANCE_FILE).write_text(json.dumps(prov))
    scores = score(root)
    assert scores.entries == []
    reasons = {r.record: " ".join(r.reasons) for r in scores.refused}
    assert "1 of 480 episodes missing" in reasons["nearest_frontier/runs/usar-v1-test"]
    assert "line 1: field 'checksum'" in reasons["random_walk/runs/usar-v1-test"]
    assert "dataset manifest differs" in reasons["copy/runs/usar-v1-test"]


def test_a_subset_run_is_refused(records: Path, tmp_path: Path) -> None:
    ds = load_dataset("usar-v1")
    out = tmp_path / "subs" / "quick" / "runs" / "usar-v1-test"
    run_submission(ROOT / "baselines" / "random_walk", default_options(ds, limit=5), out)
    scores = score(tmp_path / "subs")
    assert "not the full protocol" in scores.refused[0].reasons[0]


def test_scores_file_round_trips_and_rejects_unknown_fields(records: Path, tmp_path: Path) -> None:
    scores = score(records)
    path = tmp_path / "scores.json"
    write_scores(scores, path)
    assert read_scores(path) == scores
    data = json.loads(path.read_text())
    data["entries"][0]["nickname"] = "x"
    path.write_text(json.dumps(data))
    with pytest.raises(RecordError, match="nickname"):
        read_scores(path)


def test_score_command_prints_the_ranking_and_exits_1_on_refusals(
    records: Path, tmp_path: Path
) -> None:
    runner = CliRunner()
    out = tmp_path / "scores.json"
    result = runner.invoke(app, ["score", str(records), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "nearest_frontier" in result.output and out.is_file()
    root = copy_tree(records, tmp_path)
    (root / "random_walk" / "runs" / "usar-v1-test" / EPISODES_FILE).write_text("")
    result = runner.invoke(app, ["score", str(root), "--out", str(tmp_path / "s2.json")])
    assert result.exit_code == 1
    assert "refused" in result.output and "480 of 480 episodes missing" in " ".join(
        result.output.split()
    )


def test_intervals_depend_on_the_data_not_on_call_order(records: Path) -> None:
    a = score(records)
    np.random.default_rng(123).random(10)  # unrelated draws elsewhere change nothing
    b = score(records)
    assert (
        a.entries[0].conditions[0].metrics["steps"] == b.entries[0].conditions[0].metrics["steps"]
    )


def test_failed_episodes_score_as_never_finished(records: Path, tmp_path: Path) -> None:
    # A policy that breaks the interface at step 2 of every episode: its truncated episodes
    # must not look fast.
    folder = tmp_path / "crasher"
    folder.mkdir()
    (folder / "submission.toml").write_text(
        'name = "crasher"\nversion = "1"\nauthors = ["t"]\ndescription = "d"\n'
        'entry_point = "policy:make_policy"\n'
    )
    (folder / "policy.py").write_text(
        "from benchmark.api.policy import Action\n"
        "class Crash:\n"
        "    def act(self, obs):\n"
        "        if obs.step == 2:\n"
        "            raise RuntimeError('boom')\n"
        "        return Action(move=0)\n"
        "def make_policy(ctx):\n"
        "    return Crash()\n"
    )
    root = copy_tree(records, tmp_path)
    out = root / "crasher" / "runs" / "usar-v1-test"
    summary = run_submission(folder, default_options(load_dataset("usar-v1")), out, workers=2)
    assert summary.failed == 480
    entry = next(e for e in score(root).entries if e.name == "crasher")
    for cond in entry.conditions:
        assert cond.failed == 120
        assert cond.metrics["steps"].estimate.mean == 300  # T_max, not the 1 step played
        assert cond.metrics["completion"].estimate.mean == 0
        assert cond.metrics["time_to_50"].estimate.mean == 300
