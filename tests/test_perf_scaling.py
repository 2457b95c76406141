"""`mre-bench perf --scaling`: every classic baseline's cost by map size, its table and figure.

Tiny maps and a few team-steps: the tests check what is measured and written, never how fast.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from benchmark.cli.app import app
from benchmark.perf import scaling as sc

ROOT = Path(__file__).resolve().parents[1]
CLASSIC = ["market", "minpos", "nearest_frontier", "planning", "random_frontier", "random_walk",
           "utility"]  # fmt: skip
SIZES = (12, 16)
STEPS = 6


@pytest.fixture(scope="module")
def points() -> list[sc.ScalingPoint]:
    return sc.measure_scaling(sc.classic_baselines(ROOT / "baselines"), SIZES, STEPS)


def test_every_classic_baseline_and_no_learned_one_is_measured() -> None:
    assert [p.name for p in sc.classic_baselines(ROOT / "baselines")] == CLASSIC


def test_one_point_per_baseline_and_size_within_the_step_budget(
    points: list[sc.ScalingPoint],
) -> None:
    assert [(p.baseline, p.side) for p in points] == [(b, s) for b in CLASSIC for s in SIZES]
    assert all(0 < p.team_steps <= STEPS and p.seconds > 0 for p in points)
    # Random walk never explores a map in 6 steps: its episodes are cut at the budget exactly.
    assert {p.team_steps for p in points if p.baseline == "random_walk"} == {STEPS}
    assert {p.repeats for p in points} == {sc.SMALL_REPEATS}


def test_a_sizes_episode_depends_on_the_seed_and_size_only() -> None:
    alone = sc.scaling_spec(16, STEPS)
    sc.scaling_spec(12, STEPS)  # another size drawn in between changes nothing
    assert np.array_equal(sc.scaling_spec(16, STEPS).grid, alone.grid)
    assert alone.grid.shape == (16, 16) and alone.rules.t_max == STEPS
    assert not np.array_equal(sc.scaling_spec(16, STEPS, seed=1).grid, alone.grid)


def test_growth_exponent_is_the_log_log_slope_of_cost_per_step() -> None:
    def point(side: int, seconds: float) -> sc.ScalingPoint:
        return sc.ScalingPoint("m", side, 100, seconds, 1)

    # Cost per step x4 when the side doubles: k = 2.
    assert sc.growth_exponent([point(20, 1.0), point(40, 4.0), point(80, 16.0)]) == pytest.approx(2)
    with pytest.raises(ValueError, match="two map sizes"):
        sc.growth_exponent([point(20, 1.0)])


def test_the_table_and_the_figure_are_written(
    points: list[sc.ScalingPoint], tmp_path: Path
) -> None:
    paths = sc.write_scaling(points, STEPS, sc.SEED, tmp_path)
    assert [p.name for p in paths] == ["scaling.csv", "scaling.json", "scaling.png"]
    with (tmp_path / "scaling.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == sc.CSV_COLUMNS and len(rows) == len(CLASSIC) * len(SIZES)
    assert [(r["baseline"], int(r["side"])) for r in rows] == [(p.baseline, p.side) for p in points]
    document = json.loads((tmp_path / "scaling.json").read_text())
    assert document["step_budget"] == STEPS and document["seed"] == sc.SEED
    assert document["condition"] == "comm-80"
    assert sorted(document["growth_exponent"]) == CLASSIC
    assert len(document["points"]) == len(points)
    assert (tmp_path / "scaling.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_perf_scaling_quick_prints_the_table_and_writes_the_files(tmp_path: Path) -> None:
    result = CliRunner().invoke(
        app, ["perf", "--scaling", "--quick", "--steps", "4", "--out", str(tmp_path)]
    )
    assert result.exit_code == 0, result.output
    assert "first 4 team-steps" in result.output and "50x50" in result.output
    for name in CLASSIC:
        assert name in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scaling.csv", "scaling.json",
                                                          "scaling.png"]  # fmt: skip
    document = json.loads((tmp_path / "scaling.json").read_text())
    assert {p["side"] for p in document["points"]} == {20, 50}
    assert all(p["team_steps"] <= 4 for p in document["points"])
