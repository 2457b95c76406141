"""``mre-bench leaderboard``: build the static leaderboard site from a scores file; ``claims``
prints the claims' sentences made from it, rewrites or checks the files that state them."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated

import typer

from benchmark import PACKAGE_ROOT
from benchmark.cli.console import err, stdout, styled

app = typer.Typer(no_args_is_help=True, pretty_exceptions_enable=False)


@app.callback()
def main() -> None:
    """Build the static leaderboard site (opens from disk: no server, no network)."""


@app.command()
def build(
    scores: Annotated[
        Path | None,
        typer.Option(help="Scores file of `mre-bench score` (default: leaderboard/scores.json)."),
    ] = None,
    records: Annotated[
        Path | None,
        typer.Option(
            help="Folder the scores were made from; run records are read for replays "
            "(default: submissions/)."
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(help="Site folder, replaced whole (default: leaderboard/site)."),
    ] = None,
    replays: Annotated[
        int,
        typer.Option(min=0, help="Replay GIFs per method and track (on request: slow, large)."),
    ] = 0,
    isolated: Annotated[
        bool,
        typer.Option(
            "--isolated/--in-process",
            help="Replay submitted code in processes of its own (in this one: trusted code only).",
        ),
    ] = True,
    workers: Annotated[
        int, typer.Option(min=0, help="Processes drawing the replays (default: all cores).")
    ] = 0,
    screenshot: Annotated[
        Path | None,
        typer.Option(help="Also save the index at 1,280 px as this PNG (headless Chromium)."),
    ] = None,
) -> None:
    """Build index.html, a page per track and per method, protocol.html, figures and replays."""
    from benchmark.leaderboard import LeaderboardError
    from benchmark.leaderboard import build as build_site
    from benchmark.leaderboard.screenshot import take

    scores_path = scores or PACKAGE_ROOT / "leaderboard" / "scores.json"
    records_root = records or PACKAGE_ROOT / "submissions"
    out_dir = out or PACKAGE_ROOT / "leaderboard" / "site"
    try:
        with _progress() as progress:
            index = build_site(scores_path, out_dir, records_root, replays, isolated=isolated,
                               workers=workers, progress=progress)  # fmt: skip
        if screenshot is not None:
            take(index, screenshot, scores_path)
    except LeaderboardError as exc:  # the screenshot's errors are of this kind too
        err.print(styled("bold red", "error:", f" {exc}"), highlight=False, soft_wrap=True)
        raise typer.Exit(2) from None
    stdout.print(f"leaderboard written to {index.parent}; open {index}", highlight=False,
                 soft_wrap=True)  # fmt: skip


@app.command()
def claims(
    scores: Annotated[
        Path | None,
        typer.Option(help="Scores file of `mre-bench score` (default: leaderboard/scores.json)."),
    ] = None,
    write: Annotated[
        list[Path] | None,
        typer.Option(help="Rewrite the claims block of this Markdown file (repeatable)."),
    ] = None,
    check: Annotated[
        list[Path] | None,
        typer.Option(help="Fail where this file states a claim the scores do not support."),
    ] = None,
) -> None:
    """Print the claims' sentences, made from the scores; rewrite or check files that state them."""
    from benchmark.harness.records import RecordError
    from benchmark.leaderboard.claims import claims_of
    from benchmark.leaderboard.claims_text import check_files, claims_markdown, update_blocks
    from benchmark.scoring.scores import read_scores

    try:
        views = claims_of(read_scores(scores or PACKAGE_ROOT / "leaderboard" / "scores.json"))
    except RecordError as exc:
        err.print(styled("bold red", "error:", f" {exc}"), highlight=False, soft_wrap=True)
        raise typer.Exit(2) from None
    if not write and not check:
        stdout.print(claims_markdown(views), highlight=False, soft_wrap=True, markup=False)
    for path in write or []:
        text = path.read_text(encoding="utf-8")
        path.write_text(update_blocks(text, views), encoding="utf-8")
    problems = [str(p) for p in check_files(check, views, Path.cwd())] if check else []
    for problem in problems:
        err.print(problem, highlight=False, soft_wrap=True, markup=False)
    if problems:
        raise typer.Exit(1)


@contextlib.contextmanager
def _progress() -> Iterator[Callable[[str, int, int], None]]:
    """The build's progress bar on stderr, as a ``progress(what, done, total)`` callback."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    bar = Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
        TimeElapsedColumn(), TextColumn("{task.fields[what]}"), console=err,
    )  # fmt: skip
    task = bar.add_task("leaderboard", total=None, what="")

    def progress(what: str, done: int, total: int) -> None:
        bar.update(task, completed=done, total=total, what=what)

    with bar:
        yield progress
