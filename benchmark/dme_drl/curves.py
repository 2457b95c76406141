"""The learning curve of a training run (as in the thesis' figures 13 to 15): team reward, steps
and distance per episode, and the actor's and critic's losses, each with a moving average
(drawn as every method's curve is, ``benchmark.learning.curves``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from benchmark.learning import curves
from benchmark.learning.curves import Losses, Panel

WINDOW = 50
COLUMNS = ("episode", "team_reward", "steps", "distance", "actor_loss", "critic_loss")


def read_log(path: Path) -> dict[str, np.ndarray]:
    """The log's columns as float arrays (empty cells, e.g. losses before learning, NaN)."""
    return curves.read_log(path, COLUMNS, "episodes")


def plot_learning_curve(log: Path, path: Path, warmup: int | None = None) -> None:
    """Four panels from ``log.csv``, written as PNG or SVG by ``path``'s suffix."""
    data = read_log(log)
    panels = [
        Panel(data["team_reward"], "team reward per episode"),
        Panel(data["steps"], "steps to complete (T_max if not)"),
        Panel(data["distance"], "team distance per episode"),
    ]
    losses = Losses(data["critic_loss"], "critic (MSE)", "critic loss", data["actor_loss"],
                    "actor (-Q)", "actor loss", f"losses (mean of last {WINDOW} episodes)",
                    "center right")  # fmt: skip
    curves.plot_learning_curve(path, data["episode"] + 1, panels, losses, WINDOW, "episode",
                               "episode", warmup)  # fmt: skip
