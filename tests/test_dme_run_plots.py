"""`mre-bench train-runs`: training runs side by side; the selected and last checkpoints, window
means of the losses, and a clear refusal of folders that are not runs."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from typer.testing import CliRunner

from benchmark.cli.app import app
from benchmark.dme_drl.run_plots import summarise
from benchmark.dme_drl.selection import Checkpoint, append
from benchmark.dme_drl.train import LOG_FIELDS

WIDE = {"COLUMNS": "400"}  # messages and tables unwrapped


def _run(folder: Path, episodes: int, critic: float, validation: list[float] | None) -> Path:
    """A run whose critic loss is ``critic`` plus the episode's tenth, from episode 2 on."""
    folder.mkdir(parents=True)
    with (folder / "log.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, LOG_FIELDS, lineterminator="\n")
        writer.writeheader()
        for e in range(episodes):
            learning = e >= 2
            writer.writerow({
                "episode": e, "map": 0, "condition": "comm-100", "start": "top-left",
                "steps": 100 + e, "completed": 1, "coverage": 1.0, "team_reward": -e,
                "distance": 10.0, "decisions": 5, "transitions": 5, "updates": int(learning),
                "actor_loss": e if learning else "",
                "critic_loss": critic + e / 10 if learning else "",
            })  # fmt: skip
    for i, steps in enumerate(validation or []):
        append(folder / "selection.csv", Checkpoint(2 * (i + 1), 4, steps, 1.0, 1.0))
    return folder


def test_summary_picks_the_rules_checkpoint_and_averages_windows(tmp_path: Path) -> None:
    s = summarise(_run(tmp_path / "a", 6, 1.0, [90.0, 80.0, 80.0]), "a", window=3)
    assert s.episodes == 6
    assert s.selected is not None and s.selected.episode == 4  # the earlier of the tied two
    assert s.last is not None and s.last.episode == 6
    assert s.critic_loss == pytest.approx([1.2, 1.4])  # window 0-2 has only episode 2's loss
    assert s.steps == [101.0, 104.0]


def test_cli_prints_every_run_and_draws_the_figure(tmp_path: Path) -> None:
    a = _run(tmp_path / "a", 6, 1.0, [90.0, 80.0, 120.0])
    b = _run(tmp_path / "b", 6, 5.0, None)
    figure = tmp_path / "fig" / "runs.svg"
    result = CliRunner().invoke(app, ["train-runs", str(a), str(b), "--label", "seed0",
                                      "--label", "big-buffer", "--window", "3",
                                      "--figure", str(figure)], env=WIDE)  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "seed0" in result.output and "big-buffer" in result.output
    assert "1.500" in result.output  # last (120) over selected (80)
    assert "no selection" in result.output
    # A row per window, a column per run: episodes 0-2's critic losses of a and b on one line.
    assert any(
        [cell.strip() for cell in line.split("│")[1:4]] == ["0-2", "1.20", "5.20"]
        for line in result.output.splitlines()
    ), result.output
    assert figure.read_text().lstrip().startswith("<?xml")


def test_cli_refuses_what_is_not_a_run_naming_it(tmp_path: Path) -> None:
    a = _run(tmp_path / "a", 4, 1.0, None)
    empty = tmp_path / "empty"
    empty.mkdir()
    runner = CliRunner(env=WIDE)
    result = runner.invoke(app, ["train-runs", str(a), str(empty)])
    assert result.exit_code == 2 and f"{empty}: not a training run (no log.csv)" in result.output
    result = runner.invoke(app, ["train-runs", str(a), "--label", "x", "--label", "y"])
    assert result.exit_code == 2 and "--label given 2 times for 1 runs" in result.output
    result = runner.invoke(app, ["train-runs", str(a), "--figure", str(tmp_path / "f.jpg")])
    assert result.exit_code == 2 and "write a .png or a .svg" in result.output
    (a / "selection.csv").write_text("episode,steps\n50,abc\n")
    result = runner.invoke(app, ["train-runs", str(a)])
    assert result.exit_code == 2 and "not a selection log" in result.output
