"""The leaderboard's figures: every method side by side, as SVG, from a scores file.

How they look is :mod:`benchmark.leaderboard.plot_style` (each method's style, the SVG files)
over the chart style every chart shares (:mod:`benchmark.render.style`, which makes the files
byte-identical).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes

from benchmark.leaderboard.conditions_text import condition_words
from benchmark.leaderboard.plot_style import (
    _CONDITION_LINESTYLES,
    _MARKERS,
    METRIC_LABELS,
    MethodStyle,
    _legend_columns,
    _line_handles,
    _method_handles,
    _save,
    label,
)
from benchmark.render.style import WIDTH_IN, chart_style, figure
from benchmark.scoring.scores import ConditionScores, Entry

DEGRADATION_METRICS = ("steps", "distance", "local_interactions", "objective", "completion")


def conditions_of(entries: Sequence[Entry]) -> list[tuple[str, float]]:
    """(condition, p_comm) of every condition any entry has, in the order they first appear."""
    seen: dict[str, float] = {}
    for entry in entries:
        for cond in entry.conditions:
            seen.setdefault(cond.condition, cond.p_comm)
    return list(seen.items())


def condition(entry: Entry, name: str) -> ConditionScores | None:
    """``entry``'s scores in condition ``name``; None if it has none there."""
    return next((c for c in entry.conditions if c.condition == name), None)


def _scale(metric: str) -> float:
    return 100.0 if metric == "completion" else 1.0


def _errors(mean: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Asymmetric error bar lengths, never negative (an interval always holds its mean)."""
    return np.stack([np.maximum(mean - low, 0.0), np.maximum(high - mean, 0.0)])


def _points(
    entry: Entry, metric: str, at: Sequence[tuple[str, float]], scale: float = 1.0,
    base: float = 1.0,
) -> tuple[list[float], np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """(x, mean, low, high) of ``metric`` at each (condition, x) of ``at`` that ``entry`` has
    it in, each estimate times ``scale`` over ``base`` (exact where either is 1)."""
    xs, mean, low, high = [], [], [], []
    for cond_name, x in at:
        cond = condition(entry, cond_name)
        if cond is None or metric not in cond.metrics:
            continue
        est = cond.metrics[metric].estimate
        xs.append(x)
        mean.append(est.mean * scale / base)
        low.append(est.low * scale / base)
        high.append(est.high * scale / base)
    return xs, np.array(mean), np.array(low), np.array(high)


def run_points(
    entry: Entry, metric: str, at: Sequence[tuple[str, float]], spread: float, scale: float = 1.0
) -> tuple[list[float], list[float]]:
    """(x, y) of each training run's mean of ``metric`` at each (condition, x) of ``at``, spread
    across ``spread`` around x; none where the method has one run."""
    xs: list[float] = []
    ys: list[float] = []
    for cond_name, x in at:
        cond = condition(entry, cond_name)
        runs = cond.metrics[metric].runs if cond and metric in cond.metrics else None
        if runs is None or runs.n_runs < 2:
            continue
        offsets = np.linspace(-spread / 2, spread / 2, runs.n_runs)
        xs += [x + float(o) for o in offsets]
        ys += [v * scale for v in runs.per_run]
    return xs, ys


def _run_points(
    ax: Axes, entry: Entry, metric: str, at: Sequence[tuple[str, float]], width: float,
    scale: float,
) -> float:  # fmt: skip
    """Draw each training run's mean over its bar (a method with several runs); the highest."""
    xs, ys = run_points(entry, metric, at, width * 0.6, scale)
    if not xs:
        return 0.0
    ax.plot(
        xs, ys, linestyle="none", marker="o", markersize=3.2, markerfacecolor="white",
        markeredgecolor="#222222", markeredgewidth=0.7, zorder=3,
    )  # fmt: skip
    return max(ys)


def words(entries: Sequence[Entry], name: str, p_comm: float) -> str:
    """A condition's few words (:mod:`benchmark.leaderboard.conditions_text`), for a tick."""
    dataset = entries[0].dataset if entries else ""
    return condition_words(dataset, name, p_comm).short


def _condition_ticks(
    ax: Axes, conditions: Sequence[tuple[str, float]], entries: Sequence[Entry]
) -> None:
    ax.set_xticks(range(len(conditions)))
    ax.set_xticklabels([f"{name}\n{words(entries, name, p)}" for name, p in conditions])
    ax.set_xlim(-0.5, len(conditions) - 0.5)
    ax.tick_params(axis="x", length=0)


# ------------------------------------------------------------------------- comparison figures


def metric_bars(
    entries: Sequence[Entry],
    metrics: Sequence[str],
    styles: dict[str, MethodStyle],
    path: Path,
    directions: dict[str, str] | None = None,
) -> tuple[float, float]:
    """Grouped bars: one full-width panel per metric (stacked), conditions on x, one bar per
    method with its 95 % interval as an error bar (the thesis' figures 17, 21 and 22)."""
    conditions = conditions_of(entries)
    n = max(len(entries), 1)
    width = 0.8 / n
    with chart_style():
        fig = figure(WIDTH_IN, 2.5 * len(metrics) + 0.5)
        axes = fig.subplots(len(metrics), 1, squeeze=False)[:, 0]
        for ax, metric in zip(axes, metrics, strict=True):
            scale = _scale(metric)
            top = 0.0
            for i, entry in enumerate(entries):
                style = styles[entry.name]
                at = [(c, j - 0.4 + width * (i + 0.5)) for j, (c, _) in enumerate(conditions)]
                xs, m, lo, hi = _points(entry, metric, at, scale=scale)
                ax.bar(
                    xs, m, width * 0.92, color=style.colour, hatch=style.hatch,
                    edgecolor="white" if style.hatch else style.colour, linewidth=0.0,
                    label=label(entry.name),
                )  # fmt: skip
                if len(xs):
                    top = max(top, float(np.max(np.maximum(hi, m))))
                    ax.errorbar(
                        xs, m, yerr=_errors(m, lo, hi), fmt="none", ecolor="#222222",
                        elinewidth=0.9, capsize=2.0, capthick=0.9,
                    )  # fmt: skip
                top = max(top, _run_points(ax, entry, metric, at, width, scale))
            _condition_ticks(ax, conditions, entries)
            better = (directions or {}).get(metric)
            ylabel = METRIC_LABELS.get(metric, metric)
            ax.set_ylabel(ylabel)
            ax.set_title(f"{ylabel}{f' ({better} is better)' if better else ''}", loc="left")
            ax.set_ylim(0, top * 1.08 if top > 0 else 1.0)  # room above the tallest bar
        axes[-1].set_xlabel("condition (share of exchanges that succeed; failed scans and moves)")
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
    with chart_style():
        fig = figure(WIDTH_IN, 2.35 * nrows + 0.5)
        axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True)
        for k, ax in enumerate(axes.ravel()):
            if k >= len(conditions):
                ax.set_visible(False)
                continue
            cond_name, p_comm = conditions[k]
            for entry in entries:
                cond = condition(entry, cond_name)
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
            ax.set_title(f"{cond_name}\n{words(entries, cond_name, p_comm)}", fontsize=7.5)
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
    # Sorted by p_comm, ties (ideal and comm-100 both have p_comm 0) in the dataset's order; each
    # condition has its own x, so two conditions with one p_comm never share a point.
    conditions = sorted(conditions_of(entries), key=lambda c: c[1])
    ncols = 2  # wide enough panels for five condition names side by side
    nrows = math.ceil((len(metrics) + 1) / ncols)
    with chart_style():
        fig = figure(WIDTH_IN, 2.2 * nrows + 0.2)
        axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
        for k, (ax, metric) in enumerate(zip(axes, metrics, strict=False)):
            _degradation_panel(ax, metric, entries, styles, conditions, k % ncols == 0)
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


