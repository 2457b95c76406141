"""Figures of maps and episodes: PNG stills and GIF replays, apart from the dynamics.

Everything is drawn on a :class:`matplotlib.figure.Figure` with the Agg canvas attached directly, so
no pyplot state or interactive backend is involved; GIFs are assembled with pillow. Robots are
coloured with the Okabe-Ito palette, which stays distinguishable under the common forms of colour
blindness.

A :class:`~benchmark.sim.trajectory.Trajectory` records positions, not maps. Where a figure needs
the area the team knew, it uses the maps the caller passes (``local_maps``, ``known_frames``)
or else re-runs line of sight from the recorded positions (:func:`first_seen_steps`), which
ignores scan failures: it shows every cell a robot had in sight, a superset of what the
team recorded.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from functools import cache
from itertools import zip_longest
from pathlib import Path
from typing import Any, cast

import matplotlib
import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.image import AxesImage
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator
from PIL import Image

from benchmark.api.geometry import offsets, sight_table
from benchmark.api.protocol import START_CORNERS, Rules, corner_starts
from benchmark.sim.maps import FREE, OBSTACLE, UNKNOWN, explorable_mask
from benchmark.sim.metrics import step_distances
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
_SHADES = ("#FFFFFF", "#111111", "#D4D4D4", "#6E6E6E")
_SHADES_FADED = ("#FFFFFF", "#A3A3A3", "#DCDCDC", "#BEBEBE")


@cache
def _rgb(colours: tuple[str, ...]) -> np.ndarray:
    """uint8[K, 4]: ``#RRGGBB`` colours as opaque RGBA (read-only; shared between calls)."""
    rgba = np.array(
        [[int(c[i : i + 2], 16) for i in (1, 3, 5)] + [255] for c in colours], dtype=np.uint8
    )
    rgba.flags.writeable = False
    return rgba


