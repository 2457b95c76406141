"""The leaderboard's figures: every method side by side, as SVG, from a scores file.

Every figure is drawn on a :class:`matplotlib.figure.Figure` with the Agg canvas attached directly
(no pyplot state, no interactive backend) and saved as SVG with its text as paths, no date and a
fixed id salt, so the same scores always give byte-identical files. A method keeps one colour
(and marker) in every figure: :func:`method_styles`. The colours are Okabe-Ito's, which stay
distinguishable under the common forms of colour blindness; yellow is left out (too pale on
white), and past seven methods the colours repeat with another marker, hatch and line style.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from benchmark.scoring.scores import ConditionScores, Entry

METHOD_COLOURS: tuple[str, ...] = (
    "#0072B2",  # blue
    "#D55E00",  # vermillion
    "#009E73",  # bluish green
    "#CC79A7",  # reddish purple
    "#E69F00",  # orange
    "#56B4E9",  # sky blue
    "#000000",  # black
)
"""Okabe-Ito colours without yellow, in the order methods receive them."""

_MARKERS = ("o", "s", "^", "D", "v", "P", "X")
_HATCHES = ("", "///", "\\\\\\", "xxx", "...", "+++", "ooo")
_LINESTYLES: tuple[Any, ...] = ("-", (0, (5, 2)), (0, (1, 1.5)), (0, (5, 2, 1, 2)))
_CONDITION_LINESTYLES: tuple[Any, ...] = ("-", (0, (5, 2)), (0, (5, 2, 1, 2)), (0, (1, 1.2)))
"""Line styles of the conditions on a method's own figure, in the dataset's order."""

WIDTH_IN = 7.2
"""Width of a full-width figure, inches (a two-column paper's text width)."""

_STYLE: dict[str, Any] = {
    "font.family": "DejaVu Sans",
    "font.size": 9,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "legend.fontsize": 8,
    "legend.frameon": False,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "axes.grid.axis": "y",
    "grid.color": "#E3E3E3",
    "grid.linewidth": 0.6,
    "axes.axisbelow": True,
    "figure.facecolor": "white",
    "savefig.facecolor": "white",
    "svg.fonttype": "path",
    "svg.hashsalt": "mre-bench-leaderboard",
}

METRIC_LABELS: dict[str, str] = {
    "steps": "steps to full coverage",
    "distance": "team distance",
    "local_interactions": "local interactions",
    "contact_steps": "pair-steps in range",
    "objective": "objective (eq. 4)",
    "completion": "completion (%)",
    "time_to_50": "steps to 50 % coverage",
    "time_to_90": "steps to 90 % coverage",
    "time_to_100": "steps to 100 % coverage",
}
"""Axis labels of the metrics of :data:`benchmark.scoring.scores.METRICS`."""

DEGRADATION_METRICS = ("steps", "distance", "local_interactions", "objective", "completion")


@dataclass(frozen=True, slots=True)
class MethodStyle:
    colour: str
    marker: str
    hatch: str
    linestyle: Any


def method_styles(names: Sequence[str], reference: str | None = None) -> dict[str, MethodStyle]:
    """One style per method: the reference first, then the others in sorted order."""
    ordered = sorted(set(names), key=lambda n: (n != reference, n))
    styles = {}
    for i, name in enumerate(ordered):
        cycle = i // len(METHOD_COLOURS)
        styles[name] = MethodStyle(
            colour=METHOD_COLOURS[i % len(METHOD_COLOURS)],
            marker=_MARKERS[cycle % len(_MARKERS)],
            hatch=_HATCHES[cycle % len(_HATCHES)],
            linestyle=_LINESTYLES[cycle % len(_LINESTYLES)],
        )
    return styles


LABEL_WIDTH = 28
"""Characters per line of a method's name in a legend; longer names wrap."""


def _wrap(name: str, width: int = LABEL_WIDTH) -> list[str]:
    """``name`` in lines of at most ``width`` characters, broken after ``_``, ``-`` or a space
    where it can be, anywhere where it cannot."""
    lines: list[str] = []
    current = ""
    for piece in re.findall(r"[^_\- ]*[_\- ]|[^_\- ]+", name):
        while len(piece) > width:
            if current:
                lines.append(current)
                current = ""
            lines.append(piece[:width])
            piece = piece[width:]
        if len(current) + len(piece) > width:
            lines.append(current)
            current = ""
        current += piece
    if current or not lines:
        lines.append(current)
    return [line.rstrip() or line for line in lines]


def label(name: str) -> str:
    """A method's name as matplotlib text: no mathtext, never hidden from a legend (a leading
    ``_`` would hide it), wrapped past :data:`LABEL_WIDTH` characters."""
    text = "\n".join(_wrap(name)).replace("$", r"\$")
    return "\u200b" + text if text.startswith("_") else text


# ------------------------------------------------------------------------------------ helpers


@contextmanager
def _style() -> Iterator[None]:
    with matplotlib.rc_context(cast(Any, _STYLE)):
        yield


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> tuple[float, float]:
    """Write ``fig`` as SVG; returns its size in inches."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="svg", metadata={"Date": None})
    w, h = fig.get_size_inches()
    return float(w), float(h)


def conditions_of(entries: Sequence[Entry]) -> list[tuple[str, float]]:
    """(condition, p_comm) of every condition any entry has, in the order they first appear."""
    seen: dict[str, float] = {}
    for entry in entries:
        for cond in entry.conditions:
            seen.setdefault(cond.condition, cond.p_comm)
    return list(seen.items())


def _condition(entry: Entry, name: str) -> ConditionScores | None:
    return next((c for c in entry.conditions if c.condition == name), None)


def _scale(metric: str) -> float:
    return 100.0 if metric == "completion" else 1.0


def _errors(mean: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Asymmetric error bar lengths, never negative (an interval always holds its mean)."""
    return np.stack([np.maximum(mean - low, 0.0), np.maximum(high - mean, 0.0)])


def _condition_ticks(ax: Axes, conditions: Sequence[tuple[str, float]]) -> None:
    ax.set_xticks(range(len(conditions)))
    ax.set_xticklabels([f"{name}\np_comm {p:g}" for name, p in conditions])
    ax.set_xlim(-0.5, len(conditions) - 0.5)
    ax.tick_params(axis="x", length=0)


def _method_handles(entries: Sequence[Entry], styles: dict[str, MethodStyle]) -> list[Any]:
    return [
        Patch(
            facecolor=styles[e.name].colour,
            hatch=styles[e.name].hatch,
            edgecolor="white" if styles[e.name].hatch else styles[e.name].colour,
            label=label(e.name),
        )
        for e in entries
    ]


def _line_handles(
    entries: Sequence[Entry], styles: dict[str, MethodStyle], markers: bool = True
) -> list[Any]:
    return [
        Line2D(
            [], [], color=styles[e.name].colour,
            marker=styles[e.name].marker if markers else "none", markersize=4,
            linestyle=styles[e.name].linestyle, linewidth=1.4, label=label(e.name),
        )
        for e in entries
    ]  # fmt: skip


def _legend_columns(entries: Sequence[Entry]) -> int:
    """As many columns as fit under a full-width figure: four names of up to 18 characters."""
    longest = max((max(map(len, _wrap(e.name))) for e in entries), default=1)
    return max(1, min(len(entries), 4, 96 // (longest + 6)))


# ------------------------------------------------------------------------- comparison figures


def metric_bars(
    entries: Sequence[Entry],
    metrics: Sequence[str],
    styles: dict[str, MethodStyle],
    path: Path,
    directions: dict[str, str] | None = None,
) -> tuple[float, float]:
    """Grouped bars: one panel per metric, conditions on x, one bar per method with its 95 %
    interval as an error bar (the thesis' figures 17, 21 and 22)."""
    conditions = conditions_of(entries)
    n = max(len(entries), 1)
    width = 0.8 / n
    with _style():
        fig = _figure(WIDTH_IN if len(metrics) > 1 else WIDTH_IN * 0.62, 2.9)
        axes = fig.subplots(1, len(metrics), squeeze=False)[0]
        for ax, metric in zip(axes, metrics, strict=True):
            scale = _scale(metric)
            for i, entry in enumerate(entries):
                style = styles[entry.name]
                xs, mean, low, high = [], [], [], []
                for j, (cond_name, _) in enumerate(conditions):
                    cond = _condition(entry, cond_name)
                    if cond is None or metric not in cond.metrics:
                        continue
                    est = cond.metrics[metric].estimate
                    xs.append(j - 0.4 + width * (i + 0.5))
                    mean.append(est.mean * scale)
                    low.append(est.low * scale)
                    high.append(est.high * scale)
                m, lo, hi = np.array(mean), np.array(low), np.array(high)
                ax.bar(
                    xs, m, width * 0.92, color=style.colour, hatch=style.hatch,
                    edgecolor="white" if style.hatch else style.colour, linewidth=0.0,
                    label=label(entry.name),
                )  # fmt: skip
                if len(xs):
                    ax.errorbar(
                        xs, m, yerr=_errors(m, lo, hi), fmt="none", ecolor="#222222",
                        elinewidth=0.9, capsize=2.0, capthick=0.9,
                    )  # fmt: skip
            _condition_ticks(ax, conditions)
            better = (directions or {}).get(metric)
            ylabel = METRIC_LABELS.get(metric, metric)
            ax.set_ylabel(ylabel)
            ax.set_title(f"{ylabel}{f' ({better} is better)' if better else ''}")
            ax.set_xlabel("condition (communication failure p_comm)")
            ax.set_ylim(bottom=0)
        if entries:
            fig.legend(
                handles=_method_handles(entries, styles), loc="outside lower center",
                ncols=_legend_columns(entries),
            )  # fmt: skip
        return _save(fig, path)


def coverage_by_distance(
    entries: Sequence[Entry], styles: dict[str, MethodStyle], path: Path
) -> tuple[float, float]:
    """Coverage against team distance, one panel per condition, each method's mean curve with
    its 95 % band (the thesis' figure 23)."""
    conditions = conditions_of(entries)
    ncols = max(1, min(4, len(conditions)))
    nrows = max(1, math.ceil(len(conditions) / ncols))
    with _style():
        fig = _figure(WIDTH_IN, 2.35 * nrows + 0.5)
        axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True)
        for k, ax in enumerate(axes.ravel()):
            if k >= len(conditions):
                ax.set_visible(False)
                continue
            cond_name, p_comm = conditions[k]
            for entry in entries:
                cond = _condition(entry, cond_name)
                if cond is None:
                    continue
                style = styles[entry.name]
                curve = cond.coverage_by_distance
                x = np.array(curve.distance)
                ax.fill_between(
                    x, 100 * np.array(curve.low), 100 * np.array(curve.high),
                    color=style.colour, alpha=0.22, linewidth=0,
                )  # fmt: skip
                ax.plot(
                    x, 100 * np.array(curve.mean), color=style.colour,
                    linestyle=style.linestyle, linewidth=1.4, label=label(entry.name),
                )  # fmt: skip
            ax.set_title(f"{cond_name} (p_comm {p_comm:g})")
            ax.set_ylim(0, 101)
            ax.set_xlim(left=0)
            ax.grid(True, axis="both")
            if k % ncols == 0:
                ax.set_ylabel("coverage (%)")
            if k // ncols == nrows - 1 or k + ncols >= len(conditions):
                ax.set_xlabel("team distance")
                ax.xaxis.set_tick_params(labelbottom=True)
        if entries:
            fig.legend(
                handles=_line_handles(entries, styles, markers=False), loc="outside lower center",
                ncols=_legend_columns(entries),
            )  # fmt: skip
        return _save(fig, path)


def degradation(
    entries: Sequence[Entry],
    styles: dict[str, MethodStyle],
    path: Path,
    metrics: Sequence[str] = DEGRADATION_METRICS,
) -> tuple[float, float]:
    """Each metric relative to its value in the condition of least communication failure, as
    p_comm grows: the mean ratio, with the condition's interval divided by that same value.

    A method whose value there is 0 has no ratio and is left out of that panel.
    """
    conditions = sorted(conditions_of(entries), key=lambda c: c[1])
    base_name = conditions[0][0] if conditions else ""
    ncols = 3
    nrows = math.ceil((len(metrics) + 1) / ncols)
    with _style():
        fig = _figure(WIDTH_IN, 2.2 * nrows + 0.2)
        axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
        p_values = [p for _, p in conditions]
        for k, (ax, metric) in enumerate(zip(axes, metrics, strict=False)):
            left_out = []
            for entry in entries:
                style = styles[entry.name]
                base_cond = _condition(entry, base_name)
                if base_cond is None or metric not in base_cond.metrics:
                    continue
                base = base_cond.metrics[metric].estimate.mean
                if base == 0:
                    left_out.append(entry.name)
                    continue
                xs, mean, low, high = [], [], [], []
                for cond_name, p in conditions:
                    cond = _condition(entry, cond_name)
                    if cond is None or metric not in cond.metrics:
                        continue
                    est = cond.metrics[metric].estimate
                    xs.append(p)
                    mean.append(est.mean / base)
                    low.append(est.low / base)
                    high.append(est.high / base)
                m, lo, hi = np.array(mean), np.array(low), np.array(high)
                ax.errorbar(
                    xs, m, yerr=_errors(m, lo, hi), color=style.colour, marker=style.marker,
                    markersize=3.5, linestyle=style.linestyle, linewidth=1.3, elinewidth=0.9,
                    capsize=2.0, label=label(entry.name),
                )  # fmt: skip
            ax.axhline(1.0, color="#888888", linewidth=0.8, linestyle=":", zorder=0)
            ax.set_title(METRIC_LABELS.get(metric, metric).replace(" (%)", ""))
            ax.set_xticks(p_values)
            ax.set_xticklabels([f"{p:g}" for p in p_values])
            ax.set_xlabel("p_comm")
            if k % ncols == 0:
                ax.set_ylabel(f"relative to {base_name}")
            if left_out:
                ax.text(
                    0.03, 0.97, f"not shown (0 at {base_name}):\n" + "\n".join(left_out),
                    transform=ax.transAxes, fontsize=6.5, color="#555555", parse_math=False,
                    va="top",
                )  # fmt: skip
        spare = axes[len(metrics) :]
        for ax in spare:
            ax.set_axis_off()
        if entries:
            handles = _line_handles(entries, styles)
            if len(spare) and len(entries) <= 6:
                spare[0].legend(handles=handles, loc="center")
            else:
                fig.legend(
                    handles=handles, loc="outside lower center", ncols=_legend_columns(entries)
                )
        return _save(fig, path)


# -------------------------------------------------------------------------- a method's figures


def method_coverage(entry: Entry, style: MethodStyle, path: Path) -> tuple[float, float]:
    """One method's coverage against team distance, one curve (and band) per condition."""
    with _style():
        fig = _figure(WIDTH_IN * 0.55, 2.9)
        ax = fig.add_subplot()
        for k, cond in enumerate(entry.conditions):
            curve = cond.coverage_by_distance
            x = np.array(curve.distance)
            shade = 0.1 + 0.25 * (1 - k / max(len(entry.conditions) - 1, 1))
            ax.fill_between(
                x, 100 * np.array(curve.low), 100 * np.array(curve.high), color=style.colour,
                alpha=shade, linewidth=0,
            )  # fmt: skip
            ax.plot(
                x, 100 * np.array(curve.mean), color=style.colour,
                linestyle=_CONDITION_LINESTYLES[k % len(_CONDITION_LINESTYLES)], linewidth=1.4,
                label=f"{cond.condition} (p_comm {cond.p_comm:g})",
            )  # fmt: skip
        ax.set_xlabel("team distance")
        ax.set_ylabel("coverage (%)")
        ax.set_ylim(0, 101)
        ax.set_xlim(left=0)
        ax.grid(True, axis="both")
        ax.set_title(f"{label(entry.name)}: coverage against team distance")
        ax.legend(loc="lower right")
        return _save(fig, path)


def method_per_map(
    entry: Entry, style: MethodStyle, path: Path, metric: str = "steps"
) -> tuple[float, float]:
    """One method's mean of ``metric`` on each map, one marker per condition."""
    with _style():
        fig = _figure(WIDTH_IN * 0.55, 2.9)
        ax = fig.add_subplot()
        n = max(len(entry.conditions), 1)
        n_maps = 0
        for k, cond in enumerate(entry.conditions):
            per_map = np.array(cond.metrics[metric].per_map) * _scale(metric)
            n_maps = max(n_maps, len(per_map))
            xs = np.arange(len(per_map)) - 0.3 + 0.6 * (k + 0.5) / n
            ax.plot(
                xs, per_map, linestyle="none", marker=_MARKERS[k % len(_MARKERS)], markersize=4.5,
                markerfacecolor=style.colour if k % 2 == 0 else "white",
                markeredgecolor=style.colour, markeredgewidth=1.0,
                label=f"{cond.condition} (p_comm {cond.p_comm:g})",
            )  # fmt: skip
        top = max((max(c.metrics[metric].per_map, default=0.0) for c in entry.conditions),
                  default=0.0) * _scale(metric)  # fmt: skip
        ax.set_xticks(range(n_maps))
        ax.set_xlabel("map")
        ax.set_ylabel(f"mean {METRIC_LABELS.get(metric, metric)}")
        ax.set_ylim(0, top * 1.06 if top > 0 else 1.0)
        ax.set_title(f"{label(entry.name)}: {METRIC_LABELS.get(metric, metric)} per map")
        ax.legend(loc="lower right", fontsize=7, ncols=2)
        return _save(fig, path)
