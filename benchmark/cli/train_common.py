"""What ``mre-bench train`` and ``train-compare`` do alike for every method: where a run's
folder is, the track's dataset check, an interrupted run's hint, ``--ship``, and the report of
the trained policy against its controls.

Below both methods' command modules (``benchmark.cli.train`` for DME-DRL and the dispatch,
``benchmark.cli.train_mappo`` for MAPPO), which import it and not each other's helpers.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from benchmark import PACKAGE_ROOT
from benchmark.cli.console import err, fail, stdout, styled

if TYPE_CHECKING:
    from benchmark.learning.compare import Report
    from benchmark.scoring.stats import Estimate


def training_folder(out: Path | None, name: str, dataset: str | None, seed: int,
                    variant: str = "") -> Path:  # fmt: skip
    """``--out``, or ``training/<name>[-<dataset>]-seed<S><variant>/``."""
    label = f"{name}-{dataset}" if dataset else name
    return out or PACKAGE_ROOT / "training" / f"{label}-seed{seed}{variant}"


def check_dataset(config_file: Path, found: str, dataset: str | None) -> None:
    """A track's training config names the dataset of its folder; exits 2 if not."""
    if dataset and found != dataset:
        raise fail(f"{config_file}: field 'dataset' is {found!r}, "
                   f"but this is the folder of {dataset!r}")  # fmt: skip


@contextmanager
def resumable(folder: Path) -> Iterator[None]:
    """A run interrupted (Ctrl-C) inside this exits 130, saying how to resume it."""
    try:
        yield
    except KeyboardInterrupt:
        err.print(f"interrupted: resume with the same command and --resume --out {folder}")
        raise typer.Exit(130) from None


def ship_run(submission: Path, folder: Path, dataset: str | None, seed: int) -> None:
    """``--ship``: the run into the submission (``benchmark.learning.shipping``); exits 2 if the
    manifest does not list where it goes."""
    from benchmark.harness.submission import SubmissionError
    from benchmark.learning.shipping import ship_weights

    try:
        digest, shipped = ship_weights(submission, folder, dataset, seed)
    except SubmissionError as exc:
        raise fail(str(exc)) from None
    stdout.print(f"shipped into {submission}: {', '.join(shipped)} sha256 {digest}")


def show_comparison(compare: Callable[..., Report], weights: Path, dataset: str | None,
                    maps: int, seed: int) -> None:  # fmt: skip
    """Play ``compare`` (any method's: the same report) with a progress bar, print its table,
    and exit 1 if the trained policy does not beat every control."""
    from rich.progress import Progress
    from rich.table import Table

    with Progress(console=err, transient=True) as bar:
        task = bar.add_task("playing", total=None)
        report = compare(weights, dataset, maps=maps, seed=seed,
                         progress=lambda d, t: bar.update(task, completed=d, total=t))  # fmt: skip

    def ci(e: Estimate) -> str:
        return f"{e.mean:.1f} [{e.low:.1f}, {e.high:.1f}]"

    table = Table(title=f"{report.episodes} training episodes on {report.maps} maps")
    for column in ("policy", "steps", "distance", "Δsteps trained-control", "trained won"):
        table.add_column(column)
    table.add_row("trained", ci(report.trained_steps), ci(report.trained_distance), "", "")
    for c in report.comparisons:
        table.add_row(c.control, ci(c.steps), ci(c.distance), ci(c.steps_vs.difference),
                      f"{c.steps_vs.won:.0%}")  # fmt: skip
    stdout.print(table)
    if not report.learned:
        err.print(styled("bold red", "the trained actor does not beat every control"))
        raise typer.Exit(1)
