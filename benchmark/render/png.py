"""The episode still: the team's paths, frontiers and last goals over the map, coverage, distance,
contacts and messages over time, and optionally each robot's final map."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure, FigureBase
from matplotlib.patches import Patch

from benchmark.api.protocol import Rules
from benchmark.render.draw import (
    PNG_DPI,
    SHADES,
    cell_image,
    cell_legend,
    cell_points,
    check_episode,
    draw_paths,
    figure_style,
    jitter,
    legend_columns,
    literal_title,
    map_axes,
    new_figure,
    robot_colour,
    shades_for,
)
from benchmark.render.marks import (
    check_extras,
    frontier_cells,
    frontier_handle,
    goal_artists,
    goal_handle,
    message_tick_handle,
    message_ticks,
    own_map_image,
    set_goal,
    union_map,
    with_frontiers,
)
from benchmark.render.sight import first_seen_steps
from benchmark.sim.extras import EpisodeExtras
from benchmark.sim.maps import UNKNOWN, explorable_mask
from benchmark.sim.metrics import step_distances
from benchmark.sim.trajectory import Trajectory

_MAP_IN = 4.6
"""Width of the team map, in inches."""


def save_episode_png(
    grid: np.ndarray,
    traj: Trajectory,
    path: Path,
    title: str | None = None,
    local_maps: np.ndarray | None = None,
    *,
    extras: EpisodeExtras | None = None,
    robot_maps: bool = True,
    frontiers: bool = True,
) -> None:
    """An episode: the team's paths and frontiers over the map, coverage, distance and contacts
    over time; ``title`` (e.g. :meth:`EpisodeLabel.text`) above a line of steps and coverage.

    Cells the team never observed are shaded and, with ``frontiers``, the frontier cells of what
    it observed are marked (on each robot's panel, those of its own map).
    With ``local_maps`` (int8[N, H, W], -1 unknown, 0 free, 1 obstacle: the robots' final maps,
    or taken from ``extras``) the observed area is their union, exactly, and with ``robot_maps``
    one small panel per robot shows its own map and frontiers; without them it is approximate
    (line of sight re-run from the positions; scan failures not shown). ``extras`` also adds each
    robot's last goal, with a line from its end, and the messages on the contact strip.
    """
    grid = np.asarray(grid)
    check_episode(grid, traj)
    check_extras(grid, traj, extras)
    last = len(traj.known) - 1
    if local_maps is None and extras is not None:
        local_maps = extras.robot_maps(grid, last)
    local_maps, known = _observed(grid, traj, local_maps)
    steps = np.arange(len(traj.known))
    coverage = 100.0 * traj.known / max(traj.n_explorable, 1)
    complete = traj.known[-1] == traj.n_explorable
    panels = local_maps if robot_maps else None

    with figure_style():
        fig, top, bottom = _episode_figure(grid, with_maps=panels is not None)
        gs = top.add_gridspec(3, 2, width_ratios=(1.15, 1.0), height_ratios=(3.0, 2.4, 1.0))
        ax_map = top.add_subplot(gs[:, 0])
        ax_cov = top.add_subplot(gs[0, 1])
        ax_dist = top.add_subplot(gs[1, 1], sharex=ax_cov)
        ax_comm = top.add_subplot(gs[2, 1], sharex=ax_cov)
        _team_map_panel(ax_map, grid, traj, known, local_maps is not None, extras, frontiers)
        _coverage_panel(ax_cov, steps, coverage, complete)
        _distance_panel(ax_dist, steps, traj)
        _contact_panel(ax_comm, traj, last, extras)
        for ax in (ax_cov, ax_dist):
            ax.tick_params(labelbottom=False)
            ax.grid(axis="y", color="#E5E5E5", linewidth=0.6)
            ax.set_axisbelow(True)
        if bottom is not None and panels is not None:
            _local_map_panels(bottom, grid, traj, panels, extras, frontiers)

        status = "complete" if complete else "incomplete"
        stats = f"{last} steps, {status}, coverage {coverage[-1]:.1f}%"
        heading = f"Episode: {stats}" if title is None else f"{title}\n{stats}"
        literal_title(fig, heading, fontsize=11)
        fig.savefig(path, dpi=PNG_DPI)


def _observed(
    grid: np.ndarray, traj: Trajectory, local_maps: np.ndarray | None
) -> tuple[np.ndarray | None, np.ndarray]:
    """The checked ``local_maps`` (if given), and bool[H, W]: the cells the team observed."""
    h, w = grid.shape
    n = traj.n_robots
    if local_maps is not None:
        local_maps = np.asarray(local_maps)
        if local_maps.shape != (n, h, w):
            raise ValueError(f"local_maps must have shape {(n, h, w)}, got {local_maps.shape}")
        return local_maps, (local_maps != UNKNOWN).any(axis=0)
    return None, first_seen_steps(grid, traj.positions) >= 0


def _episode_figure(
    grid: np.ndarray, with_maps: bool
) -> tuple[Figure, FigureBase, FigureBase | None]:
    """The figure, its upper part for the four main panels and the lower for the robots' maps."""
    h, w = grid.shape
    top_h = max(_MAP_IN * h / w, 3.2) + 1.5
    bottom_h = 2.5 if with_maps else 0.0
    fig = new_figure(10.5, top_h + bottom_h)
    if not with_maps:
        return fig, fig, None
    subs = fig.subfigures(2, 1, squeeze=False, height_ratios=(top_h, bottom_h), hspace=0.02)
    assert isinstance(subs, np.ndarray)
    return fig, subs[0, 0], subs[1, 0]


def _team_map_panel(
    ax: Axes,
    grid: np.ndarray,
    traj: Trajectory,
    known: np.ndarray,
    exact: bool,
    extras: EpisodeExtras | None,
    frontiers: bool,
) -> None:
    n = traj.n_robots
    shades = shades_for(grid, under_paths=True)
    image = cell_image(grid, known, shades)
    if frontiers:
        image = with_frontiers(image, frontier_cells(union_map(grid, known)))
    map_axes(ax, grid, image)
    cell_pt = cell_points(grid, _MAP_IN)
    handles = draw_paths(ax, grid, traj, cell_pt)
    if extras is not None:
        ends = traj.positions[-1].astype(float) + jitter(n)
        for i, (mark, line) in enumerate(zip(*goal_artists(ax, range(n), cell_pt), strict=True)):
            set_goal(mark, line, ends[i], extras.goal(len(traj.known) - 1, i))
        handles.append(goal_handle())
    observed = "observed area" if exact else "approx. observed area"
    literal_title(ax, f"Team paths ({observed})")
    cells = [*cell_legend(shades, observed_only=False), *([frontier_handle()] if frontiers else [])]
    legend_columns(
        ax,
        [handles[:n], handles[n:], cells[:2], cells[2:]],
        loc="upper center",
        bbox_to_anchor=(0.5, -0.08),
        handlelength=1.4,
        columnspacing=1.0,
    )


def _coverage_panel(ax: Axes, steps: np.ndarray, coverage: np.ndarray, complete: bool) -> None:
    last = int(steps[-1])
    ax.plot(steps, coverage, color="black", linewidth=1.4, drawstyle="steps-post")
    ax.axhline(100.0, color="#999999", linewidth=0.6, linestyle=":")
    ax.set_ylim(0, 104)
    ax.set_ylabel("coverage (%)")
    end_text = f"complete at step {last}" if complete else f"{coverage[-1]:.1f}% at step {last}"
    ax.annotate(
        end_text,
        xy=(last, coverage[-1]),
        xytext=(-4, -12),
        textcoords="offset points",
        ha="right",
        va="top",
        fontsize=8,
    )
    literal_title(ax, "Coverage of explorable cells")


def _distance_panel(ax: Axes, steps: np.ndarray, traj: Trajectory) -> None:
    dist = np.cumsum(step_distances(traj.positions), axis=0)
    for i in range(traj.n_robots):
        ax.plot(steps, dist[:, i], color=robot_colour(i), linewidth=1.0, label=f"robot {i}")
    ax.plot(steps, dist.sum(axis=1), color="black", linewidth=1.4, label="team")
    ax.set_ylabel("distance (cells)")
    ax.set_ylim(bottom=0)
    ax.legend(loc="upper left", ncol=2, handlelength=1.4)
    literal_title(ax, "Cumulative distance travelled")


def _pair_states(traj: Trajectory, n_pairs: int) -> np.ndarray:
    """int[P, S]: 0 out of range, 1 in range without exchange, 2 exchanged."""
    bits = np.arange(n_pairs, dtype=np.uint32)[:, None]
    in_range = (traj.in_range[None, :] >> bits) & 1
    exchanged = (traj.exchanged[None, :] >> bits) & 1
    return (in_range + exchanged).astype(np.int64)


def _contact_panel(ax: Axes, traj: Trajectory, last: int, extras: EpisodeExtras | None) -> None:
    pairs = Rules(n_robots=traj.n_robots).pairs
    states = _pair_states(traj, len(pairs))
    comm_cmap = ListedColormap(["#FFFFFF", "#BDBDBD", "#404040"])
    ax.imshow(
        states,
        aspect="auto",
        interpolation="nearest",
        cmap=comm_cmap,
        vmin=0,
        vmax=2,
        extent=(-0.5, last + 0.5, len(pairs) - 0.5, -0.5),
    )
    ax.set_yticks(range(len(pairs)), [f"{i}–{j}" for i, j in pairs])
    ax.tick_params(axis="y", length=0)
    ax.set_ylabel("pair")
    ax.set_xlabel("step")
    ax.set_xlim(-0.5, max(last, 1) + 0.5)
    handles: list[Artist] = [
        Patch(facecolor="#BDBDBD", label="in range"),
        Patch(facecolor="#404040", label="exchanged"),
    ]
    if extras is not None:
        message_ticks(ax, extras.received, pairs)
        handles.append(message_tick_handle())
    ax.legend(
        handles=handles,
        loc="lower left",
        bbox_to_anchor=(0.0, 1.0),
        ncol=len(handles),
        borderaxespad=0.1,
        handlelength=1.2,
    )


def _local_map_panels(
    bottom: FigureBase,
    grid: np.ndarray,
    traj: Trajectory,
    local_maps: np.ndarray,
    extras: EpisodeExtras | None,
    frontiers: bool,
) -> None:
    """One small panel per robot: its own final map and frontiers, its last position and goal,
    the share it knew and, with ``extras``, how many messages it received."""
    expl = explorable_mask(grid)
    last = len(traj.known) - 1
    axes = bottom.subplots(1, traj.n_robots, squeeze=False)[0]
    cell_pt = cell_points(grid, 2.0)
    for i, ax in enumerate(axes):
        own = local_maps[i]
        map_axes(ax, grid, own_map_image(own, SHADES, frontiers), labels=False)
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
        text = f"robot {i}'s map ({share:.0%} known)"
        if extras is not None:
            marks, lines = goal_artists(ax, [i], cell_pt)
            set_goal(marks[0], lines[0], (float(r), float(c)), extras.goal(last, i))
            text = f"robot {i}: {share:.0%} known, {int(extras.received[:, i].sum())} messages in"
        literal_title(ax, text, color=robot_colour(i), fontsize=9)
    frontier = ", yellow: frontier" if frontiers else ""
    bottom.suptitle(f"Final local maps (grey: unknown{frontier})", fontsize=9)
