"""``mre-bench train-policy``: how decided a DME-DRL run's actors are at each checkpoint."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from benchmark.cli.console import fail, stdout
from benchmark.cli.options import FigureOption, RunLabelsOption, WarmupOption, run_labels

if TYPE_CHECKING:
    from benchmark.dme_drl.policy_stats import CheckpointPolicy


def train_policy_command(
    runs: Annotated[
        list[Path],
        typer.Argument(help="Training output folders (snapshots/ and checkpoint/replay.npz)."),
    ],
    label: RunLabelsOption = None,
    samples: Annotated[
        int, typer.Option(min=1, help="Transitions drawn from each run's last replay buffer.")
    ] = 1500,
    seed: Annotated[int, typer.Option(help="Seed of the draw.")] = 0,
    figure: FigureOption = None,
    warmup: WarmupOption = None,
) -> None:
    """Per checkpoint of each run: the entropy of its actors' direction distribution, the share
    of decisions that explore (1 - the top direction's probability: exploration is a draw from
    that distribution) and the share whose best direction is the selected checkpoint's, over
    one seeded sample of the run's last replay buffer."""
    from benchmark.dme_drl.policy_stats import PolicyStatsError, policy_stats
    from benchmark.dme_drl.run_plots import plot_policy
    from benchmark.learning.selection import SelectionError

    names = run_labels(runs, label, figure)
    try:
        tables = [policy_stats(r, samples, seed) for r in runs]
    except (PolicyStatsError, SelectionError) as exc:
        raise fail(str(exc)) from None
    for name, rows in zip(names, tables, strict=True):
        _print_table(name, rows)
    if figure is not None:
        plot_policy(tables, names, figure, warmup)
        stdout.print(f"figure written to {figure}", highlight=False)


def _print_table(name: str, rows: list[CheckpointPolicy]) -> None:
    from rich.table import Table

    table = Table(title=f"{name}: actors per checkpoint")
    for column in ("episode", "entropy (nats)", "exploring", "same as selected"):
        table.add_column(column)
    for r in rows:
        table.add_row(str(r.episode), f"{r.entropy:.3f}", f"{1.0 - r.top:.3f}", f"{r.agree:.3f}")
    stdout.print(table)
