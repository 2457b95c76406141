"""``mre-bench run``: a submission over a dataset's protocol, into a resumable run record."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.table import Table

from benchmark import PACKAGE_ROOT
from benchmark.cli.console import err, fail, stdout, styled
from benchmark.cli.options import (
    SetupTimeoutOption,
    SplitOption,
    SubmissionArg,
    positive_seconds,
)

if TYPE_CHECKING:
    from benchmark.dataset import Dataset
    from benchmark.harness.records import RunOptions
    from benchmark.harness.runner import RunSummary

TrainingRunOption = Annotated[
    int | None,
    typer.Option(
        min=0,
        help="Play this training run: the seed the manifest's training_runs names "
        "(default: the submission's default weights).",
    ),
]


def run(
    submission: SubmissionArg,
    dataset: Annotated[str, typer.Option(help="Dataset id.")] = "usar-v1",
    split: SplitOption = "test",
    conditions: Annotated[
        str | None, typer.Option(help="Comma-separated condition names (default: all).")
    ] = None,
    starts: Annotated[
        str | None, typer.Option(help="Comma-separated start corners (default: all).")
    ] = None,
    replicates: Annotated[
        str | None, typer.Option(help="Comma-separated replicate numbers (default: all).")
    ] = None,
    maps: Annotated[
        str | None, typer.Option(help="Comma-separated map indices (default: all).")
    ] = None,
    limit: Annotated[
        int | None, typer.Option(min=1, help="Only the first N selected episodes: a quick try.")
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(help="Run folder (default: out/<name>/<dataset>-<split>, ignored by git)."),
    ] = None,
    workers: Annotated[
        int, typer.Option(min=0, help="Local worker processes (default 0: all cores).")
    ] = 0,
    executor: Annotated[str, typer.Option(help="local (a process pool) or ray.")] = "local",
    address: Annotated[
        str | None, typer.Option(help="Ray cluster address (default: a local Ray).")
    ] = None,
    isolated: Annotated[
        bool, typer.Option(help="Each policy in its own process (for untrusted code).")
    ] = False,
    decision_timeout: Annotated[
        float, typer.Option(callback=positive_seconds, help="Seconds one decision may take.")
    ] = 10.0,
    memory_mb: Annotated[
        int | None,
        typer.Option(min=1, help="Memory limit per policy process, MiB (with --isolated)."),
    ] = None,
    setup_timeout: SetupTimeoutOption = 120.0,
    training_run: TrainingRunOption = None,
) -> None:
    """Run a submission over a dataset's protocol into a resumable, verifiable run record."""
    name, ds, options = _run_options(
        submission, dataset, split, conditions, starts, replicates, maps, limit=limit,
        isolated=isolated, decision_timeout=decision_timeout, memory_mb=memory_mb,
        setup_timeout=setup_timeout, training_run=training_run,
    )  # fmt: skip
    folder = out or default_folder(name, ds.id, split, training_run)
    n_workers = workers or os.cpu_count() or 1
    summary = _run_with_bar(
        submission, options, folder, name, workers=n_workers, executor=executor, address=address
    )
    _print_run_table(folder)
    _report(summary, folder)


def default_folder(name: str, dataset: str, split: str, training_run: int | None = None) -> Path:
    """Where a run goes without ``--out``: a scratch folder git ignores, never a committed record
    (those are written on purpose, with ``--out submissions/<name>/runs/<dataset>-<split>``).
    A training run's folder ends in ``-run<K>``; the default weights' has no suffix."""
    return PACKAGE_ROOT / "out" / name / run_folder_name(dataset, split, training_run)


def run_folder_name(dataset: str, split: str, training_run: int | None = None) -> str:
    """``usar-v1-test``, or ``usar-v1-test-run3`` for training run 3."""
    suffix = "" if training_run is None else f"-run{training_run}"
    return f"{dataset}-{split}{suffix}"


