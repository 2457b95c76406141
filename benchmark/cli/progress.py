"""The progress bar of the long commands: label, bar, done/total, the command's own fields,
time elapsed and time left; and the progress of episodes on and off a terminal."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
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


EpisodeProgress = Callable[[str, int, int], None]
"""``(label, done, total)``, after each episode."""

LINE_EVERY_S = 10.0
"""Off a terminal, a progress line per label at most this often (and when it is done)."""


@contextmanager
def episode_progress(console: Console, verb: str = "replaying") -> Iterator[EpisodeProgress]:
    """Progress of episodes under labels (a record each): on a terminal a bar per label; off
    one (a CI log, a pipe), a plain line per label every :data:`LINE_EVERY_S` seconds and when
    it is done, with the rate and the time left, so that a long check is never silent."""
    if console.is_terminal:
        with progress_bar(console, "{task.description}") as bar:
            tasks: dict[str, TaskID] = {}

            def advance(label: str, done: int, total: int) -> None:
                if label not in tasks:
                    tasks[label] = bar.add_task(f"{verb} {label}", total=total)
                bar.update(tasks[label], completed=done, total=total)

            yield advance
        return
    began: dict[str, float] = {}
    said: dict[str, float] = {}

    def line(label: str, done: int, total: int) -> None:
        now = time.monotonic()
        start = began.setdefault(label, now)
        if done < total and now - said.get(label, start) < LINE_EVERY_S:
            return
        said[label] = now
        spent = now - start
        left = spent / done * (total - done) if done else float("nan")
        tail = "done" if done == total else f"about {_duration(left)} left"
        console.print(
            f"{verb} {label}: {done}/{total} episodes, {_duration(spent)}, {tail}",
            highlight=False,
            soft_wrap=True,  # one line in a log, however narrow
        )

    yield line


def _duration(seconds: float) -> str:
    if seconds != seconds:  # nan: nothing done yet
        return "?"
    minutes, secs = divmod(round(seconds), 60)
    return f"{minutes} min {secs:02d} s" if minutes else f"{secs} s"
