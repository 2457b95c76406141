"""Ground-truth maps: validity, explorable cells, the text format, and the usar generator."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from benchmark.api.protocol import MOVES
from benchmark.sim import kernels

FREE, OBSTACLE, UNKNOWN = 0, 1, -1

_TEXT = {FREE: ".", OBSTACLE: "#"}
_PARSE = {".": FREE, "#": OBSTACLE}


class MapError(ValueError):
    """A map that breaks a rule of the protocol."""


def free_components(grid: np.ndarray) -> np.ndarray:
    """Label the 8-connected components of free cells (0 for obstacles, 1.. for components)."""
    h, w = grid.shape
    flat = np.ascontiguousarray(grid, dtype=np.int8).ravel()
    return kernels.free_components(flat, h, w).reshape(h, w)


def check_map(grid: np.ndarray, starts: Iterable[tuple[int, int]] = ()) -> None:
    """Raise :class:`MapError` unless the map is valid under the protocol."""
    if grid.ndim != 2 or grid.size == 0:
        raise MapError(f"a map must be a non-empty 2-D grid, got shape {grid.shape}")
    if not np.isin(grid, (FREE, OBSTACLE)).all():
        raise MapError("a map holds only 0 (free) and 1 (obstacle)")
    h, w = grid.shape
    for r, c in starts:
        if not (0 <= r < h and 0 <= c < w):
            raise MapError(f"start cell {(r, c)} is outside the {h}x{w} map")
        if grid[r, c] != FREE:
            raise MapError(f"start cell {(r, c)} is an obstacle")
    n = int(free_components(grid).max())
    if n != 1:
        raise MapError(f"free cells must form one 8-connected component, found {n}")


def explorable_mask(grid: np.ndarray) -> np.ndarray:
    """Free cells, plus obstacle cells 8-adjacent to a free cell."""
    h, w = grid.shape
    free = np.pad(grid == FREE, 1)
    near_free = np.zeros((h, w), dtype=bool)
    for dr, dc in MOVES:
        near_free |= free[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]
    return near_free


def to_text(grid: np.ndarray) -> str:
    """The map as text, one line a row, ``.`` free and ``#`` obstacle."""
    return "".join("".join(_TEXT[int(v)] for v in row) + "\n" for row in grid)


def from_text(text: str) -> np.ndarray:
    """Parse :func:`to_text` output; raises :class:`MapError` naming the bad line."""
    rows = text.splitlines()
    while rows and not rows[-1]:
        rows.pop()  # trailing blank lines only; a blank line inside the map is an error
    if not rows:
        raise MapError("empty map file")
    width = len(rows[0])
    grid = np.empty((len(rows), width), dtype=np.int8)
    for i, line in enumerate(rows):
        if len(line) != width:
            raise MapError(f"line {i + 1} has {len(line)} cells, expected {width}")
        bad = set(line) - set(_PARSE)
        if bad:
            raise MapError(f"line {i + 1} holds {sorted(bad)}; only '.' and '#' are cells")
        grid[i] = [_PARSE[ch] for ch in line]
    return grid


def generate_cluttered(
    rng: np.random.Generator,
    shape: tuple[int, int],
    density_range: tuple[float, float],
    keep_free: Iterable[tuple[int, int]],
    max_tries: int = 1000,
    fill_enclaves: bool = False,
) -> tuple[np.ndarray, float, int]:
    """Uniformly random clutter at a density drawn from ``density_range``, valid by rejection.

    Obstacles are placed on ``round(density * cells)`` cells chosen uniformly among the cells not in
    ``keep_free``. Returns the map, the drawn density and the number of rejected draws.

    On large maps almost every draw holds some walled-in free cell, so rejection alone never
    ends; with ``fill_enclaves`` every free component apart from the one holding the
    ``keep_free`` cells becomes obstacle (the returned density is then the drawn one, before
    filling). ``usar-v1`` is made by rejection only.
    """
    h, w = shape
    protected = np.zeros(h * w, dtype=bool)
    cells = list(keep_free)
    for r, c in cells:
        protected[r * w + c] = True
    candidates = np.flatnonzero(~protected)
    for tries in range(max_tries):
        density = float(rng.uniform(*density_range))
        n_obstacles = round(density * h * w)
        flat = np.zeros(h * w, dtype=np.int8)
        flat[rng.choice(candidates, size=n_obstacles, replace=False)] = OBSTACLE
        grid = flat.reshape(h, w)
        if fill_enclaves:
            labels = free_components(grid)
            keep = {int(labels[r, c]) for r, c in cells}
            if len(keep) == 1:
                grid[(labels != keep.pop()) & (grid == FREE)] = OBSTACLE
        try:
            check_map(grid, cells)
        except MapError:
            continue
        return grid, density, tries
    raise MapError(f"no valid map in {max_tries} draws at densities {density_range}")
