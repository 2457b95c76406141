"""The validation splits of usar-v2 and floorplan-v2: carved from v1's training maps, the test
split v1's byte for byte, schedules of their own, and every command that takes a split takes it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from benchmark.api.protocol import PROTOCOL_VERSION
from benchmark.cli.app import app
from benchmark.dataset import (
    USAR_V1,
    DatasetError,
    DatasetSpec,
    datasets_root,
    load_dataset,
)
from benchmark.envs import mre_exploration_v1

runner = CliRunner()
PAIRS = [("usar-v1", "usar-v2"), ("floorplan-v1", "floorplan-v2")]


def _map_bytes(dataset: str, split: str, index: int) -> bytes:
    ds = load_dataset(dataset)
    return (datasets_root() / dataset / ds.record(split, index).path).read_bytes()


@pytest.mark.parametrize(("v1", "v2"), PAIRS)
def test_the_test_split_and_its_schedules_are_v1s_byte_for_byte(v1: str, v2: str) -> None:
    old, new = load_dataset(v1), load_dataset(v2)
    assert new.split_size("test") == old.split_size("test")
    for i in range(old.split_size("test")):
        assert _map_bytes(v2, "test", i) == _map_bytes(v1, "test", i)
    tests = {k: v for k, v in old.manifest.schedules.items() if k.startswith("test/")}
    assert tests and tests == {k: v for k, v in new.manifest.schedules.items() if k in tests}
    assert new.episode_keys("test") == old.episode_keys("test")


@pytest.mark.parametrize(("v1", "v2"), PAIRS)
def test_validation_is_carved_from_the_last_training_maps(v1: str, v2: str) -> None:
    old, new = load_dataset(v1), load_dataset(v2)
    n_val, n_train = new.split_size("validation"), new.split_size("train")
    assert n_val == 10 and n_train + n_val == old.split_size("train")
    for i in range(n_train):
        assert _map_bytes(v2, "train", i) == _map_bytes(v1, "train", i)
    for j in range(n_val):
        assert _map_bytes(v2, "validation", j) == _map_bytes(v1, "train", n_train + j)
    # Same grids, schedules of their own: a validation episode is not a training episode.
    schedules = new.manifest.schedules
    val = [k for k in schedules if k.startswith("validation/")]
    assert len(val) == new.n_episodes("validation") == len(new.episode_keys("validation"))
    for key in val[:: len(val) // 20]:
        j = int(key.split("/")[1])
        twin = f"train/{n_train + j:03d}/" + key.split("/", 2)[2]
        assert schedules[key] != old.manifest.schedules[twin]
    assert {m.split for m in new.manifest.maps} == {"train", "validation", "test"}


def test_a_v1_manifest_has_no_validation_field_and_v2_names_it() -> None:
    v1 = json.loads((datasets_root() / "usar-v1" / "manifest.json").read_text())
    v2 = json.loads((datasets_root() / "usar-v2" / "manifest.json").read_text())
    assert "validation" not in v1 and load_dataset("usar-v1").split_size("validation") == 0
    assert v2["validation"] == 10 and v2["id"] == "usar-v2" and v2["version"] == 2


def test_a_validation_split_must_leave_training_maps() -> None:
    fields = {name: getattr(USAR_V1, name) for name in DatasetSpec.model_fields}
    with pytest.raises(ValueError, match="'validation' \\(100\\) must leave training maps"):
        DatasetSpec(**{**fields, "validation": 100})
    assert DatasetSpec(**{**fields, "validation": 99}).split_size("train") == 1
    assert USAR_V1.protocol == PROTOCOL_VERSION


def test_an_unknown_split_names_the_three() -> None:
    with pytest.raises(DatasetError, match="'train', 'validation', 'test'"):
        load_dataset("usar-v2").split_size("dev")


def test_run_and_compare_take_the_validation_split(tmp_path: Path) -> None:
    out = tmp_path / "nf"
    args = ["run", "baselines/nearest_frontier", "--dataset", "usar-v2", "--split", "validation"]
    result = runner.invoke(app, [*args, "--limit", "3", "--workers", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    lines = [json.loads(s) for s in (out / "episodes.jsonl").read_text().splitlines()]
    assert [(e["split"], e["map"]) for e in lines] == [("validation", 0)] * 3
    result = runner.invoke(app, ["compare", str(out), str(out)])
    assert result.exit_code == 0, result.output
    assert "validation" in result.output


def test_the_environment_draws_validation_episodes() -> None:
    env = mre_exploration_v1.parallel_env(dataset="usar-v2", split="validation")
    env.reset(seed=3, options={"map": 9})
    grid = load_dataset("usar-v2").map("validation", 9)
    assert env.spec is not None and env.key is not None
    assert env.key.split == "validation" and (env.spec.grid == grid).all()
    with pytest.raises(DatasetError):
        env.reset(options={"map": 10})
