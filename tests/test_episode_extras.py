"""The extras recorded for figures (goals, messages, each robot's map per step) and the
`mre-bench episode` options that draw them: exact, and never part of a record."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from benchmark.api.policy import Action, Observation, PolicyFactory, RobotContext
from benchmark.cli.app import app
from benchmark.dataset import load_dataset
from benchmark.harness.submission import load_submission
from benchmark.sim.episode import EpisodeResult, EpisodeSpec, run_episode
from benchmark.sim.extras import NO_GOAL
from benchmark.sim.maps import UNKNOWN
from benchmark.sim.schedule import EpisodeKey

ROOT = Path(__file__).resolve().parents[1]
MARKET = ROOT / "baselines" / "market"
runner = CliRunner()


def _recording(factory: PolicyFactory, log: list[tuple[int, int, Any]]) -> PolicyFactory:
    """The factory's policies, each answer logged as (step, robot, action)."""

    class Logged:
        def __init__(self, ctx: RobotContext) -> None:
            self.robot = ctx.robot
            self.inner = factory(ctx)

        def act(self, obs: Observation) -> Any:
            action = self.inner.act(obs)
            log.append((obs.step, self.robot, action))
            return action

    return Logged


@pytest.fixture(scope="module")
def spec() -> EpisodeSpec:
    """usar-v1 test map 3 under comm-80: market's robots meet, talk and keep their own maps."""
    return load_dataset("usar-v1").episode(EpisodeKey("test", 3, 1, 0, 0))


@pytest.fixture(scope="module")
def logged(spec: EpisodeSpec) -> tuple[EpisodeResult, list[tuple[int, int, Any]]]:
    log: list[tuple[int, int, Any]] = []
    factory = _recording(load_submission(MARKET).factory, log)
    return run_episode(factory, spec, record_maps=True), log


def test_extras_come_only_with_maps_and_change_no_record(spec: EpisodeSpec, logged) -> None:
    recorded, _ = logged
    plain = run_episode(load_submission(MARKET).factory, spec)
    assert plain.extras is None
    assert recorded.extras is not None
    assert recorded.trajectory.digest() == plain.trajectory.digest()
    assert recorded.trajectory.to_compact() == plain.trajectory.to_compact()


def test_each_robots_map_per_step_agrees_with_the_team_and_the_end(
    spec: EpisodeSpec, logged
) -> None:
    result, _ = logged
    extras, frames = result.extras, result.known_frames
    assert extras is not None and frames is not None and result.final_maps is not None
    s = len(result.trajectory.known)
    assert extras.n_steps == s
    assert np.array_equal(extras.robot_maps(spec.grid, s - 1), result.final_maps)
    for t in range(s):
        maps = extras.robot_maps(spec.grid, t)
        # The team's known area is the union of the robots' own maps after every step.
        assert np.array_equal((maps != UNKNOWN).any(axis=0), frames[t]), t
    # Under comm-80 the robots' own maps diverge: at some step one knows what another does not.
    middle = extras.robot_maps(spec.grid, s // 2)
    assert any(not np.array_equal(middle[0], own) for own in middle[1:])
    with pytest.raises(ValueError, match="outside the recorded steps"):
        extras.robot_maps(spec.grid, s)


def test_goals_are_those_the_robots_asked_for(logged) -> None:
    result, log = logged
    extras = result.extras
    assert extras is not None
    asked = {(step, robot): action.goal for step, robot, action in log}
    assert (extras.goals[0] == NO_GOAL).all()  # placement: nobody acts
    for (step, robot), goal in asked.items():
        assert extras.goal(step, robot) == goal
    assert any(goal is not None for goal in asked.values())


def test_messages_are_those_delivered_over_exchanged_links(logged) -> None:
    result, log = logged
    extras, traj = result.extras, result.trajectory
    assert extras is not None
    sent = {(step, robot) for step, robot, a in log if isinstance(a, Action) and a.message}
    pairs = [(0, 1), (0, 2), (1, 2)]
    expected = np.zeros_like(extras.received)
    for t in range(1, len(traj.known)):
        for p, (i, j) in enumerate(pairs):
            if (int(traj.exchanged[t]) >> p) & 1:
                expected[t, j, i] = (t, i) in sent
                expected[t, i, j] = (t, j) in sent
    assert np.array_equal(extras.received, expected)
    assert np.array_equal(extras.received.sum(axis=(1, 2)), traj.messages)
    assert extras.received.any()


# ------------------------------------------------------------------------------------ command


def test_episode_titles_name_every_field(tmp_path: Path, monkeypatch) -> None:
    """The command passes method, dataset, map, condition, start and replicate to both figures."""
    from benchmark import render

    calls: dict[str, dict[str, Any]] = {}
    monkeypatch.setattr(render, "save_episode_png", lambda *a, **k: calls.__setitem__("png", k))
    monkeypatch.setattr(render, "save_episode_gif", lambda *a, **k: calls.__setitem__("gif", k))
    args = ["episode", str(MARKET), "--map", "4", "--condition", "comm-50", "--start",
            "bottom-left", "--replicate", "2", "--png", str(tmp_path / "a.png"), "--gif",
            str(tmp_path / "a.gif")]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    for kind in ("png", "gif"):
        title = " ".join(calls[kind]["title"].split())
        for field in ("market", "usar-v1", "test map 4", "comm-50", "start bottom-left",
                      "replicate 2"):  # fmt: skip
            assert field in title, (kind, field, title)
        assert calls[kind]["extras"] is not None
        assert calls[kind]["robot_maps"] is False


def test_robot_maps_option_adds_a_panel_per_robot(tmp_path: Path) -> None:
    def sizes(*extra: str) -> tuple[tuple[int, int], tuple[int, int]]:
        png, gif = tmp_path / f"e{len(extra)}.png", tmp_path / f"e{len(extra)}.gif"
        args = ["episode", str(MARKET), "--map", "3", "--condition", "comm-80"]
        result = runner.invoke(app, [*args, "--png", str(png), "--gif", str(gif), *extra])
        assert result.exit_code == 0, result.output
        with Image.open(png) as a, Image.open(gif) as b:
            return a.size, b.size

    (png_plain, gif_plain), (png_maps, gif_maps) = sizes(), sizes("--robot-maps")
    assert png_maps[0] == png_plain[0] and png_maps[1] > png_plain[1] * 1.2
    assert gif_maps[1] == gif_plain[1] and gif_maps[0] > gif_plain[0] * 1.15