def _degradation_panel(
    ax: Axes, metric: str, entries: Sequence[Entry], styles: dict[str, MethodStyle],
    conditions: Sequence[tuple[str, float]], first_in_row: bool,
) -> None:  # fmt: skip
    """One metric of :func:`degradation`: each method's ratios to its value in the first of
    ``conditions`` (sorted by p_comm), at each p_comm."""
    base_name = conditions[0][0] if conditions else ""
    at = [(name, float(k)) for k, (name, _) in enumerate(conditions)]
    left_out = []
    for entry in entries:
        style = styles[entry.name]
        base_cond = condition(entry, base_name)
        if base_cond is None or metric not in base_cond.metrics:
            continue
        base = base_cond.metrics[metric].estimate.mean
        if base == 0:
            left_out.append(entry.name)
            continue
        xs, m, lo, hi = _points(entry, metric, at, base=base)
        ax.errorbar(
            xs, m, yerr=_errors(m, lo, hi), color=style.colour, marker=style.marker,
            markersize=3.5, linestyle=style.linestyle, linewidth=1.3, elinewidth=0.9,
            capsize=2.0, label=label(entry.name),
        )  # fmt: skip
    ax.axhline(1.0, color="#888888", linewidth=0.8, linestyle=":", zorder=0)
    ax.set_title(METRIC_LABELS.get(metric, metric).replace(" (%)", ""))
    ax.set_xticks(range(len(conditions)))
    ax.set_xticklabels([f"{name}\n{words(entries, name, p)}".replace(", ", "\n")
                        for name, p in conditions], fontsize=6.5)  # fmt: skip
    ax.set_xlim(-0.3, len(conditions) - 0.7)
    xlabel = "condition"
    if left_out:
        xlabel += f"\nnot shown (0 at {base_name}): " + ", ".join(left_out)
    ax.set_xlabel(xlabel, fontsize=7, parse_math=False)
    if first_in_row:
        ax.set_ylabel(f"relative to {base_name}")


# -------------------------------------------------------------------------- a method's figures


def method_coverage(entry: Entry, style: MethodStyle, path: Path) -> tuple[float, float]:
    """One method's coverage against team distance, one curve (and band) per condition."""
    with chart_style():
        fig = figure(WIDTH_IN, 2.9)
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
                label=f"{cond.condition} ({words([entry], cond.condition, cond.p_comm)})",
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
    with chart_style():
        fig = figure(WIDTH_IN, 2.9)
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
                label=f"{cond.condition} ({words([entry], cond.condition, cond.p_comm)})",
            )  # fmt: skip
        top = max((max(c.metrics[metric].per_map, default=0.0) for c in entry.conditions),
                  default=0.0) * _scale(metric)  # fmt: skip
        ax.set_xticks(range(n_maps))
        ax.set_xlabel("map")
        ax.set_ylabel(f"mean {METRIC_LABELS.get(metric, metric)}")
        ax.set_ylim(0, top * 1.06 if top > 0 else 1.0)
        ax.set_title(f"{label(entry.name)}: {METRIC_LABELS.get(metric, metric)} per map")
        fig.legend(loc="outside lower center", ncols=max(1, min(n, 2)))  # labels hold words
        return _save(fig, path)
