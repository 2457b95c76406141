"""Figures of ground-truth maps: one map with its start corners, or a sheet of small panels."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.artist import Artist

from benchmark.render.draw import (
    PNG_DPI,
    SHADES,
    cell_image,
    cell_legend,
    cell_points,
    check_grid,
    figure_style,
    literal_title,
    map_axes,
    mark_starts,
    new_figure,
)
from benchmark.sim.maps import OBSTACLE, explorable_mask


def save_map_png(grid: np.ndarray, path: Path, title: str | None = None) -> None:
    """A ground-truth map: free white, obstacle black, the protocol's four start corners marked.

    Maps of at most :data:`GRID_LINES_MAX` cells a side get thin lines around every cell.
    """
    grid = np.asarray(grid)
    check_grid(grid)
    h, w = grid.shape
    aspect = h / w
    side = 4.6
    with figure_style():
        fig = new_figure(side + 0.6, side * aspect + 1.4)
        ax = fig.add_subplot()
        map_axes(ax, grid, cell_image(grid, None, SHADES))
        cell_pt = cell_points(grid, side)
        handles: list[Artist] = [*cell_legend(SHADES, observed_only=True)]
        if h >= 2 and w >= 2:
            handles += mark_starts(ax, h, w, cell_pt)
        n_obst = int((grid == OBSTACLE).sum())
        n_expl = int(explorable_mask(grid).sum())
        stats = f"{h}×{w} cells, {n_obst / grid.size:.0%} obstacles, {n_expl} explorable"
        literal_title(ax, stats if title is None else f"{title}\n{stats}")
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
    with figure_style():
        fig = new_figure(2.1 * cols, 2.3 * rows)
        for i, (grid, title) in enumerate(zip(grids, titles, strict=True)):
            ax = fig.add_subplot(rows, cols, i + 1)
            ax.imshow(cell_image(np.asarray(grid), None, SHADES), interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            literal_title(ax, title, fontsize=8)
        fig.savefig(path, dpi=PNG_DPI // 2, bbox_inches="tight", pad_inches=0.04)
