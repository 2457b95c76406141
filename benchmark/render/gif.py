"""The episode replay: animated GIF frames of positions, trails, links, known area and frontiers,
with goals, messages and each robot's own map when the episode's extras were recorded, drawn by
blitting, then indexed to one shared palette with pillow (:mod:`benchmark.render.gif_file`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.image import AxesImage
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.text import Text

from benchmark.api.protocol import Rules
from benchmark.render.draw import (
    GIF_DPI,
    GRID_LINE,
    LINK_DOWN,
    LINK_OK,
    ROBOT_COLOURS,
    cell_image,
    cell_points,
    check_episode,
    figure_style,
    jitter,
    legend_columns,
    literal_title,
    map_axes,
    new_figure,
    robot_colour,
    shades_for,
)
from benchmark.render.gif_file import write_gif
from benchmark.render.marks import (
    FRONTIER,
    check_extras,
    frontier_cells,
    frontier_handle,
    goal_handle,
    message_handle,
    union_map,
    with_frontiers,
)
from benchmark.render.replay_parts import DASHED, RobotPanel, TeamMarks
from benchmark.render.sight import first_seen_steps
from benchmark.sim.extras import EpisodeExtras
from benchmark.sim.trajectory import Trajectory

_MAP_IN = 4.2
"""Width of the team's map, in inches."""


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


def save_episode_gif(
    grid: np.ndarray,
    traj: Trajectory,
    path: Path,
    fps: int = 8,
    max_frames: int = 150,
    known_frames: np.ndarray | None = None,
    *,
    title: str | None = None,
    extras: EpisodeExtras | None = None,
    robot_maps: bool = False,
    frontiers: bool = True,
) -> None:
    """An animated replay: positions, trails, in-range links, the team's known area and its
    frontier cells (``frontiers``), under ``title`` (e.g. :meth:`EpisodeLabel.text`).

    Frames are ``max_frames`` steps at most, evenly spread, the last step always included (it is
    held a little longer). Links are drawn between robots in communication range, solid when their
    exchange succeeded and dashed when it did not. Each frame's heading gives the step and the
    exact coverage. Links, goals and messages are those of the frame's own step.

    The known area is ``known_frames`` (bool[S, H, W], the team's known cells after each step),
    else the union of the robots' maps in ``extras``; otherwise approximate known area: scan
    failures not shown (line of sight re-run from the recorded positions with
    :func:`first_seen_steps`). ``extras`` adds each robot's goal (a cross and a dotted line) and
    every message (an arrowhead from sender to receiver in the sender's colour); with
    ``robot_maps`` a small panel per robot shows its own map, frontiers and goal in every frame.
    """
    grid = np.asarray(grid)
    check_episode(grid, traj)
    check_extras(grid, traj, extras)
    if fps < 1:
        raise ValueError(f"fps must be at least 1, got {fps}")
    if robot_maps and extras is None:
        raise ValueError("robot_maps needs the episode's extras (each robot's map per step)")
    known_at = _known_area(grid, traj, known_frames, extras)
    chosen = frame_steps(len(traj.known), max_frames)
    n = traj.n_robots
    shades = shades_for(grid, under_paths=True)
    look = _Look(shades, frontiers, title, extras, robot_maps)
    with figure_style():
        replay = _Replay.draw(grid, traj, look)
        frames = [replay.frame(int(t), known_at(int(t))) for t in chosen]
    exact = ("#FFFFFF", "#000000", *shades, *ROBOT_COLOURS[:n], LINK_OK, LINK_DOWN, GRID_LINE)
    write_gif(frames, path, fps, (*exact, FRONTIER) if frontiers else exact)


