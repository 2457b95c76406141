"""The learned baseline's speed: DME-DRL's team-steps per second on floorplan-v1's test maps,
its weights loaded and run in this process (``mre-bench perf`` prints it; ``docs/speed.md``).
"""

from __future__ import annotations

from pathlib import Path

from benchmark.perf.simulator import Rate, measure

DATASET = "floorplan-v1"
EVERY = 30
"""Every 30th test episode (20 of 600, spread over maps, conditions and starts): about 7,500
team-steps a pass, seconds on a 2-core machine."""


def dme_drl_rate(folder: Path, quick: bool = False) -> Rate:
    """DME-DRL from ``folder`` on every ``EVERY``-th test episode of floorplan-v1 (a quarter of
    them with ``quick``, timed once), the median of 3 passes."""
    from benchmark.dataset import load_dataset
    from benchmark.harness.submission import load_submission

    ds = load_dataset(DATASET)
    factory = load_submission(folder).factory
    every = 4 * EVERY if quick else EVERY
    specs = [ds.episode(k) for k in ds.episode_keys("test")[::every]]
    label = f"DME-DRL, {DATASET} test (every {every}th)"
    return measure(label, factory, specs, repeats=1 if quick else 3)
