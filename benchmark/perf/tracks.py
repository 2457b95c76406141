"""Speed per track: Nearest Frontier's team-steps per second on each frozen dataset's test
episodes (by map size, since one track may hold several), and the wall time of a baseline's
full test protocol played in one process.

``mre-bench dataset speed`` prints both; ``docs/datasets.md`` lists the figures measured.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from benchmark.api.policy import PolicyFactory
from benchmark.dataset import Dataset
from benchmark.perf.simulator import Rate, measure
from benchmark.sim.episode import EpisodeSpec, run_episode


def specs_by_shape(ds: Dataset) -> dict[tuple[int, int], list[EpisodeSpec]]:
    """The test episodes of ``ds``, grouped by the shape of their map, smallest first."""
    groups: dict[tuple[int, int], list[EpisodeSpec]] = {}
    for key in ds.episode_keys("test"):
        groups.setdefault(ds.map_shape("test", key.map_index), []).append(ds.episode(key))
    return dict(sorted(groups.items(), key=lambda kv: kv[0][0] * kv[0][1]))


def track_rates(
    ds: Dataset, factory: PolicyFactory, label: str, repeats: int = 3, every: int = 1
) -> list[Rate]:
    """One :class:`Rate` per map shape of the track: every ``every``-th test episode of that
    shape, the median of ``repeats`` passes."""
    return [
        measure(f"{label}, {ds.id} {h}x{w}", factory, specs[::every], repeats)
        for (h, w), specs in specs_by_shape(ds).items()
    ]


@dataclass(frozen=True)
class ProtocolTime:
    submission: str
    dataset: str
    episodes: int
    team_steps: int
    seconds: float
    """Wall time of one pass over every test episode, in this process, metrics not included."""


def protocol_time(submission: Path, ds: Dataset) -> ProtocolTime:
    """Play every test episode of ``ds`` once with ``submission`` and time the pass."""
    from benchmark.harness.submission import MANIFEST_NAME, load_submission

    sub = load_submission(submission)
    sub.manifest.check_dataset(ds.id, submission / MANIFEST_NAME)  # no weights there: skipped
    keys = ds.episode_keys("test")
    start = time.perf_counter()
    steps = sum(run_episode(sub.factory, ds.episode(k)).trajectory.steps for k in keys)
    return ProtocolTime(sub.manifest.name, ds.id, len(keys), steps, time.perf_counter() - start)
