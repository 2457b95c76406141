"""``mre-bench episode``: play one episode of a dataset, print its metrics, draw it if asked."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.table import Table

from benchmark.api.protocol import START_CORNERS
from benchmark.cli.console import err, fail, stdout, styled
from benchmark.cli.options import SplitOption, SubmissionArg

if TYPE_CHECKING:
    from benchmark.dataset import Dataset
    from benchmark.harness.submission import Submission
    from benchmark.render.titles import EpisodeLabel
    from benchmark.sim.episode import EpisodeResult, EpisodeSpec
    from benchmark.sim.schedule import EpisodeKey


def episode(
    submission: SubmissionArg,
    dataset: Annotated[str, typer.Option(help="Dataset id or folder.")] = "usar-v1",
    split: SplitOption = "test",
    map_index: Annotated[int, typer.Option("--map", help="Map index within the split.")] = 0,
    condition: Annotated[str, typer.Option(help="Condition name, e.g. comm-80.")] = "comm-100",
    start: Annotated[
        str, typer.Option(help=f"Start corner: {', '.join(START_CORNERS)}.")
    ] = "top-left",
    replicate: Annotated[int, typer.Option(help="Failure-schedule replicate.")] = 0,
    png: Annotated[
        Path | None, typer.Option(help="Write a PNG of the team's paths and maps.")
    ] = None,
    gif: Annotated[Path | None, typer.Option(help="Write an animated GIF replay.")] = None,
    robot_maps: Annotated[
        bool,
        typer.Option(
            "--robot-maps",
            help="Draw each robot's own map (frontiers, goal) beside the team's: a panel per "
            "robot in the PNG and in every GIF frame.",
        ),
    ] = False,
    isolated: Annotated[bool, typer.Option(help="Run each policy in its own process.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the metrics as JSON.")] = False,
) -> None:
    """Play one episode of a dataset and print its metrics."""
    from benchmark.sim.metrics import episode_metrics, metrics_dict

    sub, ds, key = _episode_key(
        submission, dataset, split, map_index, condition, start, replicate, isolated
    )
    spec = ds.episode(key)
    began = time.perf_counter()
    result = _play(sub, spec, isolated)
    wall = time.perf_counter() - began
    metrics = metrics_dict(episode_metrics(result.trajectory, spec.rules))
    metrics["trajectory_sha256"] = result.trajectory.digest()
    metrics["error"] = result.error
    if as_json:
        stdout.print_json(json.dumps(metrics))
    else:
        _print_metrics(_label(sub, ds, key).text(), metrics, wall)
    if png is not None or gif is not None:
        _draw(_label(sub, ds, key), spec, result, png, gif, robot_maps)
    if result.error:
        err.print(styled("bold red", "episode failed:", f" {result.error}"), highlight=False)
        raise typer.Exit(1)


def _episode_key(
    submission: Path,
    dataset: str,
    split: str,
    map_index: int,
    condition: str,
    start: str,
    replicate: int,
    isolated: bool,
) -> tuple[Submission, Dataset, EpisodeKey]:
    """The submission, the dataset and the episode the options name; a bad option exits 2."""
    from benchmark.dataset import SPLITS, DatasetError, load_dataset
    from benchmark.harness.submission import (
        SubmissionError,
        inspect_submission,
        load_submission,
    )
    from benchmark.sim.schedule import EpisodeKey

    try:
        sub = (inspect_submission if isolated else load_submission)(submission)
        ds = load_dataset(dataset)
        if split not in SPLITS:
            raise DatasetError(f"--split must be one of {', '.join(SPLITS)}, not {split!r}")
        if not 0 <= map_index < ds.split_size(split):
            raise DatasetError(
                f"--map {map_index} is out of range: {ds.manifest.id} {split} has maps "
                f"0..{ds.split_size(split) - 1}"
            )
        if start not in START_CORNERS:
            raise DatasetError(f"--start {start!r} is not one of {', '.join(START_CORNERS)}")
        if not 0 <= replicate < ds.manifest.replicates:
            raise DatasetError(f"--replicate must be in 0..{ds.manifest.replicates - 1}")
        key = EpisodeKey(
            split, map_index, ds.condition_index(condition), ds.start_index(start), replicate
        )
    except (SubmissionError, DatasetError) as exc:
        raise fail(str(exc)) from None
    return sub, ds, key


def _label(sub: Submission, ds: Dataset, key: EpisodeKey) -> EpisodeLabel:
    """Every field that names the episode, for the table and the figures' titles."""
    from benchmark.render.titles import EpisodeLabel  # here: matplotlib loads with render

    return EpisodeLabel(
        method=sub.manifest.name,
        dataset=ds.manifest.id,
        split=key.split,
        map_index=key.map_index,
        condition=ds.manifest.conditions[key.condition].name,
        start=START_CORNERS[key.start],
        replicate=key.replicate,
    )


def _play(sub: Submission, spec: EpisodeSpec, isolated: bool) -> EpisodeResult:
    """The episode with its maps recorded, in this process or the policies in their own."""
    if isolated:
        from benchmark.harness.isolation import IsolatedRunner
        from benchmark.harness.sandbox import SandboxUnavailable

        try:
            with IsolatedRunner(sub.root, sub.manifest.entry_point) as runner:
                return runner.run(spec, record_maps=True)
        except SandboxUnavailable as exc:
            raise fail(str(exc)) from None
    from benchmark.harness.submission import LoadedSubmission
    from benchmark.sim.episode import run_episode

    assert isinstance(sub, LoadedSubmission)
    return run_episode(sub.factory, spec, record_maps=True)


def _print_metrics(title: str, metrics: dict[str, object], wall: float) -> None:
    table = Table(title=title)
    table.add_column("metric")
    table.add_column("value", justify="right")
    for name, value in metrics.items():
        if name != "coverage_curve":
            table.add_row(name, _fmt(value))
    table.add_row("wall time", f"{wall:.3f} s")
    stdout.print(table)


def _draw(
    label: EpisodeLabel,
    spec: EpisodeSpec,
    result: EpisodeResult,
    png: Path | None,
    gif: Path | None,
    robot_maps: bool,
) -> None:
    """Write the PNG and the GIF replay that were asked for, titled with the episode's label."""
    from benchmark import render

    for path in (png, gif):
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)  # --png out/x.png on a fresh clone
    if png is not None:
        render.save_episode_png(
            spec.grid,
            result.trajectory,
            png,
            title=label.text(),
            local_maps=result.final_maps,
            extras=result.extras,
            robot_maps=robot_maps,
        )
        stdout.print(f"wrote {png}")
    if gif is not None:
        render.save_episode_gif(
            spec.grid,
            result.trajectory,
            gif,
            known_frames=result.known_frames,
            title=label.text(lines=2),
            extras=result.extras,
            robot_maps=robot_maps and result.extras is not None,
        )
        stdout.print(f"wrote {gif}")


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, dict):
        return ", ".join(f"{k}: {v}" for k, v in value.items())
    if isinstance(value, list | tuple):
        return ", ".join(_fmt(v) for v in value)
    return str(value)
