"""Drawing primitives for what robots decide and say: frontier cells, goals and messages.

Each mark is an artist made once (empty) and then set to a step's state, so that the still (one
state) and the replay (one state per frame, blitted) draw them with the same code.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from benchmark.api.planning import frontier_mask
from benchmark.render.draw import rgba, robot_colour
from benchmark.sim.extras import EpisodeExtras
from benchmark.sim.maps import OBSTACLE, UNKNOWN
from benchmark.sim.trajectory import Trajectory

FRONTIER = "#FFD23F"
"""Frontier cells (known free, with an unknown 8-neighbour): a yellow no robot colour uses
below seven robots, apart from the white and greys of the cells."""
GOAL_MARKER = "X"
MESSAGE_AT = 0.62
"""Where along the line from sender to receiver a message's arrowhead sits (0 sender, 1
receiver): past the middle, so that the two directions of one link stay apart."""


def check_extras(grid: np.ndarray, traj: Trajectory, extras: EpisodeExtras | None) -> None:
    """Raise ValueError unless ``extras`` (if given) were recorded with ``traj`` on ``grid``."""
    if extras is None:
        return
    s, n = len(traj.known), traj.n_robots
    expected = {
        "goals": (s, n, 2),
        "received": (s, n, n),
        "first_known": (n, *grid.shape),
    }
    for name, shape in expected.items():
        got = getattr(extras, name).shape
        if got != shape:
            raise ValueError(f"extras.{name} has shape {got}, this trajectory needs {shape}")


# ------------------------------------------------------------------------------------ cells


def union_map(grid: np.ndarray, known: np.ndarray) -> np.ndarray:
    """int8[H, W]: the map a team knowing ``known`` would hold (-1 unknown, else the truth)."""
    return np.where(known, np.asarray(grid, dtype=np.int8), np.int8(UNKNOWN))


def frontier_cells(local_map: np.ndarray) -> np.ndarray:
    """bool[H, W]: the frontier cells of a map, by the interface's own definition."""
    return frontier_mask(np.ascontiguousarray(local_map, dtype=np.int8))


def own_map_image(own: np.ndarray, shades: tuple[str, ...], frontiers: bool = True) -> np.ndarray:
    """uint8[H, W, 4]: a robot's own map: free, obstacle, unknown (one shade, whatever the
    truth, since the robot cannot tell) and, if asked, its frontier cells."""
    cls = np.where(own == UNKNOWN, 2, np.where(own == OBSTACLE, 1, 0))
    if frontiers:
        cls[frontier_cells(own)] = len(shades)
    return rgba((*shades, FRONTIER))[cls]


def with_frontiers(image: np.ndarray, frontier: np.ndarray) -> np.ndarray:
    """``image`` (uint8[H, W, 4]) with the ``frontier`` cells in the frontier colour."""
    out = image.copy()
    out[frontier] = rgba((FRONTIER,))[0]
    return out


# ------------------------------------------------------------------------------------ goals


def goal_artists(
    ax: Axes, robots: Iterable[int], cell_pt: float
) -> tuple[list[Line2D], list[Line2D]]:
    """Per robot of ``robots``, empty: a cross on its goal and a dotted line from it to the goal,
    in its colour."""
    ms = float(np.clip(cell_pt * 0.55, 5.0, 9.0))
    lw = float(np.clip(cell_pt * 0.08, 0.7, 1.3))
    marks, lines = [], []
    for i in robots:
        colour = robot_colour(i)
        lines.append(
            ax.plot([], [], color=colour, linewidth=lw, linestyle=(0, (1, 1.5)), zorder=4)[0]
        )
        marks.append(
            ax.plot(
                [],
                [],
                linestyle="none",
                marker=GOAL_MARKER,
                markersize=ms,
                color=colour,
                markeredgecolor="black",
                markeredgewidth=0.6,
                zorder=6,
            )[0]
        )
    return marks, lines