def _run_options(
    submission: Path,
    dataset: str,
    split: str,
    conditions: str | None,
    starts: str | None,
    replicates: str | None,
    maps: str | None,
    **settings: Any,
) -> tuple[str, Dataset, RunOptions]:
    """The submission's name, the dataset and the run's options, the comma-separated selections
    parsed; a bad option exits 2."""
    from benchmark.dataset import DatasetError, load_dataset
    from benchmark.dataset.store import track_of
    from benchmark.harness.runner import default_options
    from benchmark.harness.submission import MANIFEST_NAME, SubmissionError, read_manifest

    try:
        manifest = read_manifest(submission)
        ds = load_dataset(dataset)
        options = default_options(
            ds, split, conditions=_csv(conditions), starts=_csv(starts),
            replicates=_csv(replicates, int), maps=_csv(maps, int), **settings,
        )  # fmt: skip
        for name in options.conditions:
            ds.condition_index(name)
        for corner in options.starts:
            ds.start_index(corner)
        manifest.check_training_run(
            track_of(ds.id), options.training_run, submission / MANIFEST_NAME
        )
    except (SubmissionError, DatasetError, ValueError) as exc:
        raise fail(str(exc)) from None
    return manifest.name, ds, options


def _csv(value: str | None, cast: Callable[[str], Any] = str) -> list[Any] | None:
    return None if value is None else [cast(v.strip()) for v in value.split(",") if v.strip()]


def _run_with_bar(
    submission: Path,
    options: RunOptions,
    folder: Path,
    name: str,
    workers: int,
    executor: str,
    address: str | None,
) -> RunSummary:
    """:func:`run_submission` with a progress bar on stderr; a run that cannot start exits 2."""
    from benchmark.cli.progress import progress_bar
    from benchmark.dataset import DatasetError
    from benchmark.harness.records import RecordError
    from benchmark.harness.runner import RunError, run_submission
    from benchmark.harness.submission import SubmissionError

    bar = progress_bar(err, "{task.description}", "{task.fields[rate]} ep/s",
                       "failed {task.fields[failed]}")  # fmt: skip
    task = bar.add_task(name, total=None, rate="-", failed=0)
    began = time.monotonic()

    resumed_at = [0]

    def on_start(total: int, done: int) -> None:
        resumed_at[0] = done
        bar.start()  # only once the run is known to be valid: errors print without a bar
        bar.update(task, total=total, completed=done)
        if done:
            err.print(f"resuming {folder}: {done} of {total} episodes already recorded")

    def progress(done: int, total: int, failed: int) -> None:
        rate = (done - (bar.tasks[0].completed or 0) + 1) and done / max(
            time.monotonic() - began, 1e-9
        )
        bar.update(task, completed=done, failed=failed, rate=f"{rate:.1f}")

    try:
        return run_submission(
            submission, options, folder, workers=workers, executor=executor,
            address=address, progress=progress, on_start=on_start,
        )  # fmt: skip
    except (SubmissionError, DatasetError, RecordError, RunError) as exc:
        raise fail(str(exc)) from None
    finally:
        bar.stop()


def _report(summary: RunSummary, folder: Path) -> None:
    """Where the record is; exit 130 when interrupted, 1 when an episode failed."""
    if summary.interrupted:
        err.print(
            f"interrupted: {summary.already_done + summary.ran} of {summary.total} episodes are "
            "recorded; run the same command again to finish", highlight=False,
        )  # fmt: skip
        raise typer.Exit(130)
    stdout.print(f"run record: {folder}")
    if summary.failed:
        err.print(
            styled("bold red", f"{summary.failed} episode(s) failed", " (see the error field)")
        )
        raise typer.Exit(1)


def _print_run_table(folder: Path) -> None:
    from benchmark.harness.records import read_episodes

    lines, _ = read_episodes(folder, allow_torn_tail=True)
    table = Table(title=f"{folder}")
    for column in (
        "condition",
        "episodes",
        "failed",
        "completed",
        "steps",
        "distance",
        "objective",
    ):
        table.add_column(column, justify="left" if column == "condition" else "right")
    by_condition: dict[str, list] = {}
    for line in lines:
        by_condition.setdefault(line.condition, []).append(line)
    for condition, group in by_condition.items():
        ok = [g for g in group if g.error is None]

        def mean(values: list[float]) -> str:
            return f"{sum(values) / len(values):.1f}" if values else "-"

        table.add_row(
            condition, str(len(group)), str(len(group) - len(ok)),
            str(sum(g.metrics.completed for g in ok)),
            mean([g.metrics.steps for g in ok]), mean([g.metrics.distance for g in ok]),
            mean([g.metrics.objective for g in ok]),
        )  # fmt: skip
    stdout.print(table)
