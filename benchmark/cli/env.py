"""``mre-bench env rewards``: the returns of stay, random and Nearest Frontier under every named
reward of the PettingZoo environment (the table in ``docs/env.md``)."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.table import Table

from benchmark.cli.console import stdout

app = typer.Typer(no_args_is_help=True)

SEED = 20261216


@app.command(name="rewards")
def rewards_command(
    seed: Annotated[int, typer.Option(help="Seed of the random moves and the intervals.")] = SEED,
) -> None:
    """Mean return per robot (95 % interval) of stay, random moves and Nearest Frontier under
    each reward, on 12 usar-v1 training episodes (reset seeds 0 .. 11)."""
    import numpy as np

    from benchmark.perf.reward_table import reward_table

    rows = reward_table(np.random.default_rng(seed))
    table = Table(title="ExplorationEnv rewards: mean return per robot, usar-v1 train seeds 0-11")
    rewards = list(dict.fromkeys(r.reward for r in rows))
    table.add_column("policy")
    for name in rewards:
        table.add_column(name, justify="right")
    for policy in dict.fromkeys(r.policy for r in rows):
        cells = {r.reward: r.estimate for r in rows if r.policy == policy}
        table.add_row(
            policy,
            *(f"{e.mean:.2f} [{e.low:.2f}, {e.high:.2f}]" for e in (cells[n] for n in rewards)),
        )
    stdout.print(table)
