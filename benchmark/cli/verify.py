"""``mre-bench verify``: check run records and replay their episodes, reporting every difference."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from benchmark.cli.console import err, fail, stdout, styled


def verify(
    path: Annotated[
        Path, typer.Argument(help="A run folder, or a submission folder (all its runs).")
    ],
    sample: Annotated[
        int, typer.Option(help="Episodes to replay per run, drawn from the record and a nonce.")
    ] = 20,
    all_episodes: Annotated[bool, typer.Option("--all", help="Replay every episode.")] = False,
    nonce: Annotated[
        str | None,
        typer.Option(help="Hex nonce of an earlier run, to replay its sample (default: fresh)."),
    ] = None,
    isolated: Annotated[
        bool | None,
        typer.Option(
            "--isolated/--in-process", help="Override how policies run (default: as recorded)."
        ),
    ] = None,
    submission: Annotated[
        Path | None, typer.Option(help="Submission folder, if not the recorded one.")
    ] = None,
) -> None:
    """Check a run record and replay its episodes; report every difference.

    The sample is drawn from the record's digest and a fresh nonce, printed first: no author can
    know which episodes will be replayed, and --nonce repeats a run's sample exactly."""
    from benchmark.harness.records import RecordError
    from benchmark.harness.verify import fresh_nonce, run_folders

    try:
        folders = run_folders(path)
    except RecordError as exc:
        raise fail(str(exc)) from None
    drawn = None
    if not all_episodes:
        try:
            drawn = fresh_nonce() if nonce is None else bytes.fromhex(nonce)
        except ValueError:
            raise fail(f"option '--nonce': {nonce!r} is not hexadecimal") from None
        stdout.print(f"nonce: {drawn.hex()}", highlight=False)
    chosen = None if all_episodes else sample
    bad = 0
    for folder in folders:
        if not _verify_folder(folder, chosen, drawn, isolated, submission):
            bad += 1
    if bad:
        raise typer.Exit(1)


def _verify_folder(
    folder: Path,
    sample: int | None,
    nonce: bytes | None,
    isolated: bool | None,
    submission: Path | None,
) -> bool:
    """Verify one run folder with a progress bar, print OK or FAIL and its problems: passed?"""
    from rich.progress import Progress

    from benchmark.dataset import DatasetError
    from benchmark.harness.records import RecordError
    from benchmark.harness.submission import SubmissionError
    from benchmark.harness.verify import verify_run

    try:
        with Progress(console=err, transient=True) as bar:
            task = bar.add_task(f"replaying {folder.name}", total=None)

            def advance(done: int, total: int) -> None:
                bar.update(task, completed=done, total=total)

            verdict = verify_run(folder, sample, nonce, isolated, submission, advance)
    except (RecordError, SubmissionError, DatasetError) as exc:
        err.print(styled("bold red", "FAIL", f" {folder}: {exc}"), highlight=False)
        return False
    if verdict.ok:
        stdout.print(
            f"OK {folder}: record complete, {verdict.checked} episodes replayed identically"
        )
        return True
    err.print(
        styled("bold red", "FAIL", f" {folder}: {len(verdict.problems)} problem(s)"),
        highlight=False,
    )
    for problem in verdict.problems:
        err.print(f"  {problem}", highlight=False)
    return False
