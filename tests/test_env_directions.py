"""The ``directions`` action format's compiled sector search (``team_targets``) finds exactly the
targets of ``benchmark.api.sectors.sector_targets``, the reference it replaced for speed, on real
episodes and on maps made to hold ties and walled-off frontiers."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from benchmark.api.sectors import sector_targets
from benchmark.dataset import load_dataset
from benchmark.envs.directions import team_targets
from benchmark.envs.exploration import ExplorationEnv

DS = load_dataset("usar-v1")


def _reference(maps: np.ndarray, positions: np.ndarray) -> tuple[list, np.ndarray]:
    out = [sector_targets(m, (int(p[0]), int(p[1]))) for m, p in zip(maps, positions, strict=True)]
    return [t for t, _ in out], np.array([np.isfinite(d) for _, d in out], dtype=np.int8)


def test_team_targets_equal_sector_targets_on_real_episodes() -> None:
    env = ExplorationEnv(DS, action_format="directions")
    rng = np.random.default_rng(14)
    checked = opened = 0
    for seed in range(3):
        observations, _ = env.reset(seed=seed)
        while env.agents:
            maps = np.stack([observations[a]["local_map"] for a in env.possible_agents])
            positions = np.stack([observations[a]["position"] for a in env.possible_agents])
            targets, masks = team_targets(maps, positions)
            want_targets, want_masks = _reference(maps, positions)
            assert targets == want_targets
            np.testing.assert_array_equal(masks, want_masks)
            assert masks.dtype == np.int8
            checked += 1
            opened += int(masks.sum())
            actions = {a: _random_open(o["action_mask"], rng) for a, o in observations.items()}
            observations, *_ = env.step(actions)
    assert checked > 300 and opened > checked  # many steps, most with open sectors


def test_team_targets_break_ties_and_skip_walled_frontiers_as_the_reference() -> None:
    rng = np.random.default_rng(7)
    for _ in range(200):
        h, w = rng.integers(3, 12, size=2)
        local = rng.choice(np.array([-1, 0, 1], dtype=np.int8), size=(h, w), p=[0.4, 0.45, 0.15])
        r, c = int(rng.integers(h)), int(rng.integers(w))
        local[r, c] = 0
        maps, positions = local[None], np.array([[r, c]])
        targets, masks = team_targets(maps, positions)
        want_targets, want_masks = _reference(maps, positions)
        assert targets == want_targets, (local, r, c)
        np.testing.assert_array_equal(masks, want_masks)


def test_team_targets_with_no_frontier_masks_every_sector() -> None:
    explored = np.zeros((1, 6, 6), dtype=np.int8)
    targets, masks = team_targets(explored, np.array([[2, 3]]))
    assert targets == [[None] * 8]
    assert not masks.any()


def _random_open(mask: np.ndarray, rng: np.random.Generator) -> int:
    """A uniform choice among the open sectors (0, which stays, where none is)."""
    return int(rng.choice(np.flatnonzero(mask))) if mask.any() else 0


def test_perf_times_every_observation_and_action_format() -> None:
    from benchmark.perf.environment import format_rates

    rates = format_rates(quick=True)
    labels = [r.label for r in rates]
    for obs in ("dict", "image", "flat"):
        for act in ("moves", "directions"):
            assert f"ExplorationEnv.step, {obs} + {act}" in labels
    assert all(r.team_steps > 0 and r.seconds > 0 and r.episodes == 1 for r in rates)
    by_action = {r.label.split(" + ")[1]: r.team_steps for r in rates}
    assert by_action["moves"] == 300  # random moves never finish a map in 300 steps
