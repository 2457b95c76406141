"""``mre-bench check PATH``: the conformance check, as the pull-request workflow runs it.

Every item that runs the submission's code runs it in the sandbox, so checking a stranger's
folder before reviewing it is safe; ``--trusted`` runs it unsandboxed, for one's own code only
(see :mod:`benchmark.harness.conformance`).

Registered in :mod:`benchmark.cli.app` as ``app.command(name="check")(check_command)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.table import Table
from rich.text import Text

from benchmark.cli.console import err, stdout, styled

if TYPE_CHECKING:
    from benchmark.harness.conformance import CheckReport


def check_command(
    path: Annotated[Path, typer.Argument(help="Submission folder, e.g. submissions/my_method.")],
    dataset: Annotated[
        str | None,
        typer.Option(
            help="Dataset whose episodes are played (default usar-v1, or the first "
            "dataset of a per-track trained_on table that lacks it)."
        ),
    ] = None,
    trusted: Annotated[
        bool,
        typer.Option(
            "--trusted",
            help="Run the code unsandboxed, in a child process whose leftovers are killed: for "
            "your own code only, e.g. where no sandbox can be built. Default: sandboxed.",
        ),
    ] = False,
) -> None:
    """Check a submission before opening a pull request: manifest, files, entry point, a short
    episode, the same episode isolated, and determinism. The submission's code runs only in the
    sandbox, unless --trusted."""
    from benchmark.dataset import DatasetError
    from benchmark.harness.conformance import check_submission
    from benchmark.harness.sandbox import SandboxUnavailable

    if not path.is_dir():
        err.print(styled("bold red", "error:", f" {path}: not a folder"), highlight=False)
        raise typer.Exit(2)
    try:
        report = check_submission(path, dataset, trusted=trusted)
    except DatasetError as exc:
        err.print(styled("bold red", "error:", f" {exc}"), highlight=False)
        raise typer.Exit(2) from None
    except SandboxUnavailable as exc:
        hint = (
            ". The check never runs a submission unsandboxed by itself: for your own code "
            f"only, `mre-bench check --trusted {path}` runs it in a child process of yours"
        )
        if trusted:
            hint = ""  # the isolated run's sandbox, where the probe said one could be built
        err.print(styled("bold red", "error:", f" {exc}{hint}"), highlight=False)
        raise typer.Exit(2) from None
    stdout.print(report_table(report))
    if report.ok:
        stdout.print(styled("bold green", f"{path} passes every check"), highlight=False)
        return
    failed = report.failures[0].name if report.failures else "?"
    err.print(
        styled("bold red", f"{path} fails the check", f" (first failure: {failed})"),
        highlight=False,
    )
    raise typer.Exit(1)


def report_table(report: CheckReport) -> Table:
    """One row per item, ✓ or ✗ and its detail; items the check never reached are marked."""
    from benchmark.harness.conformance import ITEMS

    mode = " --trusted (unsandboxed)" if report.trusted else ""
    table = Table(title=f"mre-bench check{mode} {report.folder}")
    table.add_column("", width=1)
    table.add_column("check", no_wrap=True)
    table.add_column("detail", overflow="fold")
    for item in report.items:
        mark = Text("✓", style="green") if item.ok else Text("✗", style="bold red")
        table.add_row(mark, item.name, item.detail)
    for name in ITEMS[len(report.items) :]:
        table.add_row("-", name, Text("not run: needs the items above", style="dim"))
    return table
