"""``mre-bench``: the root command, which registers every command and group of the command line.

Each command lives in a module of its own; this one only names them, in the order ``--help`` lists.
"""

from __future__ import annotations

import sys

import typer

from benchmark.cli.check import check_command
from benchmark.cli.compare import compare_runs
from benchmark.cli.console import err, styled
from benchmark.cli.dataset import app as dataset_app
from benchmark.cli.env import app as env_app
from benchmark.cli.episode import episode
from benchmark.cli.heldout import app as heldout_app
from benchmark.cli.leaderboard import app as leaderboard_app
from benchmark.cli.perf import perf_command
from benchmark.cli.pr_check import pr_check_command
from benchmark.cli.run import run
from benchmark.cli.score import score
from benchmark.cli.train import compare_command, train_command
from benchmark.cli.train_policy import train_policy_command
from benchmark.cli.train_runs import train_runs_command
from benchmark.cli.verify import verify

app = typer.Typer(
    help="MRE-Bench: decentralized multi-robot exploration under frozen, seeded conditions.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
app.add_typer(dataset_app, name="dataset", help="List, inspect, verify and rebuild datasets.")
app.command(name="check")(check_command)
app.add_typer(env_app, name="env", help="The PettingZoo environment: its rewards' returns.")
app.command(name="train")(train_command)
app.command(name="train-compare")(compare_command)
app.command(name="train-runs")(train_runs_command)
app.command(name="train-policy")(train_policy_command)
app.add_typer(leaderboard_app, name="leaderboard", help="Build the static leaderboard site.")
app.add_typer(
    heldout_app,
    name="heldout",
    help="Held-out test sets: maps drawn at evaluation time from a secret seed.",
)
app.command(name="episode")(episode)
app.command(name="perf")(perf_command)
app.command(name="run")(run)
app.command(name="verify")(verify)
app.command(name="pr-check")(pr_check_command)
app.command(name="score")(score)
app.command(name="compare")(compare_runs)


def main() -> None:
    from benchmark.numerics import pin_cpu_numerics

    pin_cpu_numerics()  # before any command imports torch
    try:
        app()
    except KeyboardInterrupt:
        err.print("interrupted")
        sys.exit(130)
    except OSError as exc:  # the last net: a path that cannot be read or written is one line
        where = f"{exc.filename}: " if exc.filename else ""
        err.print(styled("bold red", "error:", f" {where}{exc.strerror or exc}"))
        sys.exit(2)
