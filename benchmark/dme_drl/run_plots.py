"""Several training runs side by side (seeds, or variants of one configuration): the figure and
the numbers behind a training-stability study.

A run is a folder holding ``log.csv`` and, for a selecting run, ``selection.csv``: a training
run folder, or what ``train --ship`` copied into a track (``TRACK/training/run-S/``). For each,
:func:`summarise` gives the validation steps of the selected and the last checkpoint (a rise
from one to the other is degradation the rule guarded against) and the critic's and actor's mean
loss over consecutive windows of episodes; :func:`plot_runs` draws the training steps, the
validation steps per checkpoint and both losses, one line per run; :func:`plot_policy` how
decided each run's actors are per checkpoint (``benchmark.dme_drl.policy_stats``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmark.dme_drl.curves import WINDOW, read_log
from benchmark.dme_drl.policy_stats import CheckpointPolicy
from benchmark.dme_drl.train import LOG_NAME
from benchmark.learning.curves import moving_average
from benchmark.learning.selection import SELECTION_NAME, Checkpoint, best, read_selection
from benchmark.render.style import WIDTH_IN, chart_style, figure, save_chart

# Okabe-Ito, colour-blind safe, in the order runs are given
COLOURS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#F0E442", "#000000")


class RunFolderError(Exception):
    """A folder that is not a training run; the message names it and what is missing."""


@dataclass(frozen=True)
class RunSummary:
    label: str
    episodes: int
    checkpoints: list[Checkpoint]
    """Empty for a run without selection."""
    window: int
    critic_loss: list[float]
    """Mean critic loss over each window of ``window`` episodes (NaN where none was logged)."""
    actor_loss: list[float]
    steps: list[float]
    """Mean training steps over each window."""

    @property
    def selected(self) -> Checkpoint | None:
        return best(self.checkpoints) if self.checkpoints else None

    @property
    def last(self) -> Checkpoint | None:
        return self.checkpoints[-1] if self.checkpoints else None


def _window_means(values: np.ndarray, window: int) -> list[float]:
    means = []
    for start in range(0, len(values), window):
        chunk = values[start : start + window]
        chunk = chunk[np.isfinite(chunk)]
        means.append(float(chunk.mean()) if len(chunk) else float("nan"))
    return means


def read_run(folder: Path) -> tuple[dict[str, np.ndarray], list[Checkpoint]]:
    """A run's training log and its checkpoints' validation results (none without selection)."""
    log = folder / LOG_NAME
    if not log.is_file():
        raise RunFolderError(f"{folder}: not a training run (no {LOG_NAME})")
    try:
        data = read_log(log)
    except (KeyError, ValueError) as exc:
        raise RunFolderError(f"{log}: not a training log ({exc})") from None
    selection = folder / SELECTION_NAME
    return data, read_selection(selection) if selection.is_file() else []


def summarise(folder: Path, label: str, window: int = 100) -> RunSummary:
    data, checkpoints = read_run(folder)
    return RunSummary(
        label, len(data["episode"]), checkpoints, window,
        _window_means(data["critic_loss"], window), _window_means(data["actor_loss"], window),
        _window_means(data["steps"], window),
    )  # fmt: skip


def plot_runs(folders: Sequence[Path], labels: Sequence[str], path: Path,
              warmup: int | None = None) -> None:  # fmt: skip
    """Four panels, one line per run, written as PNG or SVG by ``path``'s suffix."""
    runs = [read_run(f) for f in folders]
    with chart_style():
        fig = figure(WIDTH_IN, 5.4)
        axes = fig.subplots(2, 2, sharex=True).ravel()
        for i, ((data, checkpoints), name) in enumerate(zip(runs, labels, strict=True)):
            colour = COLOURS[i % len(COLOURS)]
            x = data["episode"] + 1
            axes[0].plot(x, moving_average(data["steps"], WINDOW), color=colour, lw=1.3, label=name)
            if checkpoints:
                chosen = best(checkpoints)
                axes[1].plot([c.episode for c in checkpoints], [c.steps for c in checkpoints],
                             color=colour, lw=1.3, marker="o", markersize=2.5)  # fmt: skip
                axes[1].plot([chosen.episode], [chosen.steps], color=colour, marker="*",
                             markersize=9, markeredgecolor="black", mew=0.5)  # fmt: skip
            axes[2].plot(x, moving_average(data["critic_loss"], WINDOW), color=colour, lw=1.3)
            axes[3].plot(x, moving_average(data["actor_loss"], WINDOW), color=colour, lw=1.3)
        titles = (
            "training steps (mean of last 50 episodes)",
            "validation mean steps (star: selected)",
            "critic loss, MSE (mean of last 50)",
            "actor loss, -Q (mean of last 50)",
        )
        for ax, title in zip(axes, titles, strict=True):
            ax.set_title(title)
            if warmup:
                ax.axvline(warmup, color="#999999", lw=0.8, ls=":")
        for ax in axes[2:]:
            ax.set_xlabel("training episode")
        axes[0].legend(loc="upper right", fontsize="small")
        save_chart(fig, path)


def plot_policy(runs: Sequence[Sequence[CheckpointPolicy]], labels: Sequence[str], path: Path,
                warmup: int | None = None) -> None:  # fmt: skip
    """Per checkpoint, the share of decisions that explore (1 - top probability) and the
    agreement with the selected checkpoint, one line per run."""
    with chart_style():
        fig = figure(WIDTH_IN, 2.8)
        axes = fig.subplots(1, 2, sharex=True)
        for i, (rows, name) in enumerate(zip(runs, labels, strict=True)):
            colour = COLOURS[i % len(COLOURS)]
            x = [r.episode for r in rows]
            style = {"color": colour, "lw": 1.3, "marker": "o", "markersize": 2.5}
            axes[0].plot(x, [1.0 - r.top for r in rows], label=name, **style)
            axes[1].plot(x, [r.agree for r in rows], **style)
        axes[0].set_title("exploring decisions, 1 - top probability")
        axes[1].set_title("same direction as the selected checkpoint")
        for ax in axes:
            ax.set_xlabel("training episode")
            ax.set_ylim(0.0, 1.0)
            if warmup:
                ax.axvline(warmup, color="#999999", lw=0.8, ls=":")
        axes[0].legend(loc="upper right", fontsize="small")
        save_chart(fig, path)