def episode_frame(
    grid: np.ndarray, traj: Trajectory, known: np.ndarray, *, frontiers: bool = True
) -> np.ndarray:
    """uint8[H, W, 3]: the replay's frame of the trajectory's last step, the team knowing
    ``known`` (bool[H, W]), drawn as :func:`save_episode_gif` draws it (for an environment's
    ``render()``)."""
    grid = np.asarray(grid)
    check_episode(grid, traj)
    known = np.asarray(known, dtype=bool)
    if known.shape != grid.shape:
        raise ValueError(f"known must have the map's shape {grid.shape}, got {known.shape}")
    look = _Look(shades_for(grid, under_paths=True), frontiers, None, None, False)
    with figure_style():
        return _Replay.draw(grid, traj, look).frame(len(traj.known) - 1, known)


def _known_area(
    grid: np.ndarray,
    traj: Trajectory,
    known_frames: np.ndarray | None,
    extras: EpisodeExtras | None,
) -> Callable[[int], np.ndarray]:
    """bool[H, W] for a step: the team's known cells after it, given, from the robots' maps, or
    re-run from positions."""
    h, w = grid.shape
    n_steps = len(traj.known)
    if known_frames is not None:
        given = np.asarray(known_frames, dtype=bool)
        if given.shape != (n_steps, h, w):
            raise ValueError(f"known_frames must have shape {(n_steps, h, w)}, got {given.shape}")

        def known_at(t: int) -> np.ndarray:
            return given[t]
    elif extras is not None:
        first = extras.first_known

        def known_at(t: int) -> np.ndarray:
            return np.asarray(((first >= 0) & (first <= t)).any(axis=0))
    else:
        seen = first_seen_steps(grid, traj.positions)

        def known_at(t: int) -> np.ndarray:
            return (seen >= 0) & (seen <= t)

    return known_at


@dataclass(frozen=True)
class _Look:
    """What the replay shows besides positions, trails and links."""

    shades: tuple[str, ...]
    frontiers: bool
    title: str | None
    extras: EpisodeExtras | None
    robot_maps: bool


@dataclass
class _Replay:
    """The replay's figure, drawn once, and the artists each frame redraws over its background."""

    grid: np.ndarray
    traj: Trajectory
    look: _Look
    pos: np.ndarray
    """float[S, N, 2]: the positions, each robot shifted by its jitter."""
    coverage: np.ndarray
    pairs: Sequence[tuple[int, int]]
    fig: Figure
    canvas: FigureCanvasAgg
    background: Any
    image: AxesImage
    lines: TeamMarks
    panels: list[RobotPanel]
    title: Text
    moving: list[Artist]

    @classmethod
    def draw(cls, grid: np.ndarray, traj: Trajectory, look: _Look) -> _Replay:
        """Draw what stays fixed once, fix the layout and save the background for blitting."""
        h, w = grid.shape
        n = traj.n_robots
        pairs = Rules(n_robots=n).pairs
        fig, ax, panel_axes = _layout(h, w, n, n if look.robot_maps else 0, look.title is not None)
        image = map_axes(ax, grid, cell_image(grid, np.zeros((h, w), dtype=bool), look.shades))
        lines = TeamMarks.draw(
            ax, n, len(pairs), cell_points(grid, _MAP_IN), look.extras is not None
        )
        cell_pt = cell_points(grid, _MAP_IN / max(n, 1))
        panels = [
            RobotPanel.draw(a, grid, i, cell_pt, look.shades) for i, a in enumerate(panel_axes)
        ]
        _legend(ax, n, look)
        title = ax.set_title(" ", parse_math=False)
        if look.title is not None:
            literal_title(fig, look.title, fontsize=10)
        canvas = fig.canvas
        assert isinstance(canvas, FigureCanvasAgg)
        canvas.draw()  # fixes the constrained layout once, for every frame
        fig.set_layout_engine("none")
        # Blitting: what changes is redrawn over a saved background, the axes' ticks and the
        # legend are drawn once. Grid lines and spines go over the maps again, as in a full draw.
        moving: list[Artist] = [image, *ax.collections, *lines.artists(), *ax.spines.values()]
        for panel in panels:
            moving += panel.artists()
        moving.append(title)
        for artist in moving:
            artist.set_animated(True)
        canvas.draw()
        return cls(
            grid=grid,
            traj=traj,
            look=look,
            pos=traj.positions.astype(float) + jitter(n)[None],
            coverage=100.0 * traj.known / max(traj.n_explorable, 1),
            pairs=pairs,
            fig=fig,
            canvas=canvas,
            background=canvas.copy_from_bbox(fig.bbox),
            image=image,
            lines=lines,
            panels=panels,
            title=title,
            moving=moving,
        )

    def frame(self, t: int, known: np.ndarray) -> np.ndarray:
        """uint8[H, W, 3]: the replay at step ``t``, the team knowing ``known``."""
        grid, look = self.grid, self.look
        image = cell_image(grid, known, look.shades)
        if look.frontiers:
            image = with_frontiers(image, frontier_cells(union_map(grid, known)))
        self.image.set_data(image)
        self.lines.show(t, self.pos, self.traj, self.pairs, look.extras)
        if self.panels:
            assert look.extras is not None
            maps = look.extras.robot_maps(grid, t)
            for panel in self.panels:
                panel.show(t, maps[panel.robot], self.traj, look.extras, look.frontiers)
        n_steps = len(self.traj.known)
        self.title.set_text(f"step {t} / {n_steps - 1}    coverage {self.coverage[t]:.1f}%")
        self.canvas.restore_region(self.background)
        for artist in self.moving:
            self.fig.draw_artist(artist)
        rgb = np.asarray(self.canvas.buffer_rgba())[..., :3]
        return rgb.copy()


