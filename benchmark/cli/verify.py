"""``mre-bench verify``: check run records and replay their episodes, reporting every difference."""

from __future__ import annotations

import os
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
    workers: Annotated[
        int | None,
        typer.Option(min=1, help="Processes replaying episodes (default: one per core)."),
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
    n = workers or os.cpu_count() or 1
    for folder in folders:
        if not _verify_folder(folder, chosen, drawn, isolated, submission, n):
            bad += 1
    if bad:
        raise typer.Exit(1)


def _verify_folder(
    folder: Path,
    sample: int | None,
    nonce: bytes | None,
    isolated: bool | None,
    submission: Path | None,
    workers: int,
) -> bool:
    """Verify one run folder with its progress (a bar on a terminal, lines off one), print OK
    or FAIL and its problems: passed?"""
    from benchmark.cli.progress import episode_progress
    from benchmark.dataset import DatasetError
    from benchmark.harness.records import RecordError
    from benchmark.harness.submission import SubmissionError
    from benchmark.harness.verify import verify_run

    try:
        with episode_progress(err) as progress:

            def advance(done: int, total: int) -> None:
                progress(folder.name, done, total)

            verdict = verify_run(folder, sample, nonce, isolated, submission, advance, workers)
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
