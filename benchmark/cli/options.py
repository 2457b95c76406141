"""The arguments and options that several commands share, declared once."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

SubmissionArg = Annotated[
    Path, typer.Argument(help="Submission folder, e.g. baselines/nearest_frontier.")
]
SplitOption = Annotated[str, typer.Option(help="train or test.")]
