"""The learning curve of a MAPPO run: per iteration, the finished episodes' mean team reward,
steps and share explored to the end, and the critic's loss and the policy's entropy, each with
a moving average, over the team steps collected so far (drawn as every method's curve is,
``benchmark.learning.curves``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from benchmark.learning import curves
from benchmark.learning.curves import Losses, Panel

WINDOW = 10
"""Iterations in the moving average (about 100 episodes)."""
COLUMNS = ("iteration", "frames", "episodes", "completed", "steps", "score_return",
           "value_loss", "entropy")  # fmt: skip


def read_log(path: Path) -> dict[str, np.ndarray]:
    """The log's columns as float arrays (empty cells NaN: an iteration with no episode ended)."""
    return curves.read_log(path, COLUMNS, "iterations")


def plot_learning_curve(log: Path, path: Path) -> None:
    """Four panels from ``log.csv``, written as PNG or SVG by ``path``'s suffix."""
    data = read_log(log)
    with np.errstate(invalid="ignore", divide="ignore"):
        share = data["completed"] / data["episodes"]
    panels = [
        Panel(data["score_return"], "return per episode (score reward, each robot)"),
        Panel(data["steps"], "steps per episode (T_max if not complete)"),
        Panel(share, "episodes explored to the end"),
    ]
    losses = Losses(data["value_loss"], "value loss", "value loss", data["entropy"],
                    "policy entropy", "entropy (nats)",
                    f"critic and policy (mean of last {WINDOW} iterations)",
                    "upper right")  # fmt: skip
    curves.plot_learning_curve(path, data["frames"] / 1000, panels, losses, WINDOW, "iteration",
                               "team steps collected (thousands)")  # fmt: skip
