"""Grid geometry: the protocol's Bresenham line and the line-of-sight tables built from it.

The Bresenham line depends only on the offset between its endpoints, so the cells strictly between
a robot and each cell within range are computed once per offset, and a map's whole line-of-sight
table is a handful of shifted array operations.
"""

from __future__ import annotations

from functools import cache

import numpy as np

__all__ = [
    "bresenham",
    "interior_table",
    "line_cells",
    "offsets",
    "sight_table",
]


def bresenham(x0: int, y0: int, x1: int, y1: int) -> list[tuple[int, int]]:
    """All-octant integer Bresenham line from (x0, y0) to (x1, y1), both ends included.

    Coordinates are (x, y) = (col, row), and the steps follow the protocol text exactly so that
    ties are broken the same way everywhere.
    """
    dx = abs(x1 - x0)
    sx = (x1 > x0) - (x1 < x0)
    dy = -abs(y1 - y0)
    sy = (y1 > y0) - (y1 < y0)
    err = dx + dy
    cells = []
    while True:
        cells.append((x0, y0))
        if x0 == x1 and y0 == y1:
            return cells
        e2 = 2 * err
        if e2 >= dy:
            err += dy
            x0 += sx
        if e2 <= dx:
            err += dx
            y0 += sy


def line_cells(a: tuple[int, int], b: tuple[int, int]) -> list[tuple[int, int]]:
    """Cells (row, col) of the line from cell ``a`` to cell ``b``, both ends included."""
    return [(y, x) for x, y in bresenham(a[1], a[0], b[1], b[0])]


@cache
def offsets(radius: int) -> np.ndarray:
    """The (2r+1)^2 offsets (d_row, d_col) within Chebyshev ``radius``, row-major.

    The index of an offset in this table is how scan-failure schedules address a cell relative to
    the robot: index k is offset (k // (2r+1) - r, k % (2r+1) - r); the centre is the robot.
    """
    span = np.arange(-radius, radius + 1)
    rows, cols = np.meshgrid(span, span, indexing="ij")
    return np.stack([rows.ravel(), cols.ravel()], axis=1).astype(np.int64)


@cache
def _interiors(radius: int) -> tuple[tuple[tuple[int, int], ...], ...]:
    """For each offset, the offsets of the cells strictly between the origin and it."""
    table = []
    for dr, dc in offsets(radius):
        cells = line_cells((0, 0), (int(dr), int(dc)))
        table.append(tuple(cells[1:-1]))
    return tuple(table)


def sight_table(grid: np.ndarray, radius: int) -> np.ndarray:
    """``table[cell, k]``: the cell at offset k from ``cell`` is in the map and in line of sight.

    ``grid`` is the ground truth (1 obstacle). In line of sight means no obstacle strictly between
    the two cells on the Bresenham line from ``cell``. Cells are flat indices ``row * W + col``.
    """
    h, w = grid.shape
    pad = radius
    blocked = np.ones((h + 2 * pad, w + 2 * pad), dtype=bool)  # outside counts as obstacle
    blocked[pad : pad + h, pad : pad + w] = grid.astype(bool)
    inside = np.zeros_like(blocked)
    inside[pad : pad + h, pad : pad + w] = True

    def shifted(a: np.ndarray, dr: int, dc: int) -> np.ndarray:
        return a[pad + dr : pad + dr + h, pad + dc : pad + dc + w]

    offs = offsets(radius)
    table = np.empty((h * w, len(offs)), dtype=bool)
    for k, ((dr, dc), between) in enumerate(zip(offs, _interiors(radius), strict=True)):
        visible = shifted(inside, int(dr), int(dc)).copy()
        for br, bc in between:
            visible &= ~shifted(blocked, br, bc)
        table[:, k] = visible.ravel()
    return table


@cache
def interior_table(radius: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat form of the cells strictly between the origin and each offset, for compiled code.

    Returns ``(start, d_row, d_col)``: offset k's interior cells are
    ``d_row[start[k]:start[k + 1]]``, ``d_col[...]`` (``start`` has one more entry than offsets).
    """
    interiors = _interiors(radius)
    start = np.zeros(len(interiors) + 1, dtype=np.int64)
    start[1:] = np.cumsum([len(cells) for cells in interiors])
    flat = [cell for cells in interiors for cell in cells]
    d_row = np.array([r for r, _ in flat], dtype=np.int64)
    d_col = np.array([c for _, c in flat], dtype=np.int64)
    return start, d_row, d_col
