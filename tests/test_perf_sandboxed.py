"""`mre-bench perf --sandboxed`: a submission's cost per episode sandboxed beside in process, on
a tiny track (the figures themselves are docs/speed.md's, measured on the 2-core machine)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from test_dataset_cli import TINY_SPEC
from typer.testing import CliRunner

from benchmark import PACKAGE_ROOT
from benchmark.cli.app import app
from benchmark.dataset import build_dataset
from benchmark.dataset.store import ENV_EXTRA
from benchmark.harness import sandbox

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        sandbox.sandbox_problem() is not None and not os.environ.get("CI"),
        reason="the sandboxed half needs the sandbox",
    ),
]


def test_it_prints_both_costs_per_track_and_the_replays_estimate(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    build_dataset(TINY_SPEC, tmp_path / TINY_SPEC.id)
    monkeypatch.setenv(ENV_EXTRA, str(tmp_path))
    folder = PACKAGE_ROOT / "baselines" / "nearest_frontier"
    args = ["perf", "--sandboxed", str(folder), "--tracks", TINY_SPEC.id, "--episodes", "3"]
    done = CliRunner().invoke(app, [*args, "--workers", "2"], env={"COLUMNS": "200"})
    assert done.exit_code == 0, done.output
    (row,) = [line for line in done.output.splitlines() if TINY_SPEC.id in line]
    cells = [c.strip() for c in row.strip("│ ").split("│")]
    assert cells[:2] == [TINY_SPEC.id, "3"]
    seconds = [float(c) for c in cells[2:8]]  # in process, CPU, sandboxed, CPU, start, workers
    assert all(s > 0 for s in seconds), seconds
    assert seconds[2] > seconds[0]  # a sandboxed episode costs more than one in process
    assert cells[8].endswith(" min")
    assert "every track's replay: about" in " ".join(done.output.split())
