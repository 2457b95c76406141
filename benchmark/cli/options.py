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