def _layout(h: int, w: int, n: int, n_panels: int, titled: bool) -> tuple[Figure, Axes, list[Axes]]:
    """The figure, the team's map and, if asked, a column (two past four) of per-robot panels."""
    map_h = _MAP_IN * h / w
    legend_rows = max(n, 3)
    fig_h = map_h + 0.95 + 0.2 * legend_rows + (0.4 if titled else 0.0)
    if not n_panels:
        fig = new_figure(_MAP_IN + 0.7, fig_h, dpi=GIF_DPI)
        return fig, fig.add_subplot(), []
    cols = 1 if n_panels <= 4 else 2
    rows = -(-n_panels // cols)
    side = (map_h - 0.25 * rows) / rows * w / h  # each panel's width, its title above it
    fig = new_figure(_MAP_IN + 0.7 + cols * (side + 0.15), fig_h, dpi=GIF_DPI)
    # Subfigures lay out apart: the team's map and its legend as without panels.
    subs = fig.subfigures(
        1, 2, squeeze=False, width_ratios=(_MAP_IN + 0.7, cols * (side + 0.15)), wspace=0.0
    )
    assert isinstance(subs, np.ndarray)
    left, right = subs[0, 0], subs[0, 1]
    ax = left.add_subplot()
    grid = right.subplots(rows, cols, squeeze=False)
    panels = [grid[i % rows, i // rows] for i in range(n_panels)]
    for extra in grid.ravel()[n_panels:]:
        extra.set_visible(False)
    return fig, ax, panels


def _legend(ax: Axes, n: int, look: _Look) -> None:
    """Robots in one column, then link styles, cell shades and marks in columns as tall."""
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
    others: list[Artist] = [
        Line2D([], [], color=LINK_OK, linewidth=1.3, label="link, exchanged"),
        Line2D([], [], color=LINK_DOWN, linewidth=1.3, linestyle=DASHED, label="link, no exchange"),
        Patch(facecolor=look.shades[2], edgecolor="#777777", linewidth=0.5, label="unobserved"),
    ]
    if look.frontiers:
        others.append(frontier_handle())
    if look.extras is not None:
        others += [goal_handle(), message_handle()]
    height = max(n, 3)
    columns: list[Sequence[Artist]] = [robots]
    columns += [others[k : k + height] for k in range(0, len(others), height)]
    legend_columns(
        ax,
        columns,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.09),
        handlelength=1.6,
        columnspacing=0.9,
    )
