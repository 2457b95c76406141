"""The episode replay: animated GIF frames of positions, trails, links and known area, drawn by
blitting, then indexed to one shared palette with pillow."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import zip_longest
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
from PIL import Image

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
    map_axes,
    new_figure,
    rgba,
    robot_colour,
    shades_for,
)
from benchmark.render.sight import first_seen_steps
from benchmark.sim.trajectory import Trajectory

_MAP_IN = 4.2
"""Width of the map, in inches."""
_DASHED = (0, (2, 1.5))
"""Line style of a link whose exchange failed."""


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
    check_episode(grid, traj)
    if fps < 1:
        raise ValueError(f"fps must be at least 1, got {fps}")
    known_at = _known_area(grid, traj, known_frames)
    chosen = frame_steps(len(traj.known), max_frames)
    n = traj.n_robots
    shades = shades_for(grid, under_paths=True)
    with figure_style():
        replay = _Replay.draw(grid, traj, shades)
        frames = [replay.frame(int(t), known_at(int(t))) for t in chosen]
    exact = ("#FFFFFF", "#000000", *shades, *ROBOT_COLOURS[:n], LINK_OK, LINK_DOWN, GRID_LINE)
    _write_gif(frames, path, fps, exact)


def _known_area(
    grid: np.ndarray, traj: Trajectory, known_frames: np.ndarray | None
) -> Callable[[int], np.ndarray]:
    """bool[H, W] for a step: the team's known cells after it, given or re-run from positions."""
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

    return known_at


@dataclass
class _Replay:
    """The replay's figure, drawn once, and the artists each frame redraws over its background."""

    grid: np.ndarray
    traj: Trajectory
    shades: tuple[str, ...]
    pos: np.ndarray
    """float[S, N, 2]: the positions, each robot shifted by its jitter."""
    coverage: np.ndarray
    pairs: Sequence[tuple[int, int]]
    fig: Figure
    canvas: FigureCanvasAgg
    background: Any
    image: AxesImage
    lines: _Lines
    title: Text
    moving: list[Artist]

    @classmethod
    def draw(cls, grid: np.ndarray, traj: Trajectory, shades: tuple[str, ...]) -> _Replay:
        """Draw what stays fixed once, fix the layout and save the background for blitting."""
        h, w = grid.shape
        n = traj.n_robots
        pairs = Rules(n_robots=n).pairs
        fig = new_figure(_MAP_IN + 0.7, _MAP_IN * h / w + 1.35, dpi=GIF_DPI)
        ax = fig.add_subplot()
        image = map_axes(ax, grid, cell_image(grid, np.zeros((h, w), dtype=bool), shades))
        lines = _Lines.draw(ax, n, len(pairs), cell_points(grid, _MAP_IN))
        _legend(ax, n, shades)
        title = ax.set_title(" ", parse_math=False)
        canvas = fig.canvas
        assert isinstance(canvas, FigureCanvasAgg)
        canvas.draw()  # fixes the constrained layout once, for every frame
        fig.set_layout_engine("none")
        # Blitting: what changes is redrawn over a saved background, the axes' ticks and the
        # legend are drawn once. The spines go over the map again, as in a full draw.
        grid_lines = list(ax.collections)
        moving = [image, *grid_lines, *lines.trails, *lines.links, *lines.dots]
        moving += [*ax.spines.values(), title]
        for artist in moving:
            artist.set_animated(True)
        canvas.draw()
        return cls(
            grid=grid,
            traj=traj,
            shades=shades,
            pos=traj.positions.astype(float) + jitter(n)[None],
            coverage=100.0 * traj.known / max(traj.n_explorable, 1),
            pairs=pairs,
            fig=fig,
            canvas=canvas,
            background=canvas.copy_from_bbox(fig.bbox),
            image=image,
            lines=lines,
            title=title,
            moving=moving,
        )

    def frame(self, t: int, known: np.ndarray) -> np.ndarray:
        """uint8[H, W, 3]: the replay at step ``t``, the team knowing ``known``."""
        pos, traj, lines = self.pos, self.traj, self.lines
        self.image.set_data(cell_image(self.grid, known, self.shades))
        for i in range(traj.n_robots):
            lines.trails[i].set_data(pos[: t + 1, i, 1], pos[: t + 1, i, 0])
            lines.dots[i].set_data(pos[t : t + 1, i, 1], pos[t : t + 1, i, 0])
        in_range = int(traj.in_range[t])
        exchanged = int(traj.exchanged[t])
        for p, (i, j) in enumerate(self.pairs):
            line = lines.links[p]
            if (in_range >> p) & 1:
                line.set_data([pos[t, i, 1], pos[t, j, 1]], [pos[t, i, 0], pos[t, j, 0]])
                ok = bool((exchanged >> p) & 1)
                line.set_color(LINK_OK if ok else LINK_DOWN)
                line.set_linestyle("-" if ok else _DASHED)
            else:
                line.set_data([], [])
        n_steps = len(traj.known)
        self.title.set_text(f"step {t} / {n_steps - 1}    coverage {self.coverage[t]:.1f}%")
        self.canvas.restore_region(self.background)
        for artist in self.moving:
            self.fig.draw_artist(artist)
        rgb = np.asarray(self.canvas.buffer_rgba())[..., :3]
        return rgb.copy()


@dataclass
class _Lines:
    """The replay's moving lines: a link per pair, a trail and a dot per robot."""

    links: list[Line2D]
    trails: list[Line2D]
    dots: list[Line2D]

    @classmethod
    def draw(cls, ax: Axes, n: int, n_pairs: int, cell_pt: float) -> _Lines:
        lw = float(np.clip(cell_pt * 0.11, 0.7, 1.6))
        ms = float(np.clip(cell_pt * 0.6, 7.0, 9.0))
        links = [ax.plot([], [], color=LINK_OK, linewidth=1.3, zorder=4)[0] for _ in range(n_pairs)]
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
        return cls(links, trails, dots)


def _legend(ax: Axes, n: int, shades: tuple[str, ...]) -> None:
    """Robots in one column, link styles and the unobserved shade beside them."""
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
        Line2D([], [], color=LINK_OK, linewidth=1.3, label="link, exchanged"),
        Line2D(
            [], [], color=LINK_DOWN, linewidth=1.3, linestyle=_DASHED, label="link, no exchange"
        ),
        Patch(facecolor=shades[2], edgecolor="#777777", linewidth=0.5, label="unobserved"),
    ]
    columns = [[a for a in pair if a is not None] for pair in zip_longest(robots, others)]
    legend_columns(
        ax,
        columns,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.09),
        handlelength=1.6,
        columnspacing=0.9,
    )


def _write_gif(frames: list[np.ndarray], path: Path, fps: int, exact: Sequence[str]) -> None:
    """The frames as one GIF on one palette, ``fps`` a second, the last frame held longer."""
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
    fixed = rgba(tuple(dict.fromkeys(exact)))[:, :3]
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
