"""Drawing primitives shared by the map and episode figures: colours, cell images, map axes,
legends, literal titles, robot paths and start markers.

Everything is drawn on a :class:`matplotlib.figure.Figure` with the Agg canvas attached directly, so
no pyplot state or interactive backend is involved. Robots are coloured with the Okabe-Ito palette,
which stays distinguishable under the common forms of colour blindness.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from functools import cache
from typing import Any, cast

import matplotlib
import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.image import AxesImage
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from benchmark.api.protocol import START_CORNERS, Rules, corner_starts
from benchmark.render.style import COMMON
from benchmark.sim.maps import FREE
from benchmark.sim.trajectory import Trajectory

ROBOT_COLOURS: tuple[str, ...] = (
    "#0072B2",  # blue
    "#D55E00",  # vermillion
    "#009E73",  # bluish green
    "#CC79A7",  # reddish purple
    "#E69F00",  # orange
    "#56B4E9",  # sky blue
    "#F0E442",  # yellow
)
"""Okabe-Ito colours, one per robot (robot i gets ``ROBOT_COLOURS[i % 7]``)."""

PNG_DPI = 200
GIF_DPI = 100
GRID_LINES_MAX = 50
"""Maps up to this many cells a side get a line around every cell."""

# Cell shades, in order: free and obstacle observed, free and obstacle never observed. Large maps
# are drawn faded under paths, so that thin coloured lines stay visible over dense clutter.
SHADES = ("#FFFFFF", "#111111", "#D4D4D4", "#6E6E6E")
SHADES_FADED = ("#FFFFFF", "#A3A3A3", "#DCDCDC", "#BEBEBE")


@cache
def rgba(colours: tuple[str, ...]) -> np.ndarray:
    """uint8[K, 4]: ``#RRGGBB`` colours as opaque RGBA (read-only; shared between calls)."""
    table = np.array(
        [[int(c[i : i + 2], 16) for i in (1, 3, 5)] + [255] for c in colours], dtype=np.uint8
    )
    table.flags.writeable = False
    return table


LINK_OK, LINK_DOWN = "#000000", "#8C8C8C"
GRID_LINE = "#9A9A9A"
_STYLE: dict[str, Any] = {**COMMON, "axes.titlesize": 10}


# ------------------------------------------------------------------------------------ figures


def robot_colour(robot: int) -> str:
    return ROBOT_COLOURS[robot % len(ROBOT_COLOURS)]


def check_grid(grid: np.ndarray) -> None:
    if grid.ndim != 2 or grid.size == 0:
        raise ValueError(f"grid must be a non-empty 2-D array, got shape {grid.shape}")


def check_episode(grid: np.ndarray, traj: Trajectory) -> None:
    """Raise ValueError unless ``traj`` is a trajectory of at least one step on ``grid``."""
    check_grid(grid)
    pos = traj.positions
    if pos.ndim != 3 or pos.shape[2] != 2 or pos.shape[0] != len(traj.known) or pos.shape[0] < 1:
        raise ValueError(f"trajectory positions of shape {pos.shape} do not match its steps")
    h, w = grid.shape
    if pos.size and (pos.min() < 0 or pos[..., 0].max() >= h or pos[..., 1].max() >= w):
        raise ValueError(f"trajectory positions fall outside the {h}x{w} map")


