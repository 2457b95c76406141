"""The learning curve of a MAPPO run: per iteration, the finished episodes' mean team reward,
steps and share explored to the end, and the critic's loss and the policy's entropy, each with
a moving average, over the team steps collected so far."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from benchmark.dme_drl.curves import moving_average
from benchmark.leaderboard.plots import WIDTH_IN, _figure, _style

WINDOW = 10
"""Iterations in the moving average (about 100 episodes)."""
COLUMNS = ("iteration", "frames", "episodes", "completed", "steps", "team_reward", "loss_critic",
           "entropy")  # fmt: skip


def read_log(path: Path) -> dict[str, np.ndarray]:
    """The log's columns as float arrays (empty cells NaN: an iteration with no episode ended)."""
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path}: no iterations logged")
    return {
        name: np.array([float(r[name]) if r[name] != "" else np.nan for r in rows])
        for name in COLUMNS
    }


def plot_learning_curve(log: Path, path: Path) -> None:
    """Four panels from ``log.csv``, written as PNG or SVG by ``path``'s suffix."""
    data = read_log(log)
    x = data["frames"] / 1000
    with np.errstate(invalid="ignore", divide="ignore"):
        share = data["completed"] / data["episodes"]
    panels = (
        (data["team_reward"], "reward per episode (all robots)"),
        (data["steps"], "steps per episode (T_max if not complete)"),
        (share, "episodes explored to the end"),
    )
    with _style():
        fig = _figure(WIDTH_IN, 5.2)
        axes = fig.subplots(2, 2, sharex=True).ravel()
        for ax, (values, title) in zip(axes, panels, strict=False):
            ax.plot(x, values, color="#56B4E9", lw=0.6, alpha=0.6, label="iteration")
            ax.plot(x, moving_average(values, WINDOW), color="#0072B2", lw=1.6,
                    label=f"mean of last {WINDOW}")  # fmt: skip
            ax.set_title(title)
        ax = axes[3]
        ax.plot(x, moving_average(data["loss_critic"], WINDOW), color="#D55E00", lw=1.4,
                label="critic loss")  # fmt: skip
        ax.set_ylabel("critic loss")
        twin = ax.twinx()
        twin.plot(x, moving_average(data["entropy"], WINDOW), color="#009E73", lw=1.4,
                  label="policy entropy")  # fmt: skip
        twin.set_ylabel("entropy (nats)")
        ax.set_title(f"critic and policy (mean of last {WINDOW} iterations)")
        ax.legend(handles=[*ax.get_lines(), *twin.get_lines()], loc="upper right")
        axes[0].legend(loc="lower right")
        for ax in axes[2:]:
            ax.set_xlabel("team steps collected (thousands)")
        path.parent.mkdir(parents=True, exist_ok=True)
        suffix = path.suffix.lstrip(".").lower()
        fig.savefig(
            path, format=suffix, dpi=150, metadata={} if suffix == "png" else {"Date": None}
        )
