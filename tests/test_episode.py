"""Running an episode, with and without the recording of maps for pictures."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from benchmark.dataset import load_dataset
from benchmark.harness.submission import load_submission
from benchmark.sim.episode import run_episode
from benchmark.sim.maps import UNKNOWN, explorable_mask
from benchmark.sim.schedule import EpisodeKey

ROOT = Path(__file__).resolve().parents[1]


def test_recorded_maps_agree_with_the_trajectory_and_change_nothing() -> None:
    ds = load_dataset("usar-v1")
    spec = ds.episode(EpisodeKey("test", 6, 2, 1, 0))
    factory = load_submission(ROOT / "baselines" / "nearest_frontier").factory
    plain = run_episode(factory, spec)
    recorded = run_episode(factory, spec, record_maps=True)
    assert plain.final_maps is None and plain.known_frames is None
    assert recorded.trajectory.digest() == plain.trajectory.digest()
    frames, maps = recorded.known_frames, recorded.final_maps
    assert frames is not None and maps is not None
    explorable = explorable_mask(spec.grid)
    # The team's known area after each step is exactly what the trajectory counted...
    counts = (frames & explorable).sum(axis=(1, 2))
    assert np.array_equal(counts, recorded.trajectory.known)
    # ...it only grows, and at the end it is the union of the robots' own maps.
    assert (frames[1:] >= frames[:-1]).all()
    assert np.array_equal(frames[-1], (maps != UNKNOWN).any(axis=0))
    # Known cells of every robot's map hold the ground truth.
    for own in maps:
        assert np.array_equal(own[own != UNKNOWN], spec.grid[own != UNKNOWN])
