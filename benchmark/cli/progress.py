"""The progress bar of the long commands: label, bar, done/total, the command's own fields,
time elapsed and time left."""

from __future__ import annotations

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


def progress_bar(console: Console, label: str, *fields: str) -> Progress:
    """``fields`` are rich column templates, e.g. ``"reward {task.fields[reward]}"``."""
    return Progress(
        TextColumn(f"[bold]{label}"), BarColumn(), MofNCompleteColumn(),
        *(TextColumn(f) for f in fields),
        TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn(), console=console,
    )  # fmt: skip
