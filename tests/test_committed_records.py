"""The run records committed under submissions/ are complete, current, and replay exactly.

A change to the simulator, a dataset or a baseline that alters results makes this fail: the
records are then regenerated (`mre-bench run baselines/<name>`), never edited.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmark import PACKAGE_ROOT
from benchmark.harness.verify import verify_run

RECORDS = sorted(p.parent for p in (PACKAGE_ROOT / "submissions").glob("*/runs/*/provenance.json"))


def test_every_bundled_baseline_has_a_full_test_record() -> None:
    baselines = sorted(
        p.parent.name for p in (PACKAGE_ROOT / "baselines").glob("*/submission.toml")
    )
    recorded = {p.parents[1].name for p in RECORDS if p.name == "usar-v1-test"}
    assert set(baselines) <= recorded, f"no usar-v1 test record for {set(baselines) - recorded}"


def test_every_baseline_meant_for_floorplan_has_a_full_floorplan_record() -> None:
    from benchmark.harness.submission import read_manifest

    # Trained methods bring weights per track (trained_on says which); the rest run anywhere.
    meant = {
        p.parent.name
        for p in (PACKAGE_ROOT / "baselines").glob("*/submission.toml")
        if read_manifest(p.parent).meant_for("floorplan-v1")
    }
    recorded = {p.parents[1].name for p in RECORDS if p.name == "floorplan-v1-test"}
    assert meant <= recorded, f"no floorplan-v1 test record for {meant - recorded}"


@pytest.mark.parametrize("record", RECORDS, ids=[str(p.relative_to(PACKAGE_ROOT)) for p in RECORDS])
def test_committed_record_verifies(record: Path) -> None:
    verdict = verify_run(record, sample=4, nonce=bytes(16))
    assert verdict.ok, "\n".join(verdict.problems)
    assert verdict.checked == 4


def test_committed_scores_are_those_of_the_committed_records() -> None:
    from benchmark.scoring.scores import read_scores, score

    committed = read_scores(PACKAGE_ROOT / "leaderboard" / "scores.json")
    assert committed == score(PACKAGE_ROOT / "submissions"), (
        "leaderboard/scores.json is stale: run `mre-bench score submissions/`"
    )
