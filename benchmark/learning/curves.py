"""Learning curves, whatever the method: a training log read as columns, moving averages, and
the four-panel figure both trainers draw (three quantities with their moving average, and two
losses on twin axes).

A method says which columns its log has and what each panel shows (``benchmark.dme_drl.curves``
per episode, ``benchmark.mappo.curves`` per iteration); the look is every chart's
(``benchmark.render.style``).
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmark.render.style import WIDTH_IN, chart_style, figure, save_chart


def read_log(path: Path, columns: Sequence[str], rows_are: str) -> dict[str, np.ndarray]:
    """The log's ``columns`` as float arrays (empty cells NaN: a loss before learning starts, an
    iteration in which no episode ended); a log without a row is refused, saying no
    ``rows_are`` were logged."""
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path}: no {rows_are} logged")
    return {
        name: np.array([float(r[name]) if r[name] != "" else np.nan for r in rows])
        for name in columns
    }


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Mean of the last ``window`` finite values at each point (fewer at the start)."""
    out = np.full(len(values), np.nan)
    for i in range(len(values)):
        chunk = values[max(0, i - window + 1) : i + 1]
        chunk = chunk[np.isfinite(chunk)]
        if len(chunk):
            out[i] = chunk.mean()
    return out


@dataclass(frozen=True)
class Panel:
    """One of the three quantity panels: every point, and their moving average."""

    values: np.ndarray
    title: str


@dataclass(frozen=True)
class Losses:
    """The fourth panel: two losses' moving averages, the second on a twin axis."""

    left: np.ndarray
    left_label: str
    left_axis: str
    right: np.ndarray
    right_label: str
    right_axis: str
    title: str
    legend: str
    """Where the panel's legend goes (matplotlib's ``loc``)."""


def plot_learning_curve(path: Path, x: np.ndarray, panels: Sequence[Panel], losses: Losses,
                        window: int, point: str, x_label: str,
                        warmup: int | None = None) -> None:  # fmt: skip
    """Three panels of ``panels`` (each ``point``, e.g. an episode, and the mean of the last
    ``window``) and ``losses``, over ``x``; a dotted line at ``warmup`` if given; written as PNG
    or SVG by ``path``'s suffix."""
    with chart_style():
        fig = figure(WIDTH_IN, 5.2)
        axes = fig.subplots(2, 2, sharex=True).ravel()
        for ax, panel in zip(axes, panels, strict=False):
            ax.plot(x, panel.values, color="#56B4E9", lw=0.6, alpha=0.6, label=point)
            ax.plot(x, moving_average(panel.values, window), color="#0072B2", lw=1.6,
                    label=f"mean of last {window}")  # fmt: skip
            ax.set_title(panel.title)
        ax = axes[3]
        ax.plot(x, moving_average(losses.left, window), color="#D55E00", lw=1.4,
                label=losses.left_label)  # fmt: skip
        ax.set_ylabel(losses.left_axis)
        twin = ax.twinx()
        twin.plot(x, moving_average(losses.right, window), color="#009E73", lw=1.4,
                  label=losses.right_label)  # fmt: skip
        twin.set_ylabel(losses.right_axis)
        ax.set_title(losses.title)
        ax.legend(handles=[*ax.get_lines(), *twin.get_lines()], loc=losses.legend)
        axes[0].legend(loc="lower right")
        for ax in axes:
            if warmup:
                ax.axvline(warmup, color="#999999", lw=0.8, ls=":")
        for ax in axes[2:]:
            ax.set_xlabel(x_label)
        save_chart(fig, path)
