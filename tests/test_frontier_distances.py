"""The planning helpers for many-robot frontier policies against the one-robot helpers they batch.

``frontier_distances`` runs its own search (two FIFO queues, a stop once every frontier cell is
settled), so it is checked against ``frontier_cells`` and ``path_distances`` on the maps robots
hold in real episodes, from every kind of source cell.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from recorded import observations

from benchmark.api.planning import (
    frontier_cells,
    frontier_distances,
    information_gain,
    information_gain_at,
    path_distances,
)
from benchmark.api.policy import Observation
from benchmark.dataset import load_dataset
from benchmark.harness.submission import load_submission

NEAREST = Path(__file__).resolve().parents[1] / "baselines" / "nearest_frontier"


def observed_maps(dataset: str, index: int, every: int) -> list[Observation]:
    """Every ``every``-th observation of a Nearest Frontier episode of the test split."""
    ds = load_dataset(dataset)
    spec = ds.episode(ds.episode_keys("test")[index])
    return observations(load_submission(NEAREST).factory, spec)[::every]


@pytest.fixture(scope="module")
def real_observations() -> list[Observation]:
    return observed_maps("usar-v1", 37, 7) + observed_maps("floorplan-v1", 301, 23)


def sources(obs: Observation) -> list[tuple[int, int]]:
    """The robot, its teammates where known, and a cell of each kind the map holds."""
    out = [obs.position] + [p for p in obs.teammate_positions if p is not None]
    for value in (-1, 1, 0):
        cells = np.argwhere(obs.local_map == value)
        if len(cells):
            out.append((int(cells[len(cells) // 2][0]), int(cells[len(cells) // 2][1])))
    return out


def test_frontier_distances_are_path_distances_at_the_frontier_cells(real_observations) -> None:
    assert len(real_observations) > 50
    reached = 0
    for obs in real_observations:
        local = obs.local_map
        rows, cols, costs = frontier_distances(local, sources(obs))
        assert list(zip(rows.tolist(), cols.tolist(), strict=True)) == frontier_cells(local)
        for source, got in zip(sources(obs), costs, strict=True):
            want = path_distances(local, source)[rows, cols]
            assert np.array_equal(got, want), (obs.step, source)
            reached += int(np.isfinite(got).sum())
    assert reached > 1000  # real paths were compared, not only unreachable cells


def test_frontier_distances_on_random_maps_and_edge_cases() -> None:
    rng = np.random.default_rng(17)
    for _ in range(200):
        h, w = (int(v) for v in rng.integers(1, 25, size=2))
        local = rng.choice(
            np.array([-1, 0, 1], dtype=np.int8), size=(h, w), p=rng.dirichlet([1] * 3)
        )
        cells = [
            (int(r), int(c))
            for r, c in zip(rng.integers(0, h, 3), rng.integers(0, w, 3), strict=True)
        ]
        rows, cols, costs = frontier_distances(local, cells)
        assert list(zip(rows.tolist(), cols.tolist(), strict=True)) == frontier_cells(local)
        for source, got in zip(cells, costs, strict=True):
            assert np.array_equal(got, path_distances(local, source)[rows, cols])
    rows, cols, costs = frontier_distances(np.zeros((3, 4), dtype=np.int8), [(0, 0)])
    assert rows.size == cols.size == 0 and costs.shape == (1, 0)
    assert frontier_distances(np.full((2, 2), -1, dtype=np.int8), [])[2].shape == (0, 0)


def test_information_gain_at_is_information_gain(real_observations) -> None:
    for obs in real_observations[::3]:
        rows, cols, _ = frontier_distances(obs.local_map, [obs.position])
        cells = list(zip(rows.tolist(), cols.tolist(), strict=True))
        want = information_gain(obs.local_map, cells, 4)
        assert np.array_equal(information_gain_at(obs.local_map, rows, cols, 4), want)
        assert np.array_equal(
            information_gain_at(obs.local_map, rows, cols, 2),
            information_gain(obs.local_map, cells, 2),
        )
