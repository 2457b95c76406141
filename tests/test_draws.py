"""Every resampling draws from its episodes: the same episodes give the same interval, whoever
played them and wherever the interval is computed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from shared_inputs import baseline_records
from training_run_records import NAME, relabel, seeded_code

from benchmark.dataset import load_dataset
from benchmark.scoring.draws import (
    condition_keys,
    dataset_rng,
    episodes_rng,
    episodes_seed,
    full_protocol_rng,
)
from benchmark.scoring.scores import score

KEYS = [("test", 0, "comm-0", "top-left", 0), ("test", 0, "comm-0", "top-left", 1),
        ("test", 1, "comm-0", "top-left", 0)]  # fmt: skip


def test_the_seed_is_the_episodes_and_the_dataset_not_their_order() -> None:
    seed = episodes_seed("usar-v1", "ab" * 32, KEYS)
    assert episodes_seed("usar-v1", "ab" * 32, KEYS[::-1]) == seed
    assert episodes_seed("usar-v1", "ab" * 32, KEYS[:2]) != seed
    assert episodes_seed("usar-v1", "cd" * 32, KEYS) != seed
    assert episodes_seed("usar-v2", "ab" * 32, KEYS) != seed
    a = episodes_rng("usar-v1", "ab" * 32, KEYS).integers(0, 1 << 30, 4)
    b = episodes_rng("usar-v1", "ab" * 32, list(reversed(KEYS))).integers(0, 1 << 30, 4)
    assert a.tolist() == b.tolist()
    with pytest.raises(ValueError, match="no episodes"):
        episodes_seed("usar-v1", "ab" * 32, [])


def test_a_full_protocol_condition_s_keys_are_the_ones_a_record_holds() -> None:
    ds = load_dataset("usar-v1")
    keys = condition_keys(ds, "test", ["comm-0"])
    assert len(keys) == 120 and {k[2] for k in keys} == {"comm-0"}
    assert [k[1] for k in keys] == sorted(k[1] for k in keys)  # map by map
    ds_draw = dataset_rng(ds, "test", ["comm-0"]).integers(0, 1 << 30, 4)
    by_keys = episodes_rng(ds.id, ds.manifest_sha256(), keys).integers(0, 1 << 30, 4)
    assert ds_draw.tolist() == by_keys.tolist()
    by_id = full_protocol_rng("usar-v1", "test", ["comm-0"]).integers(0, 1 << 30, 4)
    assert by_id.tolist() == by_keys.tolist()


@pytest.mark.slow  # scores two 480-episode records and a copy: about 10 s
def test_two_methods_that_played_identical_episodes_get_identical_intervals(
    tmp_path_factory: pytest.TempPathFactory, tmp_path: Path
) -> None:
    import shutil

    records = baseline_records(tmp_path_factory)
    subs = Path(shutil.copytree(records, tmp_path / "subs"))
    code = seeded_code(tmp_path / "code", [1])
    source = records / "nearest_frontier" / "runs" / "usar-v1-test"
    relabel(source, subs / NAME / "runs" / "usar-v1-test", code, None)
    scores = score(subs)
    assert not scores.refused
    by_name = {e.name: e for e in scores.entries}
    twin, nf = by_name[NAME], by_name["nearest_frontier"]
    for mine, theirs in zip(twin.conditions, nf.conditions, strict=True):
        assert mine.coverage_by_distance == theirs.coverage_by_distance
        for metric, m in mine.metrics.items():
            t = theirs.metrics[metric]
            assert (m.estimate, m.runs, m.per_map) == (t.estimate, t.runs, t.per_map)
            assert m.vs_reference is not None
            d = m.vs_reference.difference
            assert (d.mean, d.low, d.high) == (0, 0, 0)
    for ranking in scores.rankings:
        rows = {r.name: r for r in ranking.rows}
        assert (rows[NAME].mean, rows[NAME].low, rows[NAME].high) == (
            rows["nearest_frontier"].mean, rows["nearest_frontier"].low,
            rows["nearest_frontier"].high,
        )  # fmt: skip
        cond = next(c for c in nf.conditions if c.condition == ranking.condition)
        est = cond.metrics["steps"].estimate
        assert (rows[NAME].low, rows[NAME].high) == (est.low, est.high)
    assert np.isfinite([r.low for ranking in scores.rankings for r in ranking.rows]).all()
