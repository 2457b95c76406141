"""Planning helpers a policy may use: they read the robot's own map only."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.api.geometry import line_cells
from benchmark.api.planning import (
    frontier_cells,
    information_gain,
    nearest_frontier,
    path_distances,
)

U, F, X = -1, 0, 1  # unknown, free, obstacle


def brute_gain(local: np.ndarray, cell: tuple[int, int], radius: int = 4) -> int:
    h, w = local.shape
    gain = 0
    for r in range(h):
        for c in range(w):
            if local[r, c] != U or max(abs(r - cell[0]), abs(c - cell[1])) > radius:
                continue
            between = line_cells(cell, (r, c))[1:-1]
            gain += all(local[p] != X for p in between)
    return gain


def test_information_gain_matches_a_brute_force_line_of_sight_count() -> None:
    rng = np.random.default_rng(11)
    local = rng.choice([U, F, X], size=(14, 17), p=[0.5, 0.35, 0.15]).astype(np.int8)
    cells = [(r, c) for r in range(14) for c in range(17) if local[r, c] == F]
    gains = information_gain(local, cells)
    assert gains.tolist() == [brute_gain(local, cell) for cell in cells]
    assert gains.max() > 0


def test_a_known_obstacle_hides_what_is_behind_it() -> None:
    local = np.full((1, 9), U, dtype=np.int8)
    local[0, 0] = F
    assert information_gain(local, [(0, 0)]).tolist() == [4]  # cells 1..4, range 4
    local[0, 2] = X
    assert information_gain(local, [(0, 0)]).tolist() == [1]  # only cell 1 before the wall


def test_frontiers_and_path_distances_on_a_hand_made_map() -> None:
    local = np.array(
        [
            [F, F, F, U],
            [F, X, F, U],
            [F, F, F, F],
        ],
        dtype=np.int8,
    )
    assert frontier_cells(local) == [(0, 2), (1, 2), (2, 2), (2, 3)]
    d = path_distances(local, (2, 0))
    # Costs are integers of 1e-6 moves: sqrt 2 is 1.414214.
    assert d[2, 2] == 2 and d[0, 2] == pytest.approx(2 + np.sqrt(2), abs=1e-6)
    assert np.isinf(d[1, 1]) and np.isinf(d[0, 3])
    # Nearest by path: (2, 2) at 2 beats (1, 2) at 1 + sqrt 2.
    assert nearest_frontier(local, (2, 0)) == (2, 2)
