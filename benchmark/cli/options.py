"""The arguments and options that several commands share, declared once."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

SubmissionArg = Annotated[
    Path, typer.Argument(help="Submission folder, e.g. baselines/nearest_frontier.")
]
SplitOption = Annotated[
    str, typer.Option(help="train, validation (usar-v2, floorplan-v2) or test.")
]


def positive_seconds(value: float | None) -> float | None:
    """A time limit: a finite number of seconds above 0 (``nan`` and ``inf`` are no limit)."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise typer.BadParameter(f"{value!r} is not a finite number of seconds above 0")
    return value


SetupTimeoutOption = Annotated[
    float,
    typer.Option(
        callback=positive_seconds,
        help="Seconds a sandbox may take to start and a robot's policy to be built "
        "(with --isolated).",
    ),
]


RunLabelsOption = Annotated[
    list[str] | None,
    typer.Option("--label", help="A name per run, in order (default: folder names)."),
]
FigureOption = Annotated[Path | None, typer.Option(help="Also draw the runs here (.png or .svg).")]
WarmupOption = Annotated[
    int | None, typer.Option(help="Mark the end of the warm-up at this episode.")
]


def run_labels(runs: list[Path], labels: list[str] | None, figure: Path | None) -> list[str]:
    """One name per run folder, and a figure path that can be written; else a usage error."""
    from benchmark.cli.console import fail

    names = list(labels or [])
    if names and len(names) != len(runs):
        raise fail(f"--label given {len(names)} times for {len(runs)} runs; give one per run")
    if figure is not None and figure.suffix.lower() not in (".png", ".svg"):
        raise fail(f"--figure {figure}: write a .png or a .svg")
    return names or [r.name for r in runs]


def torch_device(value: str) -> str:
    """A PyTorch device string this machine can train on (``cpu``, ``cuda``, ``cuda:N``,
    ``mps``); else a usage error saying why (:func:`benchmark.learning.devices.check_device`,
    what the trainers check). PyTorch is imported only when the option is given another device
    than the CPU."""
    if value == "cpu":
        return value
    from benchmark.learning.devices import check_device

    check_device(value, typer.BadParameter)
    return value


DeviceOption = Annotated[
    str,
    typer.Option(
        callback=torch_device,
        help="Where the networks train: a PyTorch device, cpu (the default, whose runs are "
        "reproducible bit for bit), cuda, cuda:N or mps.",
    ),
]
