"""Every shipped training run says which machine made it: ``training/run-K/machine.json`` beside
its log, recorded by the trainer or, for runs older than that record, written from the README
and the shipping commit and marked ``recorded: false`` with its source."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmark import PACKAGE_ROOT
from benchmark.harness.submission import read_manifest

BASELINES = PACKAGE_ROOT / "baselines"
FIELDS = {"from_episode", "cpu", "cpu_numerics", "torch", "threads"}


def shipped_runs() -> list[Path]:
    """The training folder of every run a trained baseline's manifest declares."""
    runs = []
    for manifest_path in sorted(BASELINES.glob("*/submission.toml")):
        manifest = read_manifest(manifest_path.parent)
        for dataset, numbers in (manifest.training_runs or {}).items():
            split = manifest.training_split(dataset)
            assert split is not None, f"{manifest_path}: runs for {dataset} without trained_on"
            track = split.split("/")[0]
            runs += [manifest_path.parent / track / "training" / f"run-{k}" for k in numbers]
    return runs


@pytest.mark.parametrize("run", shipped_runs(), ids=lambda p: p.relative_to(BASELINES).as_posix())
def test_every_shipped_run_names_its_machine(run: Path) -> None:
    sessions = json.loads((run / "machine.json").read_text())
    assert sessions and sessions[0]["from_episode"] == 0  # the run's first start is there
    for session in sessions:
        assert session.keys() >= FIELDS and session["cpu"], session
        if session.get("recorded") is False:
            assert "README" in session["source"] and "commit" in session["source"]