_LINK_OK, _LINK_DOWN = "#000000", "#8C8C8C"
_GRID_LINE = "#9A9A9A"
_STYLE: dict[str, Any] = {
    "font.family": "DejaVu Sans",
    "font.size": 9,
    "axes.titlesize": 10,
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


# ------------------------------------------------------------------------------------ helpers


def robot_colour(robot: int) -> str:
    return ROBOT_COLOURS[robot % len(ROBOT_COLOURS)]


def frame_steps(n_steps: int, max_frames: int) -> np.ndarray:
    """At most ``max_frames`` of the steps ``0 .. n_steps-1``, evenly spread, always the last."""
    if n_steps < 1:
        raise ValueError(f"a trajectory has at least one step, got {n_steps}")
    if max_frames < 1:
        raise ValueError(f"max_frames must be at least 1, got {max_frames}")
    if max_frames == 1:
        return np.array([n_steps - 1])
    count = min(n_steps, max_frames)
    return np.unique(np.linspace(0, n_steps - 1, count).round().astype(np.int64))


def first_seen_steps(
    grid: np.ndarray, positions: np.ndarray, sensor_range: int = Rules().sensor_range
) -> np.ndarray:
    """int64[H, W]: the first step a cell was in a robot's line of sight, or -1 if never.

    Line of sight is re-run from the recorded positions with the protocol's sensing rule, ignoring
    scan failures, so this is the team's known area as it would be without them (a superset).
    """
    h, w = grid.shape
    s, n = positions.shape[:2]
    cells = positions[..., 0].astype(np.int64) * w + positions[..., 1].astype(np.int64)
    # A robot standing on a cell sees the same from it every time: only the first visit counts.
    uniq, first = np.unique(cells.ravel(), return_index=True)
    when = first // n
    offs = offsets(sensor_range)
    visible = sight_table(grid, sensor_range)[uniq]
    rows = (uniq // w)[:, None] + offs[:, 0]
    cols = (uniq % w)[:, None] + offs[:, 1]
    target = (rows * w + cols)[visible]
    at = np.broadcast_to(when[:, None], visible.shape)[visible]
    seen = np.full(h * w, s, dtype=np.int64)
    np.minimum.at(seen, target, at)
    seen[seen == s] = -1
    return seen.reshape(h, w)


def _check(grid: np.ndarray, traj: Trajectory) -> None:
    if grid.ndim != 2 or grid.size == 0:
        raise ValueError(f"grid must be a non-empty 2-D array, got shape {grid.shape}")
    pos = traj.positions
    if pos.ndim != 3 or pos.shape[2] != 2 or pos.shape[0] != len(traj.known) or pos.shape[0] < 1:
        raise ValueError(f"trajectory positions of shape {pos.shape} do not match its steps")
    h, w = grid.shape
    if pos.size and (pos.min() < 0 or pos[..., 0].max() >= h or pos[..., 1].max() >= w):
        raise ValueError(f"trajectory positions fall outside the {h}x{w} map")


def _figure(width: float, height: float, dpi: float = 100.0) -> Figure:
    fig = Figure(figsize=(width, height), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


@contextmanager
def _style() -> Iterator[None]:
    """The module's fonts and spines, for the figures made inside (rcParams restored after)."""
    with matplotlib.rc_context(cast(Any, _STYLE)):
        yield


def _shades(grid: np.ndarray, under_paths: bool) -> tuple[str, ...]:
    return _SHADES_FADED if under_paths and max(grid.shape) > GRID_LINES_MAX else _SHADES


def _cell_image(grid: np.ndarray, known: np.ndarray | None, shades: tuple[str, ...]) -> np.ndarray:
    """uint8[H, W, 4]: the map, cells outside ``known`` (if given) shaded as never observed."""
    cls = (grid != FREE).astype(np.int64)
    if known is not None:
        cls = cls + 2 * (~known)
    return _rgb(shades)[cls]


def _map_axes(ax: Axes, grid: np.ndarray, image: np.ndarray, *, labels: bool = True) -> AxesImage:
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
        ax.add_collection(LineCollection(segments, colors=_GRID_LINE, linewidths=0.3, zorder=1))
    ax.grid(False)
    ax.tick_params(which="major", length=2.5, pad=2)
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_aspect("equal")
    if labels:
        ax.set_xlabel("column")
        ax.set_ylabel("row")
    return im


def _cell_points(grid: np.ndarray, ax_inches: float) -> float:
    """Size of one cell in points when the map spans ``ax_inches``."""
    return ax_inches * 72.0 / max(grid.shape)


def _jitter(n: int, size: float = 0.14) -> np.ndarray:
    """float[N, 2] (d_row, d_col): small per-robot shifts so that paths on one cell stay apart."""
    if n == 1:
        return np.zeros((1, 2))
    a = 2 * np.pi * np.arange(n) / n + np.pi / 2
    return size * np.stack([-np.sin(a), np.cos(a)], axis=1)


def _cell_legend(shades: tuple[str, ...], observed_only: bool) -> list[Patch]:
    names: tuple[str, ...]
    if observed_only:
        names = ("free", "obstacle")
    else:
        names = ("free, observed", "obstacle, observed", "free, unobserved", "obstacle, unobserved")
    return [
        Patch(facecolor=colour, edgecolor="#777777", linewidth=0.5, label=name)
        for colour, name in zip(shades, names, strict=False)
    ]


def _legend_columns(ax: Axes, columns: Sequence[Sequence[Artist]], **kwargs: Any) -> None:
    """A legend laid out column by column, shorter columns padded with blank entries."""
    height = max(len(col) for col in columns)
    blank = Line2D([], [], linestyle="none", label=" ")
    ordered = [h for col in columns for h in [*col, *[blank] * (height - len(col))]]
    ax.legend(handles=ordered, ncol=len(columns), **kwargs)


def _title(owner: Figure | Axes, text: str, **kwargs: Any) -> None:
    """A title taken literally: ``$`` and backslashes are text, not mathtext."""
    if isinstance(owner, Figure):
        owner.suptitle(text, parse_math=False, **kwargs)
    else:
        owner.set_title(text, parse_math=False, **kwargs)


# ------------------------------------------------------------------------------------ map


def _mark_starts(ax: Axes, h: int, w: int, cell_pt: float) -> list[Line2D]:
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


def save_map_png(grid: np.ndarray, path: Path, title: str | None = None) -> None:
    """A ground-truth map: free white, obstacle black, the protocol's four start corners marked.

    Maps of at most :data:`GRID_LINES_MAX` cells a side get thin lines around every cell.
    """
    grid = np.asarray(grid)
    if grid.ndim != 2 or grid.size == 0:
        raise ValueError(f"grid must be a non-empty 2-D array, got shape {grid.shape}")
    h, w = grid.shape
    aspect = h / w
    side = 4.6
    with _style():
        fig = _figure(side + 0.6, side * aspect + 1.4)
        ax = fig.add_subplot()
        _map_axes(ax, grid, _cell_image(grid, None, _SHADES))
        cell_pt = _cell_points(grid, side)
        handles: list[Artist] = [*_cell_legend(_SHADES, observed_only=True)]
        if h >= 2 and w >= 2:
            handles += _mark_starts(ax, h, w, cell_pt)
        n_obst = int((grid == OBSTACLE).sum())
        n_expl = int(explorable_mask(grid).sum())
        stats = f"{h}×{w} cells, {n_obst / grid.size:.0%} obstacles, {n_expl} explorable"
        _title(ax, stats if title is None else f"{title}\n{stats}")
        ax.legend(
            handles=handles,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.09),
            ncol=min(len(handles), 5),
            handlelength=1.2,
            columnspacing=1.0,
        )
        fig.savefig(path, dpi=PNG_DPI, bbox_inches="tight", pad_inches=0.06)


def save_map_sheet(
    grids: Sequence[np.ndarray], path: Path, titles: Sequence[str], columns: int = 5
) -> None:
    """Several maps side by side, one small panel each (free white, obstacle black), for docs."""
    if not grids or len(titles) != len(grids):
        raise ValueError("one title per map, and at least one map")
    rows = -(-len(grids) // columns)
    cols = min(columns, len(grids))
    with _style():
        fig = _figure(2.1 * cols, 2.3 * rows)
        for i, (grid, title) in enumerate(zip(grids, titles, strict=True)):
            ax = fig.add_subplot(rows, cols, i + 1)
            ax.imshow(_cell_image(np.asarray(grid), None, _SHADES), interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            _title(ax, title, fontsize=8)
        fig.savefig(path, dpi=PNG_DPI // 2, bbox_inches="tight", pad_inches=0.04)


# ------------------------------------------------------------------------------------ episode


def _draw_paths(ax: Axes, grid: np.ndarray, traj: Trajectory, cell_pt: float) -> list[Line2D]:
    pos = traj.positions.astype(float)
    n = traj.n_robots
    shift = _jitter(n)
    lw = float(np.clip(cell_pt * 0.11, 0.6, 1.8))
    ms = float(np.clip(cell_pt * 0.5, 4.0, 8.0))
    handles: list[Line2D] = []
    for i in range(n):
        colour = robot_colour(i)
        r = pos[:, i, 0] + shift[i, 0]
        c = pos[:, i, 1] + shift[i, 1]
        ax.plot(c, r, color=colour, linewidth=lw, alpha=0.9, solid_joinstyle="round", zorder=3)
        ax.plot(
            c[0],
            r[0],
            marker="o",
            markersize=ms,
            color=colour,
            markeredgecolor="white",
            markeredgewidth=0.9,
            zorder=5,
        )
        ax.plot(
            c[-1],
            r[-1],
            marker="s",
            markersize=ms,
            color=colour,
            markeredgecolor="black",
            markeredgewidth=0.9,
            zorder=6,
        )
        handles.append(Line2D([], [], color=colour, linewidth=2.0, label=f"robot {i}"))
    handles.append(
        Line2D(
            [],
            [],
            linestyle="none",
            marker="o",
            markersize=6,
            color="#555555",
            markeredgecolor="white",
            label="start",
        )
    )
    handles.append(
        Line2D(
            [],
            [],
            linestyle="none",
            marker="s",
            markersize=6,
            color="#555555",
            markeredgecolor="black",
            label="end",
        )
    )
    return handles


def _pair_states(traj: Trajectory, n_pairs: int) -> np.ndarray:
    """int[P, S]: 0 out of range, 1 in range without exchange, 2 exchanged."""
    bits = np.arange(n_pairs, dtype=np.uint32)[:, None]
    in_range = (traj.in_range[None, :] >> bits) & 1
    exchanged = (traj.exchanged[None, :] >> bits) & 1
    return (in_range + exchanged).astype(np.int64)


def save_episode_png(
    grid: np.ndarray,
    traj: Trajectory,
    path: Path,
    title: str | None = None,
    local_maps: np.ndarray | None = None,
) -> None:
    """An episode: the team's paths over the map, coverage, distance and contacts over time.

    Cells the team never observed are shaded. With ``local_maps`` (int8[N, H, W], -1 unknown, 0
    free, 1 obstacle: the robots' final maps) the observed area is their union, exactly, and one
    small panel per robot shows its own map; without them it is approximate (line of sight re-run
    from the positions; scan failures not shown).
    """
    grid = np.asarray(grid)
    _check(grid, traj)
    h, w = grid.shape
    n = traj.n_robots
    if local_maps is not None:
        local_maps = np.asarray(local_maps)
        if local_maps.shape != (n, h, w):
            raise ValueError(f"local_maps must have shape {(n, h, w)}, got {local_maps.shape}")
        known = (local_maps != UNKNOWN).any(axis=0)
    else:
        known = first_seen_steps(grid, traj.positions) >= 0
    steps = np.arange(len(traj.known))
    coverage = 100.0 * traj.known / max(traj.n_explorable, 1)
    dist = np.cumsum(step_distances(traj.positions), axis=0)
    pairs = Rules(n_robots=n).pairs
    last = int(steps[-1])
    complete = traj.known[-1] == traj.n_explorable

    map_in = 4.6
    with _style():
        top_h = max(map_in * h / w, 3.2) + 1.5
        bottom_h = 2.5 if local_maps is not None else 0.0
        fig = _figure(10.5, top_h + bottom_h)
        if local_maps is not None:
            subs = fig.subfigures(2, 1, squeeze=False, height_ratios=(top_h, bottom_h), hspace=0.02)
            assert isinstance(subs, np.ndarray)
            top, bottom = subs[0, 0], subs[1, 0]
        else:
            top, bottom = fig, None
        gs = top.add_gridspec(3, 2, width_ratios=(1.15, 1.0), height_ratios=(3.0, 2.4, 1.0))
        ax_map = top.add_subplot(gs[:, 0])
        ax_cov = top.add_subplot(gs[0, 1])
        ax_dist = top.add_subplot(gs[1, 1], sharex=ax_cov)
        ax_comm = top.add_subplot(gs[2, 1], sharex=ax_cov)

        shades = _shades(grid, under_paths=True)
        _map_axes(ax_map, grid, _cell_image(grid, known, shades))
        handles = _draw_paths(ax_map, grid, traj, _cell_points(grid, map_in))
        observed = "observed area" if local_maps is not None else "approx. observed area"
        _title(ax_map, f"Team paths ({observed})")
        cells = _cell_legend(shades, observed_only=False)
        _legend_columns(
            ax_map,
            [handles[:n], handles[n:], cells[:2], cells[2:]],
            loc="upper center",
            bbox_to_anchor=(0.5, -0.08),
            handlelength=1.4,
            columnspacing=1.0,
        )

        ax_cov.plot(steps, coverage, color="black", linewidth=1.4, drawstyle="steps-post")
        ax_cov.axhline(100.0, color="#999999", linewidth=0.6, linestyle=":")
        ax_cov.set_ylim(0, 104)
        ax_cov.set_ylabel("coverage (%)")
        end_text = f"complete at step {last}" if complete else f"{coverage[-1]:.1f}% at step {last}"
        ax_cov.annotate(
            end_text,
            xy=(last, coverage[-1]),
            xytext=(-4, -12),
            textcoords="offset points",
            ha="right",
            va="top",
            fontsize=8,
        )
        _title(ax_cov, "Coverage of explorable cells")

        for i in range(n):
            ax_dist.plot(
                steps, dist[:, i], color=robot_colour(i), linewidth=1.0, label=f"robot {i}"
            )
        ax_dist.plot(steps, dist.sum(axis=1), color="black", linewidth=1.4, label="team")
        ax_dist.set_ylabel("distance (cells)")
        ax_dist.set_ylim(bottom=0)
        ax_dist.legend(loc="upper left", ncol=2, handlelength=1.4)
        _title(ax_dist, "Cumulative distance travelled")

        states = _pair_states(traj, len(pairs))
        comm_cmap = ListedColormap(["#FFFFFF", "#BDBDBD", "#404040"])
        ax_comm.imshow(
            states,
            aspect="auto",
            interpolation="nearest",
            cmap=comm_cmap,
            vmin=0,
            vmax=2,
            extent=(-0.5, last + 0.5, len(pairs) - 0.5, -0.5),
        )
        ax_comm.set_yticks(range(len(pairs)), [f"{i}–{j}" for i, j in pairs])
        ax_comm.tick_params(axis="y", length=0)
        ax_comm.set_ylabel("pair")
        ax_comm.set_xlabel("step")
        ax_comm.set_xlim(-0.5, max(last, 1) + 0.5)
        ax_comm.legend(
            handles=[
                Patch(facecolor="#BDBDBD", label="in range"),
                Patch(facecolor="#404040", label="exchanged"),
            ],
            loc="lower left",
            bbox_to_anchor=(0.0, 1.0),
            ncol=2,
            borderaxespad=0.1,
            handlelength=1.2,
        )
        for ax in (ax_cov, ax_dist):
            ax.tick_params(labelbottom=False)
            ax.grid(axis="y", color="#E5E5E5", linewidth=0.6)
            ax.set_axisbelow(True)

        if bottom is not None and local_maps is not None:
            expl = explorable_mask(grid)
            axes = bottom.subplots(1, n, squeeze=False)[0]
            for i, ax in enumerate(axes):
                own = local_maps[i]
                cls = np.where(own == UNKNOWN, 2, np.where(own == OBSTACLE, 1, 0))
                rgb = _rgb(_SHADES)[cls]
                _map_axes(ax, grid, rgb, labels=False)
                ax.tick_params(labelsize=7)
                r, c = traj.positions[-1, i]
                ax.plot(
                    c,
                    r,
                    marker="s",
                    markersize=5,
                    color=robot_colour(i),
                    markeredgecolor="black",
                    markeredgewidth=0.7,
                )
                share = ((own != UNKNOWN) & expl).sum() / max(int(expl.sum()), 1)
                _title(
                    ax, f"robot {i}'s map ({share:.0%} known)", color=robot_colour(i), fontsize=9
                )
            bottom.suptitle("Final local maps (grey: unknown)", fontsize=9)

        if title is None:
            status = "complete" if complete else "incomplete"
            title = f"Episode: {last} steps, {status}, coverage {coverage[-1]:.1f}%"
        _title(fig, title, fontsize=11)
        fig.savefig(path, dpi=PNG_DPI)


# ------------------------------------------------------------------------------------ replay


def save_episode_gif(
    grid: np.ndarray,
    traj: Trajectory,
    path: Path,
    fps: int = 8,
    max_frames: int = 150,
    known_frames: np.ndarray | None = None,
) -> None:
    """An animated replay: positions, trails, in-range links and the team's known area.

    Frames are ``max_frames`` steps at most, evenly spread, the last step always included (it is
    held a little longer). Links are drawn between robots in communication range, solid when their
    exchange succeeded and dashed when it did not. The title gives the step and the exact coverage.

    The known area is ``known_frames`` (bool[S, H, W], the team's known cells after each step)
    when given; otherwise approximate known area: scan failures not shown (line of sight re-run
    from the recorded positions with :func:`first_seen_steps`).
    """
    grid = np.asarray(grid)
    _check(grid, traj)
    if fps < 1:
        raise ValueError(f"fps must be at least 1, got {fps}")
    h, w = grid.shape
    n_steps = len(traj.known)
    if known_frames is not None:
        given = np.asarray(known_frames, dtype=bool)
        if given.shape != (n_steps, h, w):
            raise ValueError(f"known_frames must have shape {(n_steps, h, w)}, got {given.shape}")

        def known_at(t: int) -> np.ndarray:
            return given[t]
    else:
        seen = first_seen_steps(grid, traj.positions)

        def known_at(t: int) -> np.ndarray:
            return (seen >= 0) & (seen <= t)

    chosen = frame_steps(n_steps, max_frames)
    n = traj.n_robots
    pairs = Rules(n_robots=n).pairs
    coverage = 100.0 * traj.known / max(traj.n_explorable, 1)
    pos = traj.positions.astype(float) + _jitter(n)[None]

    map_in = 4.2
    with _style():
        fig = _figure(map_in + 0.7, map_in * h / w + 1.35, dpi=GIF_DPI)
        ax = fig.add_subplot()
        shades = _shades(grid, under_paths=True)
        image = _map_axes(ax, grid, _cell_image(grid, np.zeros((h, w), dtype=bool), shades))
        cell_pt = _cell_points(grid, map_in)
        lw = float(np.clip(cell_pt * 0.11, 0.7, 1.6))
        ms = float(np.clip(cell_pt * 0.6, 7.0, 9.0))
        links = [ax.plot([], [], color=_LINK_OK, linewidth=1.3, zorder=4)[0] for _ in pairs]
        trails, dots = [], []
        for i in range(n):
            colour = robot_colour(i)
            trails.append(ax.plot([], [], color=colour, linewidth=lw, alpha=0.8, zorder=3)[0])
            dots.append(
                ax.plot(
                    [],
                    [],
                    marker="o",
                    markersize=ms,
                    color=colour,
                    markeredgecolor="black",
                    markeredgewidth=0.8,
                    linestyle="none",
                    zorder=5,
                )[0]
            )
        robots = [
            Line2D(
                [],
                [],
                color=robot_colour(i),
                marker="o",
                markeredgecolor="black",
                markeredgewidth=0.6,
                label=f"robot {i}",
            )
            for i in range(n)
        ]
        others = [
            Line2D([], [], color=_LINK_OK, linewidth=1.3, label="link, exchanged"),
            Line2D(
                [],
                [],
                color=_LINK_DOWN,
                linewidth=1.3,
                linestyle=(0, (2, 1.5)),
                label="link, no exchange",
            ),
            Patch(facecolor=shades[2], edgecolor="#777777", linewidth=0.5, label="unobserved"),
        ]
        columns = [[a for a in pair if a is not None] for pair in zip_longest(robots, others)]
        _legend_columns(
            ax,
            columns,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.09),
            handlelength=1.6,
            columnspacing=0.9,
        )
        title = ax.set_title(" ", parse_math=False)
        canvas = fig.canvas
        assert isinstance(canvas, FigureCanvasAgg)
        canvas.draw()  # fixes the constrained layout once, for every frame
        fig.set_layout_engine("none")
        # Blitting: what changes is redrawn over a saved background, the axes' ticks and the
        # legend are drawn once. The spines go over the map again, as in a full draw.
        grid_lines = list(ax.collections)
        moving = [image, *grid_lines, *trails, *links, *dots, *ax.spines.values(), title]
        for artist in moving:
            artist.set_animated(True)
        canvas.draw()
        background = canvas.copy_from_bbox(fig.bbox)

        frames: list[np.ndarray] = []
        for t in chosen:
            image.set_data(_cell_image(grid, known_at(int(t)), shades))
            for i in range(n):
                trails[i].set_data(pos[: t + 1, i, 1], pos[: t + 1, i, 0])
                dots[i].set_data(pos[t : t + 1, i, 1], pos[t : t + 1, i, 0])
            in_range = int(traj.in_range[t])
            exchanged = int(traj.exchanged[t])
            for p, (i, j) in enumerate(pairs):
                line = links[p]
                if (in_range >> p) & 1:
                    line.set_data([pos[t, i, 1], pos[t, j, 1]], [pos[t, i, 0], pos[t, j, 0]])
                    ok = bool((exchanged >> p) & 1)
                    line.set_color(_LINK_OK if ok else _LINK_DOWN)
                    line.set_linestyle("-" if ok else (0, (2, 1.5)))
                else:
                    line.set_data([], [])
            title.set_text(f"step {t} / {n_steps - 1}    coverage {coverage[t]:.1f}%")
            canvas.restore_region(background)
            for artist in moving:
                fig.draw_artist(artist)
            rgb = np.asarray(canvas.buffer_rgba())[..., :3]
            frames.append(rgb.copy())

    exact = ("#FFFFFF", "#000000", *shades, *ROBOT_COLOURS[:n], _LINK_OK, _LINK_DOWN, _GRID_LINE)
    indexed = _indexed(frames, _palette(frames, exact))
    delay = round(1000 / fps)
    durations = [delay] * len(indexed)
    durations[-1] = max(delay, 1500)
    indexed[0].save(
        path,
        format="GIF",
        save_all=True,
        append_images=indexed[1:],
        duration=durations,
        loop=0,
        optimize=False,
    )


def _palette(frames: list[np.ndarray], exact: Sequence[str], colours: int = 128) -> np.ndarray:
    """uint8[K, 3]: one palette for every frame, the ``exact`` colours first.

    The rest is adapted to the first, middle and last frames, for the blends that antialiasing
    makes at edges; flat areas (cells, background, markers) keep their exact colour.
    """
    picks = np.concatenate([frames[0], frames[len(frames) // 2], frames[-1]], axis=0)
    adaptive = Image.fromarray(picks).quantize(colors=colours, method=Image.Quantize.MEDIANCUT)
    learned = np.array(adaptive.getpalette() or [], dtype=np.uint8)[: 3 * colours].reshape(-1, 3)
    fixed = _rgb(tuple(dict.fromkeys(exact)))[:, :3]
    return np.concatenate([fixed, learned])[:256]


def _indexed(frames: list[np.ndarray], palette: np.ndarray) -> list[Image.Image]:
    """Each RGB frame as a palette image, every pixel mapped to its nearest palette colour.

    Nearest is exact (pillow's own mapping looks colours up at reduced precision, which turns
    white into a near-white): each distinct colour is matched once and kept in a lookup table.
    """
    lut = np.full(1 << 24, -1, dtype=np.int16)
    pal = palette.astype(np.int32)
    flat_palette = palette.tobytes()
    out = []
    for rgb in frames:
        h, w = rgb.shape[:2]
        c = rgb.astype(np.int32)
        key = (c[..., 0] << 16) | (c[..., 1] << 8) | c[..., 2]
        idx = lut[key]
        if (idx < 0).any():
            new = np.unique(key[idx < 0])
            cols = np.stack([new >> 16, (new >> 8) & 255, new & 255], axis=1)
            d = ((cols[:, None, :] - pal[None, :, :]) ** 2).sum(axis=-1)
            lut[new] = d.argmin(axis=1)
            idx = lut[key]
        im = Image.frombytes("P", (w, h), idx.astype(np.uint8).tobytes())
        im.putpalette(flat_palette)
        out.append(im)
    return out
