"""How a chart looks, wherever it is drawn: the leaderboard's figures, the trainers' learning
curves, the speed measurements' plots.

Here, below every layer that draws charts, so that each takes the same look by its public names
instead of reaching into another's module. A chart is drawn on a
:class:`matplotlib.figure.Figure` with the Agg canvas attached directly (:func:`figure`: no
pyplot state, no interactive backend), inside :func:`chart_style` (the fonts, spines, grid and
the SVG settings that make the same chart the same bytes: text as paths, a fixed id salt), and
written by :func:`save_chart` (PNG or SVG, no date). The map and episode figures keep their own
look (``benchmark.render.draw``).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, cast

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

WIDTH_IN = 7.2
"""Width of a full-width figure, inches (a two-column paper's text width)."""

COMMON: dict[str, Any] = {
    "font.family": "DejaVu Sans",
    "font.size": 9,
    "axes.labelsize": 9,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "legend.fontsize": 8,
    "legend.frameon": False,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "figure.facecolor": "white",
    "savefig.facecolor": "white",
}
"""What every figure of the package shares, the map and episode figures too
(``benchmark.render.draw`` adds its own title size)."""

STYLE: dict[str, Any] = {
    **COMMON,
    "axes.titlesize": 9.5,
    "axes.grid": True,
    "axes.grid.axis": "y",
    "grid.color": "#E3E3E3",
    "grid.linewidth": 0.6,
    "axes.axisbelow": True,
    "svg.fonttype": "path",
    "svg.hashsalt": "mre-bench-leaderboard",
}
"""The matplotlib settings of every chart (the salt keeps its first user's name, so no SVG the
leaderboard has shipped changes)."""


@contextmanager
def chart_style() -> Iterator[None]:
    """Draw inside this: :data:`STYLE` for as long as it lasts, matplotlib's own after."""
    with matplotlib.rc_context(cast(Any, STYLE)):
        yield


def figure(width: float, height: float) -> Figure:
    """A figure of ``width`` by ``height`` inches, laid out by matplotlib's constrained layout,
    with its own Agg canvas."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_chart(fig: Figure, path: Path) -> None:
    """PNG or SVG by ``path``'s suffix, at 150 dpi; an SVG carries no date, so a redraw is the
    same bytes."""
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lstrip(".").lower()
    fig.savefig(path, format=suffix, dpi=150, metadata={} if suffix == "png" else {"Date": None})
