"""``mre-bench train-runs``: several DME-DRL training runs side by side, as a table and a figure."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from benchmark.cli.console import fail, stdout
from benchmark.cli.options import FigureOption, RunLabelsOption, WarmupOption, run_labels

if TYPE_CHECKING:
    from benchmark.dme_drl.run_plots import RunSummary


def train_runs_command(
    runs: Annotated[
        list[Path],
        typer.Argument(help="Training run folders (log.csv, and selection.csv if it selected)."),
    ],
    label: RunLabelsOption = None,
    figure: FigureOption = None,
    window: Annotated[int, typer.Option(min=1, help="Episodes per row of mean losses.")] = 100,
    warmup: WarmupOption = None,
) -> None:
    """Compare training runs (seeds, or variants of a configuration): per run the validation
    steps of the selected and the last checkpoint, and the mean training steps, critic and
    actor loss over each window of episodes."""
    from benchmark.dme_drl.run_plots import RunFolderError, plot_runs, summarise
    from benchmark.learning.selection import SelectionError

    names = run_labels(runs, label, figure)
    try:
        summaries = [summarise(r, n, window) for r, n in zip(runs, names, strict=True)]
        if figure is not None:
            plot_runs(runs, names, figure, warmup)
    except (RunFolderError, SelectionError) as exc:
        raise fail(str(exc)) from None

    _print_tables(summaries, window)
    if figure is not None:
        stdout.print(f"figure written to {figure}", highlight=False)


def _print_tables(summaries: list[RunSummary], window: int) -> None:
    from rich.table import Table

    table = Table(title="validation mean steps (an episode not completed counts T_max)")
    table.add_column("run", overflow="fold")
    for column in ("episodes", "selected", "its steps", "last", "its steps", "last/sel."):
        table.add_column(column)
    for s in summaries:
        sel, last = s.selected, s.last
        if sel is None or last is None:
            table.add_row(s.label, str(s.episodes), "no selection", "", "", "", "")
            continue
        ratio = f"{last.steps / sel.steps:.3f}"
        table.add_row(s.label, str(s.episodes), str(sel.episode), f"{sel.steps:.1f}",
                      str(last.episode), f"{last.steps:.1f}", ratio)  # fmt: skip
    stdout.print(table)
    # A row per window and a column per run: 2000 episodes make 20 windows, too many columns for
    # a terminal, while runs are a handful.
    for quantity in ("steps", "critic_loss", "actor_loss"):
        rows = Table(title=f"mean {quantity.replace('_', ' ')} per {window} training episodes")
        rows.add_column("episodes")
        for s in summaries:
            rows.add_column(s.label, overflow="fold")
        columns = [getattr(s, quantity) for s in summaries]
        for k in range(max(len(c) for c in columns)):
            cells = (f"{c[k]:.2f}" if k < len(c) and c[k] == c[k] else "-" for c in columns)
            rows.add_row(f"{k * window}-{(k + 1) * window - 1}", *cells)
        stdout.print(rows)
