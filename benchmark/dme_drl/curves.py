"""The learning curve of a training run (as in the thesis' figures 13 to 15): team reward, steps
and distance per episode, and the actor's and critic's losses, each with a moving average."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from benchmark.leaderboard.plots import WIDTH_IN, _figure, _style

WINDOW = 50


def read_log(path: Path) -> dict[str, np.ndarray]:
    """The log's columns as float arrays (empty cells, e.g. losses before learning, NaN)."""
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path}: no episodes logged")
    return {
        name: np.array([float(r[name]) if r[name] != "" else np.nan for r in rows])
        for name in ("episode", "team_reward", "steps", "distance", "actor_loss", "critic_loss")
    }


def moving_average(values: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """Mean of the last ``window`` finite values at each point (fewer at the start)."""
    out = np.full(len(values), np.nan)
    for i in range(len(values)):
        chunk = values[max(0, i - window + 1) : i + 1]
        chunk = chunk[np.isfinite(chunk)]
        if len(chunk):
            out[i] = chunk.mean()
    return out


def plot_learning_curve(log: Path, path: Path, warmup: int | None = None) -> None:
    """Four panels from ``log.csv``, written as PNG or SVG by ``path``'s suffix."""
    data = read_log(log)
    x = data["episode"] + 1
    panels = (
        ("team_reward", "team reward per episode"),
        ("steps", "steps to complete (T_max if not)"),
        ("distance", "team distance per episode"),
    )
    with _style():
        fig = _figure(WIDTH_IN, 5.2)
        axes = fig.subplots(2, 2, sharex=True).ravel()
        for ax, (name, title) in zip(axes, panels, strict=False):
            ax.plot(x, data[name], color="#56B4E9", lw=0.6, alpha=0.6, label="episode")
            ax.plot(x, moving_average(data[name]), color="#0072B2", lw=1.6,
                    label=f"mean of last {WINDOW}")  # fmt: skip
            ax.set_title(title)
        ax = axes[3]
        ax.plot(x, moving_average(data["critic_loss"]), color="#D55E00", lw=1.4,
                label="critic (MSE)")  # fmt: skip
        ax.set_ylabel("critic loss")
        twin = ax.twinx()
        twin.plot(x, moving_average(data["actor_loss"]), color="#009E73", lw=1.4,
                  label="actor (-Q)")  # fmt: skip
        twin.set_ylabel("actor loss")
        ax.set_title(f"losses (mean of last {WINDOW} episodes)")
        ax.legend(handles=[*ax.get_lines(), *twin.get_lines()], loc="center right")
        axes[0].legend(loc="lower right")
        for ax in axes:
            if warmup:
                ax.axvline(warmup, color="#999999", lw=0.8, ls=":")
        for ax in axes[2:]:
            ax.set_xlabel("episode")
        path.parent.mkdir(parents=True, exist_ok=True)
        suffix = path.suffix.lstrip(".").lower()
        fig.savefig(
            path, format=suffix, dpi=150, metadata={} if suffix == "png" else {"Date": None}
        )
