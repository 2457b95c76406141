"""The index's aggregate section: :mod:`benchmark.leaderboard.aggregate` as a figure (every
method's performance profile with its band) and a table (mean normalised steps, the probability
of improvement over the reference and the leader's over each method), with its CSV."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from matplotlib.lines import Line2D

from benchmark.leaderboard.aggregate import Aggregate
from benchmark.leaderboard.csv_tables import CSV, Cell, CsvTable
from benchmark.leaderboard.figures import FigureView
from benchmark.leaderboard.plot_style import MethodStyle, _save, label
from benchmark.leaderboard.text import PLOTS, method_page
from benchmark.render.style import WIDTH_IN, chart_style, figure

AGGREGATE_CSV = f"{CSV}/aggregate.csv"
PROFILE_FILE = f"{PLOTS}/aggregate-profiles.svg"


@dataclass
class AggregateRow:
    name: str
    href: str
    swatch: str
    normalised: str
    vs_reference: str
    """P(this method better than the reference), with its interval."""
    leader_vs: str
    """P(the leader better than this method), with its interval."""


@dataclass
class AggregateView:
    aggregate: Aggregate
    rows: list[AggregateRow]
    figure: FigureView
    tasks: str
    """The pooled tasks, in words."""


def _p(value: tuple[float, float, float] | None) -> str:
    return "–" if value is None else f"{value[0]:.2f} [{value[1]:.2f}, {value[2]:.2f}]"


def draw_profiles(
    agg: Aggregate, styles: dict[str, MethodStyle], path: Path
) -> tuple[float, float]:
    """Every method's performance profile with its 95 % band, best first in the legend."""
    order = sorted(agg.methods, key=lambda m: (agg.mean_normalised[m], m))
    with chart_style():
        fig = figure(WIDTH_IN, 3.3)
        ax = fig.add_subplot()
        for name in order:
            style = styles[name]
            f, low, high = agg.profiles[name]
            ax.fill_between(agg.taus, low, high, color=style.colour, alpha=0.2, linewidth=0)
            ax.plot(agg.taus, f, color=style.colour, linestyle=style.linestyle, linewidth=1.4,
                    label=label(name))  # fmt: skip
        ax.axvline(1.0, color="#888888", linewidth=0.8, linestyle=":", zorder=0)
        ax.set_xlim(0, float(agg.taus[-1]))
        ax.set_ylim(0, 1.01)
        ax.set_xlabel(f"τ: steps over {agg.reference}'s mean steps on the same task")
        ax.set_ylabel("share of episodes ≤ τ")
        ax.set_title("Performance profiles (higher and further left is better)", loc="left")
        ax.grid(True, axis="both")
        handles = [Line2D([], [], color=styles[n].colour, linestyle=styles[n].linestyle,
                          linewidth=1.4, label=label(n)) for n in order]  # fmt: skip
        fig.legend(handles=handles, loc="outside lower center", ncols=min(len(order), 3))
        return _save(fig, path)


def aggregate_view(
    agg: Aggregate, styles: dict[str, MethodStyle], swatches: dict[str, str], work: Path
) -> AggregateView:
    """The section, its figure drawn into ``work``."""
    size = draw_profiles(agg, styles, work / PROFILE_FILE)
    tasks = ", ".join(f"{t} {c}" for t, c in agg.tasks)
    caption = (f"Every method's score distribution over the {len(agg.tasks)} pooled tasks "
               f"({tasks}): at each τ, the share of its episodes that needed at most τ times "
               f"{agg.reference}'s mean steps on that task, each task weighted equally; bands are "
               "95 % stratified bootstrap intervals.")  # fmt: skip
    fig = FigureView(PROFILE_FILE, "Performance profiles", caption, size)
    rows = []
    for name in sorted(agg.methods, key=lambda m: (agg.mean_normalised[m], m)):
        rows.append(AggregateRow(
            name, method_page(name), swatches.get(name, ""), f"{agg.mean_normalised[name]:.3f}",
            _p(agg.improvement.get((name, agg.reference))),
            _p(agg.improvement.get((agg.leader, name))),
        ))  # fmt: skip
    return AggregateView(agg, rows, fig, tasks)


def aggregate_csv(view: AggregateView) -> CsvTable:
    agg = view.aggregate
    header = ["method", "mean_normalised_steps", "p_better_than_reference", "low", "high",
              "p_leader_better", "leader_low", "leader_high"]  # fmt: skip
    rows: list[list[Cell]] = []
    for name in agg.methods:
        ref = agg.improvement.get((name, agg.reference))
        lead = agg.improvement.get((agg.leader, name))
        rows.append([name, agg.mean_normalised[name], *(ref or (None, None, None)),
                     *(lead or (None, None, None))])  # fmt: skip
    return CsvTable(AGGREGATE_CSV, header, rows)
