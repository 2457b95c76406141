"""The top-level commands: `mre-bench episode` and `mre-bench perf`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from benchmark.cli.app import app

ROOT = Path(__file__).resolve().parents[1]
NF = str(ROOT / "baselines" / "nearest_frontier")
runner = CliRunner()


def test_episode_prints_metrics_and_writes_pictures(tmp_path: Path) -> None:
    png, gif = tmp_path / "ep.png", tmp_path / "ep.gif"
    args = ["episode", NF, "--map", "3", "--condition", "comm-80", "--png", str(png)]
    result = runner.invoke(app, [*args, "--gif", str(gif)])
    assert result.exit_code == 0, result.output
    assert "local_interactions" in result.output and "objective" in result.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert gif.read_bytes()[:6] in (b"GIF87a", b"GIF89a")


def test_episode_json_is_reproducible_and_depends_on_the_episode() -> None:
    def run(*extra: str) -> dict:
        result = runner.invoke(app, ["episode", NF, "--map", "1", "--json", *extra])
        assert result.exit_code == 0, result.output
        return json.loads(result.output)

    first, again = run("--replicate", "1"), run("--replicate", "1")
    assert first == again
    assert first["completed"] is True and first["error"] is None
    assert run("--replicate", "2")["trajectory_sha256"] != first["trajectory_sha256"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--map", "10"], "--map 10 is out of range"),
        (["--condition", "comm-90"], "unknown condition 'comm-90'"),
        (["--start", "middle"], "--start 'middle'"),
        (["--replicate", "3"], "--replicate must be in 0..2"),
        (["--split", "val"], "--split must be one of train, validation, test"),
        (["--dataset", "usar-v9"], "usar-v9"),
    ],
)
def test_episode_mistakes_are_clear_errors(args: list[str], message: str) -> None:
    result = runner.invoke(app, ["episode", NF, *args])
    assert result.exit_code == 2
    assert message in " ".join(result.output.split())
    assert "Traceback" not in result.output


def test_episode_of_a_broken_submission_names_the_file_and_field(tmp_path: Path) -> None:
    (tmp_path / "submission.toml").write_text('name = "x"\nversion = "1"\nauthors = ["a"]\n')
    # Wide, so that the path is never cut across lines (a temporary folder's depth varies).
    result = runner.invoke(app, ["episode", str(tmp_path)], env={"COLUMNS": "400"})
    assert result.exit_code == 2
    text = " ".join(result.output.split())
    assert "submission.toml" in text and "description" in text and "entry_point" in text


def test_episode_of_a_policy_that_breaks_the_interface_exits_1(tmp_path: Path) -> None:
    (tmp_path / "submission.toml").write_text(
        'name = "bad"\nversion = "1"\nauthors = ["a"]\ndescription = "d"\n'
        'entry_point = "policy:make_policy"\n'
    )
    (tmp_path / "policy.py").write_text(
        "class Bad:\n"
        "    def act(self, obs):\n"
        "        return 'north'\n"
        "def make_policy(ctx):\n"
        "    return Bad()\n"
    )
    result = runner.invoke(app, ["episode", str(tmp_path)])
    assert result.exit_code == 1
    assert "robot 0 at step 1: act() returned str, not an Action" in " ".join(result.output.split())


def test_perf_env_prints_every_environment_s_measure_in_one_table(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``perf --env`` gathers the four groups of measures (each tested where it is made) into
    one table, with the targets in its caption; the measures are stubbed here, the wiring not."""
    from benchmark.perf import batched, collectors, environment, vector
    from benchmark.perf.simulator import Rate

    asked = []
    for module, name in ((environment, "format_rates"), (batched, "batched_rates"),
                         (vector, "vector_rates"), (collectors, "collector_rates")):  # fmt: skip

        def rates(quick: bool = False, name: str = name) -> list[Rate]:
            asked.append((name, quick))
            return [Rate(f"{name} row", 1, 1000, 0.5)]

        monkeypatch.setattr(module, name, rates)
    result = runner.invoke(app, ["perf", "--env", "--quick"])
    assert result.exit_code == 0, result.output
    printed = " ".join(result.output.split())  # the table's wrapped lines as one
    assert [q for _, q in asked] == [True] * 4
    for name, _ in asked:
        assert f"{name} row" in printed
    assert "2,000" in printed and "50,000 (moves), 20,000 (directions)" in printed


@pytest.mark.slow
def test_perf_quick_prints_every_figure() -> None:
    result = runner.invoke(app, ["perf", "--quick"])
    assert result.exit_code == 0, result.output
    labels = ("random walk", "nearest frontier", "200x200", "DME-DRL", "ExplorationEnv.step",
              "World.play", "of the bare simulator", "start-up, median of 5")  # fmt: skip
    for label in labels:
        assert label in result.output
