"""The replay's moving parts: the marks on the team's map (links, trails, dots, goals,
messages) and the per-robot panels of their own maps, each drawn once and set per frame."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.image import AxesImage
from matplotlib.lines import Line2D
from matplotlib.text import Text

from benchmark.render.draw import LINK_DOWN, LINK_OK, map_axes, robot_colour
from benchmark.render.marks import (
    directed_pairs,
    goal_artists,
    message_artists,
    own_map_image,
    set_goal,
    set_message,
)
from benchmark.sim.extras import EpisodeExtras
from benchmark.sim.maps import UNKNOWN, explorable_mask
from benchmark.sim.trajectory import Trajectory

DASHED = (0, (2, 1.5))
"""Line style of a link whose exchange failed."""


@dataclass
class TeamMarks:
    """The replay's moving marks on the team's map: a link per pair, a trail and a dot per
    robot and, with extras, a goal per robot and an arrowhead per sender and receiver."""

    links: list[Line2D]
    trails: list[Line2D]
    dots: list[Line2D]
    goals: list[Line2D]
    goal_lines: list[Line2D]
    messages: list[Line2D]

    @classmethod
    def draw(cls, ax: Axes, n: int, n_pairs: int, cell_pt: float, extras: bool) -> TeamMarks:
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
        goals, goal_lines = goal_artists(ax, range(n), cell_pt) if extras else ([], [])
        messages = message_artists(ax, n, cell_pt) if extras else []
        return cls(links, trails, dots, goals, goal_lines, messages)

    def artists(self) -> list[Artist]:
        """In drawing order: links and trails under goals, dots and messages."""
        return [
            *self.links,
            *self.trails,
            *self.goal_lines,
            *self.goals,
            *self.dots,
            *self.messages,
        ]

    def show(
        self,
        t: int,
        pos: np.ndarray,
        traj: Trajectory,
        pairs: Sequence[tuple[int, int]],
        extras: EpisodeExtras | None,
    ) -> None:
        """Set every mark to step ``t`` (``pos`` the jittered positions)."""
        for i in range(traj.n_robots):
            self.trails[i].set_data(pos[: t + 1, i, 1], pos[: t + 1, i, 0])
            self.dots[i].set_data(pos[t : t + 1, i, 1], pos[t : t + 1, i, 0])
        in_range = int(traj.in_range[t])
        exchanged = int(traj.exchanged[t])
        for p, (i, j) in enumerate(pairs):
            line = self.links[p]
            if (in_range >> p) & 1:
                line.set_data([pos[t, i, 1], pos[t, j, 1]], [pos[t, i, 0], pos[t, j, 0]])
                ok = bool((exchanged >> p) & 1)
                line.set_color(LINK_OK if ok else LINK_DOWN)
                line.set_linestyle("-" if ok else DASHED)
            else:
                line.set_data([], [])
        if extras is None:
            return
        for i, (mark, line) in enumerate(zip(self.goals, self.goal_lines, strict=True)):
            set_goal(mark, line, pos[t, i], extras.goal(t, i))
        for mark, (i, j) in zip(self.messages, directed_pairs(traj.n_robots), strict=True):
            set_message(mark, pos[t, i], pos[t, j], bool(extras.received[t, j, i]))


@dataclass
class RobotPanel:
    """One robot's own map beside the team's: its cells and frontiers, its dot and its goal."""

    robot: int
    image: AxesImage
    grid_lines: list[Artist]
    spines: list[Artist]
    dot: Line2D
    goal: Line2D
    goal_line: Line2D
    title: Text
    explorable: np.ndarray
    shades: tuple[str, ...]

    @classmethod
    def draw(
        cls, ax: Axes, grid: np.ndarray, robot: int, cell_pt: float, shades: tuple[str, ...]
    ) -> RobotPanel:
        """Draw the panel's fixed parts on ``ax`` (``cell_pt``: one cell's size in points)."""
        h, w = grid.shape
        blank = own_map_image(np.full((h, w), UNKNOWN, dtype=np.int8), shades, frontiers=False)
        image = map_axes(ax, grid, blank, labels=False)
        ax.set_xticks([])
        ax.set_yticks([])
        colour = robot_colour(robot)
        dot = ax.plot(
            [],
            [],
            linestyle="none",
            marker="o",
            markersize=float(np.clip(cell_pt, 3.0, 6.0)),
            color=colour,
            markeredgecolor="black",
            markeredgewidth=0.6,
            zorder=5,
        )[0]
        goals, lines = goal_artists(ax, [robot], cell_pt)
        title = ax.set_title(" ", parse_math=False, color=colour, fontsize=8)
        return cls(
            robot,
            image,
            list(ax.collections),
            list(ax.spines.values()),
            dot,
            goals[0],
            lines[0],
            title,
            explorable_mask(grid),
            shades,
        )

    def artists(self) -> list[Artist]:
        return [
            self.image,
            *self.grid_lines,
            *self.spines,
            self.goal_line,
            self.goal,
            self.dot,
            self.title,
        ]

    def show(
        self, t: int, own: np.ndarray, traj: Trajectory, extras: EpisodeExtras, frontiers: bool
    ) -> None:
        """The robot's own map ``own`` after step ``t``, its position and goal at that step."""
        i = self.robot
        self.image.set_data(own_map_image(own, self.shades, frontiers))
        r, c = (float(v) for v in traj.positions[t, i])
        self.dot.set_data([c], [r])
        set_goal(self.goal, self.goal_line, (r, c), extras.goal(t, i))
        share = ((own != UNKNOWN) & self.explorable).sum() / max(int(self.explorable.sum()), 1)
        self.title.set_text(f"robot {i}: {share:.0%} known")