def set_goal(mark: Line2D, line: Line2D, at: Sequence[float], goal: tuple[int, int] | None) -> None:
    """Show ``goal`` (row, col) and the line to it from ``at`` (row, col); nothing if None."""
    if goal is None:
        mark.set_data([], [])
        line.set_data([], [])
        return
    mark.set_data([goal[1]], [goal[0]])
    line.set_data([at[1], goal[1]], [at[0], goal[0]])


# ------------------------------------------------------------------------------------ messages


def directed_pairs(n: int) -> list[tuple[int, int]]:
    """Every (sender, receiver) of ``n`` robots, in a fixed order."""
    return [(i, j) for i in range(n) for j in range(n) if i != j]


def message_artists(ax: Axes, n: int, cell_pt: float) -> list[Line2D]:
    """Per :func:`directed_pairs` entry, empty: an arrowhead in the sender's colour."""
    ms = float(np.clip(cell_pt * 0.5, 5.0, 8.0))
    return [
        ax.plot(
            [],
            [],
            linestyle="none",
            marker=(3, 0, 0),
            markersize=ms,
            color=robot_colour(i),
            markeredgecolor="black",
            markeredgewidth=0.5,
            zorder=7,
        )[0]
        for i, _ in directed_pairs(n)
    ]


def set_message(mark: Line2D, src: Sequence[float], dst: Sequence[float], sent: bool) -> None:
    """An arrowhead from ``src`` towards ``dst`` (both (row, col)) if ``sent``, else nothing."""
    if not sent:
        mark.set_data([], [])
        return
    dr, dc = dst[0] - src[0], dst[1] - src[1]
    # Rows grow downwards on the map, so the arrow's upward component is -dr; the triangle
    # marker points up at angle 0.
    angle = round(math.degrees(math.atan2(-dr, dc))) - 90
    mark.set_marker((3, 0, angle))
    mark.set_data([src[1] + MESSAGE_AT * dc], [src[0] + MESSAGE_AT * dr])


def message_ticks(ax: Axes, received: np.ndarray, pairs: Sequence[tuple[int, int]]) -> None:
    """On a pair-by-step strip (row p = pair p): a tick in the sender's colour at every step a
    message crossed the pair, the upper half for the first robot's, the lower for the second's.

    ``received`` is bool[S, N, N], ``received[t, receiver, sender]``.
    """
    for p, (i, j) in enumerate(pairs):
        for sender, receiver, dy in ((i, j, -0.22), (j, i, 0.22)):
            steps = np.flatnonzero(received[:, receiver, sender])
            if steps.size:
                ax.plot(
                    steps,
                    np.full(steps.size, p + dy),
                    linestyle="none",
                    marker="|",
                    markersize=4.0,
                    markeredgewidth=1.0,
                    color=robot_colour(sender),
                    zorder=3,
                )


# ------------------------------------------------------------------------------------ legend


def frontier_handle() -> Patch:
    return Patch(facecolor=FRONTIER, edgecolor="#777777", linewidth=0.5, label="frontier")


def goal_handle() -> Line2D:
    return Line2D(
        [],
        [],
        linestyle=(0, (1, 1.5)),
        marker=GOAL_MARKER,
        color="#555555",
        markeredgecolor="black",
        markeredgewidth=0.6,
        label="goal",
    )


def message_tick_handle() -> Line2D:
    return Line2D(
        [],
        [],
        linestyle="none",
        marker="|",
        markersize=6.0,
        markeredgewidth=1.2,
        color="#555555",
        label="message (sender's colour)",
    )


def message_handle() -> Line2D:
    """An arrowhead pointing right: a message, drawn in its sender's colour."""
    return Line2D(
        [],
        [],
        linestyle="none",
        marker=(3, 0, -90),
        color="#555555",
        markeredgecolor="black",
        markeredgewidth=0.5,
        label="message",
    )
