"""Every bundled baseline, found by folder: a valid submission that plays valid episodes."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from benchmark.api.protocol import Rules
from benchmark.dataset import load_dataset
from benchmark.harness.submission import MANIFEST_NAME, load_submission
from benchmark.sim.episode import run_episode
from benchmark.sim.metrics import episode_metrics

BASELINES = sorted(
    p.parent for p in (Path(__file__).resolve().parents[1] / "baselines").glob(f"*/{MANIFEST_NAME}")
)


@pytest.fixture(scope="module")
def usar():
    return load_dataset("usar-v1")


def test_the_registry_finds_the_bundled_baselines() -> None:
    assert {"nearest_frontier", "random_walk"} <= {p.name for p in BASELINES}


@pytest.mark.parametrize("folder", BASELINES, ids=[p.name for p in BASELINES])
def test_baseline_is_a_valid_submission_with_a_readme(folder: Path) -> None:
    sub = load_submission(folder)
    assert sub.manifest.name == folder.name
    assert (folder / "README.md").read_text().strip()


@pytest.mark.parametrize("folder", BASELINES, ids=[p.name for p in BASELINES])
def test_baseline_plays_short_episodes_validly_and_reproducibly(usar, folder: Path) -> None:
    factory = load_submission(folder).factory
    keys = usar.episode_keys("test")[::97]
    for key in keys:
        # Shortened to 40 steps: a shorter schedule, so not the frozen digest.
        spec = dataclasses.replace(usar.episode(key), rules=Rules(t_max=40), schedule_digest=None)
        first, second = run_episode(factory, spec), run_episode(factory, spec)
        assert first.error is None, first.error
        assert first.trajectory.digest() == second.trajectory.digest()


def test_nearest_frontier_completes_every_test_episode_with_full_communication(usar) -> None:
    factory = load_submission(
        BASELINES[[p.name for p in BASELINES].index("nearest_frontier")]
    ).factory
    keys = [k for k in usar.episode_keys("test") if usar.conditions[k.condition].p_comm == 0.0]
    assert len(keys) == 120
    steps = []
    for key in keys:
        metrics = episode_metrics(run_episode(factory, usar.episode(key)).trajectory, usar.rules)
        assert metrics.completed, key
        steps.append(metrics.steps)
    assert max(steps) < usar.rules.t_max