def new_figure(width: float, height: float, dpi: float = 100.0) -> Figure:
    fig = Figure(figsize=(width, height), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


@contextmanager
def figure_style() -> Iterator[None]:
    """The module's fonts and spines, for the figures made inside (rcParams restored after)."""
    with matplotlib.rc_context(cast(Any, _STYLE)):
        yield


def literal_title(owner: Figure | Axes, text: str, **kwargs: Any) -> None:
    """A title taken literally: ``$`` and backslashes are text, not mathtext."""
    if isinstance(owner, Figure):
        owner.suptitle(text, parse_math=False, **kwargs)
    else:
        owner.set_title(text, parse_math=False, **kwargs)


def legend_columns(ax: Axes, columns: Sequence[Sequence[Artist]], **kwargs: Any) -> None:
    """A legend laid out column by column, shorter columns padded with blank entries."""
    height = max(len(col) for col in columns)
    blank = Line2D([], [], linestyle="none", label=" ")
    ordered = [h for col in columns for h in [*col, *[blank] * (height - len(col))]]
    ax.legend(handles=ordered, ncol=len(columns), **kwargs)


# ------------------------------------------------------------------------------------ cells


def shades_for(grid: np.ndarray, under_paths: bool) -> tuple[str, ...]:
    return SHADES_FADED if under_paths and max(grid.shape) > GRID_LINES_MAX else SHADES


def cell_image(grid: np.ndarray, known: np.ndarray | None, shades: tuple[str, ...]) -> np.ndarray:
    """uint8[H, W, 4]: the map, cells outside ``known`` (if given) shaded as never observed."""
    cls = (grid != FREE).astype(np.int64)
    if known is not None:
        cls = cls + 2 * (~known)
    return rgba(shades)[cls]


def cell_legend(shades: tuple[str, ...], observed_only: bool) -> list[Patch]:
    names: tuple[str, ...]
    if observed_only:
        names = ("free", "obstacle")
    else:
        names = ("free, observed", "obstacle, observed", "free, unobserved", "obstacle, unobserved")
    return [
        Patch(facecolor=colour, edgecolor="#777777", linewidth=0.5, label=name)
        for colour, name in zip(shades, names, strict=False)
    ]


def map_axes(ax: Axes, grid: np.ndarray, image: np.ndarray, *, labels: bool = True) -> AxesImage:
    """Draw ``image`` over the map's cells, x = column, y = row (row 0 at the top)."""
    h, w = grid.shape
    im = ax.imshow(
        image, interpolation="nearest", origin="upper", extent=(-0.5, w - 0.5, h - 0.5, -0.5)
    )
    for side in ("top", "right", "bottom", "left"):
        ax.spines[side].set_visible(True)
        ax.spines[side].set_linewidth(0.8)
    ax.xaxis.set_major_locator(MaxNLocator(nbins=6, integer=True))
    ax.yaxis.set_major_locator(MaxNLocator(nbins=6, integer=True))
    if max(h, w) <= GRID_LINES_MAX:
        xs, ys = np.arange(w + 1) - 0.5, np.arange(h + 1) - 0.5
        segments = [((x, ys[0]), (x, ys[-1])) for x in xs] + [((xs[0], y), (xs[-1], y)) for y in ys]
        ax.add_collection(LineCollection(segments, colors=GRID_LINE, linewidths=0.3, zorder=1))
    ax.grid(False)
    ax.tick_params(which="major", length=2.5, pad=2)
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_aspect("equal")
    if labels:
        ax.set_xlabel("column")
        ax.set_ylabel("row")
    return im


def cell_points(grid: np.ndarray, ax_inches: float) -> float:
    """Size of one cell in points when the map spans ``ax_inches``."""
    return ax_inches * 72.0 / max(grid.shape)


# ------------------------------------------------------------------------------------ markers


def jitter(n: int, size: float = 0.14) -> np.ndarray:
    """float[N, 2] (d_row, d_col): small per-robot shifts so that paths on one cell stay apart."""
    if n == 1:
        return np.zeros((1, 2))
    a = 2 * np.pi * np.arange(n) / n + np.pi / 2
    return size * np.stack([-np.sin(a), np.cos(a)], axis=1)


def mark_starts(ax: Axes, h: int, w: int, cell_pt: float) -> list[Line2D]:
    """Rings on the protocol's start cells, a colour per robot; a ring per corner on large maps."""
    style: dict[str, Any] = {
        "linestyle": "none",
        "marker": "o",
        "markerfacecolor": "none",
        "alpha": 0.8,
    }
    if cell_pt < 4.0:
        corners = np.array([corner_starts(h, w, c)[0] for c in START_CORNERS])
        ax.plot(
            corners[:, 1],
            corners[:, 0],
            markersize=9,
            markeredgecolor=ROBOT_COLOURS[4],
            markeredgewidth=1.6,
            clip_on=False,
            zorder=5,
            **style,
        )
        return [
            Line2D(
                [],
                [],
                markeredgecolor=ROBOT_COLOURS[4],
                markeredgewidth=1.6,
                label="start corners",
                **style,
            )
        ]
    size = float(np.clip(cell_pt * 0.55, 3.0, 8.0))
    handles = []
    for robot in range(Rules().n_robots):
        cells = np.array([corner_starts(h, w, c)[robot] for c in START_CORNERS])
        colour = robot_colour(robot)
        ax.plot(
            cells[:, 1],
            cells[:, 0],
            markersize=size,
            markeredgecolor=colour,
            markeredgewidth=1.1,
            zorder=5,
            **style,
        )
        handles.append(
            Line2D(
                [],
                [],
                markeredgecolor=colour,
                markeredgewidth=1.1,
                label=f"robot {robot} start",
                **style,
            )
        )
    return handles


def draw_paths(ax: Axes, grid: np.ndarray, traj: Trajectory, cell_pt: float) -> list[Line2D]:
    """Each robot's path, a circle at its start and a square at its end; the legend's handles."""
    pos = traj.positions.astype(float)
    n = traj.n_robots
    shift = jitter(n)
    lw = float(np.clip(cell_pt * 0.11, 0.6, 1.8))
    ms = float(np.clip(cell_pt * 0.5, 4.0, 8.0))
    handles: list[Line2D] = []
    for i in range(n):
        colour = robot_colour(i)
        r = pos[:, i, 0] + shift[i, 0]
        c = pos[:, i, 1] + shift[i, 1]
        ax.plot(c, r, color=colour, linewidth=lw, alpha=0.9, solid_joinstyle="round", zorder=3)
        for at, marker, edge, zorder in ((0, "o", "white", 5), (-1, "s", "black", 6)):
            ax.plot(
                c[at],
                r[at],
                marker=marker,
                markersize=ms,
                color=colour,
                markeredgecolor=edge,
                markeredgewidth=0.9,
                zorder=zorder,
            )
        handles.append(Line2D([], [], color=colour, linewidth=2.0, label=f"robot {i}"))
    for marker, edge, label in (("o", "white", "start"), ("s", "black", "end")):
        handles.append(
            Line2D(
                [],
                [],
                linestyle="none",
                marker=marker,
                markersize=6,
                color="#555555",
                markeredgecolor=edge,
                label=label,
            )
        )
    return handles
