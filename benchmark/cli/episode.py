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
        title = (f"{sub.manifest.name} on {ds.manifest.id} {split} map {map_index}, "
                 f"{condition}, {start}, replicate {replicate}")  # fmt: skip
        _print_metrics(title, metrics, wall)
    _draw(sub, key, spec, result, png, gif)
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
    from benchmark.dataset import DatasetError, load_dataset
    from benchmark.harness.submission import (
        SubmissionError,
        inspect_submission,
        load_submission,
    )
    from benchmark.sim.schedule import EpisodeKey

    try:
        sub = (inspect_submission if isolated else load_submission)(submission)
        ds = load_dataset(dataset)
        if split not in ("train", "test"):
            raise DatasetError(f"--split must be train or test, not {split!r}")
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
    sub: Submission,
    key: EpisodeKey,
    spec: EpisodeSpec,
    result: EpisodeResult,
    png: Path | None,
    gif: Path | None,
) -> None:
    """Write the PNG and the GIF replay that were asked for."""
    if png is None and gif is None:
        return
    from benchmark import render

    if png is not None:
        title = table_title(sub, key)
        render.save_episode_png(
            spec.grid, result.trajectory, png, title=title, local_maps=result.final_maps
        )
        stdout.print(f"wrote {png}")
    if gif is not None:
        render.save_episode_gif(spec.grid, result.trajectory, gif, known_frames=result.known_frames)
        stdout.print(f"wrote {gif}")


def table_title(sub: Submission, key: EpisodeKey) -> str:
    return f"{sub.manifest.name}: {key.split} map {key.map_index}, start {START_CORNERS[key.start]}"


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, dict):
        return ", ".join(f"{k}: {v}" for k, v in value.items())
    if isinstance(value, list | tuple):
        return ", ".join(_fmt(v) for v in value)
    return str(value)
