"""DME-DRL's action space: directions, their sectors and the frontier target each selects, the
compiled search checked against the definition (path distances, frontier mask, ties to the
smaller (row, col)) on maps made to hold ties, walls and unreachable frontiers."""

from __future__ import annotations

import numpy as np

from benchmark.api.planning import frontier_mask, path_distances
from benchmark.api.protocol import MOVES
from benchmark.dme_drl.sectors import N_DIRECTIONS, sector_of, sector_targets


def test_each_move_direction_lies_in_its_own_sector() -> None:
    dr = np.array([m[0] for m in MOVES[1:]])
    dc = np.array([m[1] for m in MOVES[1:]])
    assert sector_of(dr, dc).tolist() == list(range(N_DIRECTIONS))
    # Far along each compass bearing too, and just either side of a sector's edges.
    assert sector_of(np.array([-10, -10, -10]), np.array([0, 4, -4])).tolist() == [0, 0, 0]
    assert sector_of(np.array([-10, -10]), np.array([5, -5])).tolist() == [1, 7]


def test_sectors_are_symmetric_wedges() -> None:
    r = np.arange(-40, 41)
    dr, dc = np.meshgrid(r, r, indexing="ij")
    keep = (dr != 0) | (dc != 0)
    counts = np.bincount(sector_of(dr[keep], dc[keep]), minlength=N_DIRECTIONS)
    # The square's symmetries map cardinal wedges onto each other, and diagonal ones.
    assert len(set(counts[0::2].tolist())) == 1
    assert len(set(counts[1::2].tolist())) == 1
    # Within a disc the eight wedges are nearly equal: none is missing or doubled.
    disc = keep & (dr**2 + dc**2 <= 40**2)
    in_disc = np.bincount(sector_of(dr[disc], dc[disc]), minlength=N_DIRECTIONS)
    assert in_disc.max() / in_disc.min() < 1.01


def _open_room(h: int = 11, w: int = 11) -> np.ndarray:
    m = np.full((h, w), -1, dtype=np.int8)
    m[3:8, 3:8] = 0  # a known free square in the middle, unknown around it
    return m


def test_each_target_is_the_nearest_reachable_frontier_of_its_sector() -> None:
    local = _open_room()
    local[5, 7] = 1  # an obstacle east of the robot's row
    position = (5, 5)
    targets, distances = sector_targets(local, position)
    frontier = frontier_mask(local)
    d = path_distances(local, position)
    for k, target in enumerate(targets):
        if target is None:
            assert np.isinf(distances[k])
            continue
        assert frontier[target]
        assert distances[k] == d[target]
        rows, cols = np.nonzero(frontier & np.isfinite(d))
        mine = sector_of(rows - position[0], cols - position[1]) == k
        best = min(zip(d[rows[mine], cols[mine]], rows[mine], cols[mine], strict=True))
        assert (best[1], best[2]) == target


def _definition(local: np.ndarray, position: tuple[int, int]) -> tuple[list, list]:
    """Each sector's nearest reachable frontier cell but the robot's own, from the planning
    helpers, as the module docstring defines it."""
    frontier = frontier_mask(local)
    frontier[position] = False
    d = path_distances(local, position)
    rows, cols = np.nonzero(frontier & np.isfinite(d))
    sectors = sector_of(rows - position[0], cols - position[1])
    targets: list = [None] * N_DIRECTIONS
    distances = [np.inf] * N_DIRECTIONS
    for k in range(N_DIRECTIONS):
        mine = sectors == k
        if mine.any():
            best = min(zip(d[rows[mine], cols[mine]], rows[mine], cols[mine], strict=True))
            targets[k], distances[k] = (int(best[1]), int(best[2])), best[0]
    return targets, distances


def test_the_compiled_search_finds_the_definitions_targets_on_random_maps() -> None:
    rng = np.random.default_rng(11)
    opened = 0
    for _ in range(300):
        h, w = (int(x) for x in rng.integers(2, 30, size=2))
        local = rng.choice(np.array([-1, 0, 1], dtype=np.int8), size=(h, w), p=[0.35, 0.5, 0.15])
        position = (int(rng.integers(h)), int(rng.integers(w)))
        local[position] = 0
        targets, distances = sector_targets(local, position)
        want_targets, want_distances = _definition(local, position)
        assert targets == want_targets
        assert distances.tolist() == want_distances  # the same floats, inf where masked
        opened += sum(t is not None for t in targets)
    assert opened > 600  # most maps open several sectors


def test_a_robot_on_a_frontier_cell_is_not_its_own_target() -> None:
    local = _open_room()
    targets, _ = sector_targets(local, (3, 3))  # a corner of the known square: a frontier cell
    assert (3, 3) not in targets and targets == _definition(local, (3, 3))[0]


def test_a_direction_without_a_reachable_frontier_is_masked() -> None:
    local = np.zeros((9, 9), dtype=np.int8)
    local[0, :] = -1  # the only unknown cells lie to the north
    targets, distances = sector_targets(local, (8, 4))
    allowed = np.isfinite(distances)
    assert allowed[0] and not allowed[3] and not allowed[4] and not allowed[5]
    assert targets[4] is None
    # A frontier walled off by known obstacles is no target either.
    local[1, :] = 1
    _, distances = sector_targets(local, (8, 4))
    assert not np.isfinite(distances).any()
