"""What every ``mre-bench dataset`` command shares: its consoles, its error exits, loading a
dataset by id or folder, and its progress bar."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Annotated

import typer
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from benchmark.cli.console import SafeConsole

if TYPE_CHECKING:
    from benchmark.dataset import Dataset

# Markup on, so every text from a dataset or a file is passed through ``escape``; control
# characters are escaped by the consoles themselves (benchmark.cli.console.SafeConsole).
out = SafeConsole(highlight=False, soft_wrap=True)
err = SafeConsole(stderr=True, highlight=False, soft_wrap=True)

NameArg = Annotated[str, typer.Argument(help="Dataset id (e.g. usar-v1) or dataset folder.")]


def fail(message: str, code: int = 2) -> typer.Exit:
    """Print ``message`` to stderr; the caller raises the returned Exit."""
    err.print(f"[bold red]error:[/] {escape(message)}")
    return typer.Exit(code)


def print_lines(label: str, message: str) -> None:
    """A multi-line error: its first line after ``label``, the others indented below."""
    lines = message.splitlines()
    err.print(f"[bold red]{label}[/] {escape(lines[0])}")
    for line in lines[1:]:
        err.print(f"  {escape(line)}")


def split_sizes(ds: Dataset) -> str:
    """``90 train + 10 validation + 10 test maps`` (no validation part where it has none)."""
    from benchmark.dataset import SPLITS

    return (
        " + ".join(
            f"{ds.split_size(s)} {s}" for s in SPLITS if s != "validation" or ds.split_size(s)
        )
        + " maps"
    )


def load(name: str) -> Dataset:
    """Load by id or folder: an unknown id is a usage mistake (2), a broken dataset an error (1)."""
    from benchmark.dataset import DatasetError, UnknownDatasetError, load_dataset

    try:
        return load_dataset(name)
    except UnknownDatasetError as exc:
        raise fail(str(exc), 2) from None
    except DatasetError as exc:
        raise fail(str(exc), 1) from None


@contextlib.contextmanager
def show_progress(label: str) -> Iterator[Callable[[int, int], None]]:
    """A progress bar on stderr, as a ``progress(done, total)`` callback."""
    bar = Progress(
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err,
        transient=True,
    )
    task = bar.add_task(label, total=None)

    def update(done: int, total: int) -> None:
        if done == 1 or done == total or done % 64 == 0:
            bar.update(task, completed=done, total=total)

    with bar:
        yield update
