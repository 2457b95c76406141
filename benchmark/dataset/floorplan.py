"""Procedural indoor floor plans: rooms and corridors by recursive splitting, then doors.

A layout is drawn in two passes, every random number from the generator passed in:

1. **Walls.** The whole map is one region. A region whose longer side is at least
   ``corridor_min`` is cut across that side by a corridor (``corridor_width`` free cells between
   two one-cell walls); a smaller region whose longer side exceeds ``max_room`` is cut by one
   wall, and one whose longer side is at least ``2 * min_room + 1`` is cut with probability
   ``split_p``; the rest are rooms. Cut positions are uniform over those that leave every part at
   least ``min_room`` cells wide. The map edge needs no wall: outside the map is obstacle.
2. **Doors.** Two spaces are adjacent where one wall cell has a cell of each on its two opposite
   sides. Corridors that meet are joined over the whole width of the meeting. Every room next to
   a corridor gets a door onto it; then the remaining adjacencies are taken in a random order and
   each gets a door if it joins two parts not yet connected (a random spanning tree), or else with
   probability ``extra_doors`` (loops). A door is ``door_width`` wall cells in a row, at a
   uniformly chosen place along the shared wall.

The free cells are then connected by construction; :func:`benchmark.sim.maps.check_map` still checks
every plan, and a plan that fails it (start cells walled, for instance) is drawn again.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from benchmark.sim.maps import FREE, OBSTACLE, MapError, check_map


@dataclass(frozen=True, slots=True)
class Layout:
    """The parameters of :func:`generate_floorplan`; see the module docstring."""

    min_room: int = 4
    """Smallest side of a room (and of any part a cut leaves), in free cells."""
    max_room: int = 10
    """A region whose longer side exceeds this is always cut."""
    split_p: float = 0.5
    """Probability that a region between ``2 * min_room + 1`` and ``max_room`` cells is cut."""
    corridor_min: int = 30
    """Regions whose longer side is at least this are cut by a corridor instead of a wall."""
    corridor_width: int = 2
    """Free cells across a corridor."""
    door_width: int = 2
    """Wall cells a door opens (fewer where the shared wall is shorter)."""
    extra_doors: float = 0.15
    """Probability of a door between two spaces already connected another way."""

    def __post_init__(self) -> None:
        if self.min_room < 2:
            raise ValueError("min_room must be at least 2 (the start cells need two free rows)")
        if self.max_room < 2 * self.min_room + 1:
            raise ValueError("max_room must be at least 2 * min_room + 1, or no cut fits")
        if self.corridor_min < 2 * self.min_room + self.corridor_width + 2:
            raise ValueError("corridor_min leaves no room for a corridor and two parts")
        if self.corridor_width < 1 or self.door_width < 1:
            raise ValueError("corridor_width and door_width must be at least 1")
        if not (0.0 <= self.split_p <= 1.0 and 0.0 <= self.extra_doors <= 1.0):
            raise ValueError("split_p and extra_doors are probabilities")


@dataclass(frozen=True, slots=True)
class _Space:
    r0: int
    c0: int
    r1: int
    c1: int
    """Free cells rows r0..r1-1, columns c0..c1-1."""
    corridor: bool


def _cut(rng: np.random.Generator, low: int, high: int) -> int:
    return int(rng.integers(low, high + 1))


def _walls(
    rng: np.random.Generator, grid: np.ndarray, layout: Layout, region: _Space, out: list[_Space]
) -> None:
    """Cut ``region`` recursively (walls into ``grid``), appending every final space to ``out``."""
    r0, c0, r1, c1 = region.r0, region.c0, region.r1, region.c1
    height, width = r1 - r0, c1 - c0
    rows = height > width or (height == width and bool(rng.integers(2)))
    long_side = max(height, width)
    start, end = (r0, r1) if rows else (c0, c1)
    m, cw = layout.min_room, layout.corridor_width

    def parts(a: tuple[int, int], b: tuple[int, int]) -> tuple[_Space, _Space]:
        if rows:
            return _Space(a[0], c0, a[1], c1, False), _Space(b[0], c0, b[1], c1, False)
        return _Space(r0, a[0], r1, a[1], False), _Space(r0, b[0], r1, b[1], False)

    if long_side >= layout.corridor_min:
        p = _cut(rng, start + m + 1, end - m - 1 - cw)  # first corridor cell
        wall_a, wall_b = p - 1, p + cw
        if rows:
            grid[[wall_a, wall_b], c0:c1] = OBSTACLE
            out.append(_Space(p, c0, p + cw, c1, True))
        else:
            grid[r0:r1, [wall_a, wall_b]] = OBSTACLE
            out.append(_Space(r0, p, r1, p + cw, True))
        first, second = parts((start, wall_a), (wall_b + 1, end))
    elif long_side > layout.max_room or (long_side >= 2 * m + 1 and rng.random() < layout.split_p):
        wall = _cut(rng, start + m, end - m - 1)
        if rows:
            grid[wall, c0:c1] = OBSTACLE
        else:
            grid[r0:r1, wall] = OBSTACLE
        first, second = parts((start, wall), (wall + 1, end))
    else:
        out.append(region)
        return
    _walls(rng, grid, layout, first, out)
    _walls(rng, grid, layout, second, out)


def _adjacencies(grid: np.ndarray, labels: np.ndarray) -> dict[tuple[int, int], list[tuple]]:
    """(space a, space b), a < b -> the wall cells between them, each as (axis, row, col)."""
    h, w = grid.shape
    found: dict[tuple[int, int], list[tuple]] = {}
    walls = np.argwhere(grid == OBSTACLE)
    for r, c in walls:
        for axis, (dr, dc) in enumerate(((1, 0), (0, 1))):
            ra, ca, rb, cb = r - dr, c - dc, r + dr, c + dc
            if min(ra, ca) < 0 or rb >= h or cb >= w:
                continue
            a, b = int(labels[ra, ca]), int(labels[rb, cb])
            if a >= 0 and b >= 0 and a != b:
                found.setdefault((min(a, b), max(a, b)), []).append((axis, int(r), int(c)))
    return found


def _door(rng: np.random.Generator, grid: np.ndarray, cells: list[tuple], width: int) -> None:
    """Open ``width`` cells in a row of one wall, at a uniform place among ``cells``."""
    axis, r, c = cells[int(rng.integers(len(cells)))]
    # The wall runs across the axis the door passes along: a door through a wall between rows
    # (axis 0) extends along the columns.
    dr, dc = (0, 1) if axis == 0 else (1, 0)
    present = set(cells)
    opened = [(r, c)]
    k = 1
    while len(opened) < width and (axis, r + k * dr, c + k * dc) in present:
        opened.append((r + k * dr, c + k * dc))
        k += 1
    k = 1
    while len(opened) < width and (axis, r - k * dr, c - k * dc) in present:
        opened.append((r - k * dr, c - k * dc))
        k += 1
    for cell in opened:
        grid[cell] = FREE


def _find(parent: list[int], i: int) -> int:
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


def _doors(
    rng: np.random.Generator, grid: np.ndarray, spaces: list[_Space], layout: Layout
) -> None:
    labels = np.full(grid.shape, -1, dtype=np.int64)
    for i, s in enumerate(spaces):
        labels[s.r0 : s.r1, s.c0 : s.c1] = i
    adjacent = _adjacencies(grid, labels)
    parent = list(range(len(spaces)))

    def join(a: int, b: int) -> bool:
        ra, rb = _find(parent, a), _find(parent, b)
        parent[ra] = rb
        return ra != rb

    pairs = sorted(adjacent)
    rest = []
    for a, b in pairs:
        ca, cb = spaces[a].corridor, spaces[b].corridor
        if ca and cb:
            for _, r, c in adjacent[a, b]:
                grid[r, c] = FREE
            join(a, b)
        elif ca or cb:
            _door(rng, grid, adjacent[a, b], layout.door_width)
            join(a, b)
        else:
            rest.append((a, b))
    for i in rng.permutation(len(rest)):
        a, b = rest[int(i)]
        if join(a, b) or rng.random() < layout.extra_doors:
            _door(rng, grid, adjacent[a, b], layout.door_width)


def generate_floorplan(
    rng: np.random.Generator,
    shape: tuple[int, int],
    layout: Layout,
    keep_free: Iterable[tuple[int, int]] = (),
    max_tries: int = 100,
) -> tuple[np.ndarray, int]:
    """A valid floor plan of ``shape`` whose ``keep_free`` cells are free, and the number of
    plans rejected before it (see the module docstring)."""
    cells = list(keep_free)
    for tries in range(max_tries):
        grid = np.zeros(shape, dtype=np.int8)
        spaces: list[_Space] = []
        _walls(rng, grid, layout, _Space(0, 0, shape[0], shape[1], False), spaces)
        _doors(rng, grid, spaces, layout)
        try:
            check_map(grid, cells)
        except MapError:
            continue
        return grid, tries
    raise MapError(f"no valid {shape[0]}x{shape[1]} floor plan in {max_tries} draws")
