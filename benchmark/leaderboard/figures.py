"""The figures the pages show: each one drawn by :mod:`benchmark.leaderboard.plots`, with its
title, caption and size; a dataset's comparison figures and a method's own."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from benchmark.leaderboard import plots
from benchmark.leaderboard.plot_style import MethodStyle
from benchmark.leaderboard.text import PLOTS, slug
from benchmark.scoring.scores import METRICS, Entry

FIGURE_SCALE = 1.3
"""CSS pixels per figure pixel (96 per inch): figures are drawn at paper size, shown larger."""

RUN_DOTS = (
    " Where a method has several training runs, a dot over its bar marks each run's mean, and "
    "its interval takes the runs' variation in."
)
"""What the bar figures' captions say of their per-run points."""

Draw = Callable[[Path], tuple[float, float]]
"""Draws a figure into the path given; returns its size in inches."""


@dataclass
class FigureView:
    file: str
    title: str
    caption: str
    size: tuple[float, float]
    """Inches, as drawn."""

    @property
    def width(self) -> int:
        return round(self.size[0] * 96 * FIGURE_SCALE)

    @property
    def height(self) -> int:
        return round(self.size[1] * 96 * FIGURE_SCALE)


def _drawn(work: Path, file: str, title: str, caption: str, draw: Draw) -> FigureView:
    """The figure ``file`` (relative to the site folder ``work``), drawn."""
    return FigureView(file, title, caption, draw(work / file))


def dataset_figures(
    dataset: str, entries: list[Entry], styles: dict[str, MethodStyle], work: Path,
    step: Callable[[str], None],
) -> list[FigureView]:  # fmt: skip
    """The comparison figures of one dataset's ``entries`` (in the order they are drawn)."""
    base = slug(dataset)
    directions = {m: "higher" if up else "lower" for m, (_, up, _) in METRICS.items()}
    views = []

    def figure(name: str, title: str, caption: str, draw: Draw) -> None:
        step(f"figure {name} ({dataset})")
        views.append(_drawn(work, f"{PLOTS}/{base}-{name}.svg", title, caption, draw))

    figure(
        "steps-distance", "Steps and distance per condition",
        "Mean steps to full coverage (T_max where never reached) and mean team distance per "
        f"condition, with 95 % intervals; lower is better (the thesis' figure 17).{RUN_DOTS}",
        lambda p: plots.metric_bars(entries, ["steps", "distance"], styles, p, directions),
    )  # fmt: skip
    figure(
        "local-interactions", "Local interactions per condition",
        "Mean number of times a pair of robots came into communication range, with 95 % "
        f"intervals (the thesis' figure 21).{RUN_DOTS}",
        lambda p: plots.metric_bars(entries, ["local_interactions"], styles, p, directions),
    )  # fmt: skip
    figure(
        "objective", "Objective per condition",
        "Mean objective (the thesis' equation 4: coverage per team distance, summed over 9000 "
        "points of the episode), with 95 % intervals; higher is better (the thesis' figure 22)."
        f"{RUN_DOTS}",
        lambda p: plots.metric_bars(entries, ["objective"], styles, p, directions),
    )  # fmt: skip
    figure(
        "coverage", "Coverage against team distance",
        "Mean coverage reached by each team distance, one panel per condition, with a 95 % "
        "stratified bootstrap band; after its episode ends a team keeps its last coverage (the "
        "thesis' figure 23).",
        lambda p: plots.coverage_by_distance(entries, styles, p),
    )  # fmt: skip
    figure(
        "degradation", "Degradation as communication fails",
        "Each metric relative to its value in the condition with the least communication "
        "failure, as p_comm grows; bars are that condition's 95 % interval divided by the same "
        "value. A method whose value there is 0 has no ratio and is not drawn in that panel.",
        lambda p: plots.degradation(entries, styles, p),
    )  # fmt: skip
    return views


def method_figures(
    entry: Entry, style: MethodStyle, work: Path, step: Callable[[str], None]
) -> list[FigureView]:
    """The figures of one entry's own page: its coverage, and its steps per map."""
    base = f"{PLOTS}/{slug(entry.name)}-{slug(entry.dataset)}-{slug(entry.split)}"
    step(f"figures of {entry.name}")
    coverage = _drawn(
        work, f"{base}-coverage.svg", "Coverage against team distance",
        "Mean coverage reached by each team distance in every condition, with 95 % bands.",
        lambda p: plots.method_coverage(entry, style, p),
    )  # fmt: skip
    step(f"figures of {entry.name}")
    per_map = _drawn(
        work, f"{base}-per-map.svg", "Steps per map",
        "Mean steps to full coverage on each map (over its starts and replicates), one "
        "marker per condition.",
        lambda p: plots.method_per_map(entry, style, p),
    )  # fmt: skip
    return [coverage, per_map]
