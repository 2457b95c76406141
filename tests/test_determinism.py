"""Identical conditions: the same episode replays byte for byte, and every method meets the same
failures at the same steps."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from benchmark.dataset import load_dataset
from benchmark.harness.submission import load_submission
from benchmark.sim import kernels
from benchmark.sim.episode import run_episode
from benchmark.sim.metrics import episode_metrics, metrics_dict
from benchmark.sim.schedule import EpisodeKey

ROOT = Path(__file__).resolve().parents[1]

# Trajectory digests of a few frozen episodes. A change here means the dynamics, the schedules or
# a baseline changed: that is a new protocol or baseline version, never a silent edit.
LOCKED = {
    ("nearest_frontier", EpisodeKey("test", 0, 0, 0, 0)): (
        "2abc0c0886186631ff5aca96f3b30451de3721a9a5076b75263dab35087dec84"
    ),
    ("nearest_frontier", EpisodeKey("test", 3, 1, 2, 1)): (
        "3555201943857132f6a23acfc63222c32d24e6021adee17ac034064e89ce7702"
    ),
    ("nearest_frontier", EpisodeKey("test", 9, 2, 3, 2)): (
        "aaecc1519736cf761c4e3aa2fe54054e6b254a43018126a72eec09349655302d"
    ),
    ("random_walk", EpisodeKey("test", 5, 3, 1, 0)): (
        "fc8e57c60d3f6d3ee98996bbb3286d2d85f7fe6aff49bcb2b06f60eec1d7459e"
    ),
}


@pytest.fixture(scope="module")
def usar():
    return load_dataset("usar-v1")


def factory(name: str):
    return load_submission(ROOT / "baselines" / name).factory


@pytest.mark.parametrize(("name", "key"), list(LOCKED))
def test_locked_trajectory_digests(usar, name: str, key: EpisodeKey) -> None:
    result = run_episode(factory(name), usar.episode(key))
    assert result.error is None
    assert result.trajectory.digest() == LOCKED[name, key]


@pytest.mark.parametrize("name", ["nearest_frontier", "random_walk"])
def test_the_same_episode_twice_is_byte_identical(usar, name: str) -> None:
    key = EpisodeKey("test", 2, 1, 1, 1)
    first = run_episode(factory(name), usar.episode(key))
    second = run_episode(factory(name), usar.episode(key))
    assert first.trajectory.digest() == second.trajectory.digest()
    m1, m2 = (metrics_dict(episode_metrics(r.trajectory, usar.rules)) for r in (first, second))
    assert m1 == m2
    # And a different replicate is a different episode, so the digest could have differed.
    other = run_episode(factory(name), usar.episode(dataclasses.replace(key, replicate=2)))
    assert other.trajectory.digest() != first.trajectory.digest()


def record_draws(monkeypatch: pytest.MonkeyPatch) -> tuple[dict, dict]:
    """Capture what each robot's scan records and each pair's exchange outcome, per step.

    The scan is replayed on blank maps, so the record is exactly the cells the robot observed in
    that step (line of sight minus scan failures), whatever it knew before.
    """
    scans: dict[tuple[int, int], tuple[tuple[int, int], np.ndarray]] = {}
    exchanges: dict[tuple[int, int], tuple[bool, bool]] = {}
    real_scan, real_exchange = kernels.scan, kernels.exchange
    step = {"t": 0}

    def scan(truth, h, w, sight, off_r, off_c, pos, maps, scan_fail, known, explorable):
        blank = np.full_like(maps, -1)
        real_scan(truth, h, w, sight, off_r, off_c, pos, blank, scan_fail, known.copy(), explorable)
        for i in range(len(pos)):
            scans[step["t"], i] = ((int(pos[i, 0]), int(pos[i, 1])), blank[i] != -1)
        return real_scan(truth, h, w, sight, off_r, off_c, pos, maps, scan_fail, known, explorable)

    def exchange(truth, w, rc, pos, maps, pairs, radio, t, down, fail, seen_pos, seen_at):
        up = [radio[i] < t for i in range(len(pos))]
        result = real_exchange(
            truth, w, rc, pos, maps, pairs, radio, t, down, fail, seen_pos, seen_at
        )
        in_range, _, failed = result
        for p, (i, j) in enumerate(pairs):
            if (in_range >> p) & 1 and up[i] and up[j]:
                exchanges[t, p] = (True, bool((failed >> p) & 1))
        step["t"] = t + 1
        return result

    monkeypatch.setattr(kernels, "scan", scan)
    monkeypatch.setattr(kernels, "exchange", exchange)
    return scans, exchanges


def test_different_policies_meet_the_same_failures(usar, monkeypatch: pytest.MonkeyPatch) -> None:
    key = EpisodeKey("test", 4, 1, 0, 0)  # comm-80: scan, action and exchange failures all on
    runs = []
    for name in ("nearest_frontier", "random_walk"):
        scans, exchanges = record_draws(monkeypatch)
        run_episode(factory(name), usar.episode(key))
        runs.append((dict(scans), dict(exchanges)))
    (scan_a, ex_a), (scan_b, ex_b) = runs
    same_cell = [k for k in scan_a.keys() & scan_b.keys() if scan_a[k][0] == scan_b[k][0]]
    later = [k for k in same_cell if k[0] > 0]
    assert len(same_cell) >= 3 and later, "the two methods must share some (step, robot, cell)"
    for k in same_cell:
        assert np.array_equal(scan_a[k][1], scan_b[k][1]), f"scan mask differs at {k}"
    # The masks are not trivially equal: at some shared step the failure drops a visible cell.
    sight = usar.episode(key).sight
    assert sight is not None
    assert any(
        scan_a[k][1].sum() < sight[scan_a[k][0][0] * 20 + scan_a[k][0][1]].sum() for k in same_cell
    )
    shared = ex_a.keys() & ex_b.keys()
    assert len(shared) >= 3
    assert all(ex_a[k] == ex_b[k] for k in shared)
    assert any(ex_a[k][1] for k in shared) and not all(ex_a[k][1] for k in shared)


def test_a_drifted_schedule_is_refused_before_the_episode(usar) -> None:
    from benchmark.sim.episode import ScheduleDriftError

    spec = usar.episode(EpisodeKey("test", 1, 2, 0, 0))
    drifted = dataclasses.replace(spec, schedule_digest="0" * 64)
    with pytest.raises(ScheduleDriftError, match="test/001/comm-50/top-left/0"):
        run_episode(factory("random_walk"), drifted)
    assert run_episode(factory("random_walk"), spec).error is None
