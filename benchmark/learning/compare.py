"""Does a trained policy beat its controls? The paired comparison every learned method's
``mre-bench train-compare`` makes, on frozen training episodes.

A method gives its trained policy and its controls (:data:`CONTROLS`: the same architecture
with untrained weights drawn from a seed, and a uniform random choice among the allowed
directions from the robot's own generator). Each plays the same training-split episodes (frozen
maps and failure schedules); the differences in steps and distance are paired per episode, with
95% stratified bootstrap intervals, each drawn from the generator of the episodes it resamples
(``benchmark.scoring.draws``), as ``score`` draws.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from benchmark.api.policy import PolicyFactory
from benchmark.dataset import Dataset
from benchmark.harness.run_plan import line_key
from benchmark.scoring.draws import episodes_rng
from benchmark.scoring.stats import Estimate, Paired, mean_ci, paired
from benchmark.sim.episode import run_episode
from benchmark.sim.metrics import episode_metrics

CONTROLS = ("random weights", "random direction")
"""The controls' names, in the order a report lists them."""


@dataclass(frozen=True)
class Comparison:
    control: str
    steps: Estimate
    """The control's mean steps."""
    distance: Estimate
    steps_vs: Paired
    """Trained minus control steps, paired per episode: below zero, the trained policy is
    faster."""
    distance_vs: Paired


@dataclass(frozen=True)
class Report:
    maps: int
    episodes: int
    trained_steps: Estimate
    trained_distance: Estimate
    comparisons: list[Comparison]

    @property
    def learned(self) -> bool:
        """The trained policy needs fewer steps than every control, beyond the 95% interval."""
        return all(c.steps_vs.difference.high < 0 for c in self.comparisons)


def compare_factories(ds: Dataset, trained: PolicyFactory, controls: dict[str, PolicyFactory],
                      maps: int = 20,
                      progress: Callable[[int, int], None] | None = None) -> Report:  # fmt: skip
    """Play ``maps`` training maps of ``ds``, spread over the split, with every condition, start
    and the first frozen replicate, by the trained policy and each control, and compare."""
    n_train = ds.split_size("train")
    chosen = sorted({round(i * n_train / maps) for i in range(maps)})
    keys = [k for k in ds.episode_keys("train") if k.map_index in chosen and k.replicate == 0]
    factories = {"trained": trained, **controls}
    steps: dict[str, list[float]] = {name: [] for name in factories}
    distance: dict[str, list[float]] = {name: [] for name in factories}
    total = len(keys) * len(factories)
    for i, key in enumerate(keys):
        for j, (name, factory) in enumerate(factories.items()):
            result = run_episode(factory, ds.episode(key))
            if result.error is not None:
                raise RuntimeError(f"{name} on {key}: {result.error}")
            m = episode_metrics(result.trajectory, ds.rules)
            steps[name].append(m.steps)
            distance[name].append(m.distance)
            if progress is not None:
                progress(i * len(factories) + j + 1, total)
    # (maps, episodes per map), as the benchmark's scores: a map's episodes are not independent.
    by_map = {name: np.array(v, dtype=np.float64).reshape(len(chosen), -1)
              for name, v in steps.items()}  # fmt: skip
    dist = {name: np.array(v, dtype=np.float64).reshape(len(chosen), -1)
            for name, v in distance.items()}  # fmt: skip
    episodes = [line_key(ds, k) for k in keys]

    def rng() -> np.random.Generator:
        return episodes_rng(ds.id, ds.manifest_sha256(), episodes)

    comparisons = [
        Comparison(
            control,
            mean_ci(by_map[control], rng()),
            mean_ci(dist[control], rng()),
            paired(by_map["trained"], by_map[control], rng(), higher_is_better=False),
            paired(dist["trained"], dist[control], rng(), higher_is_better=False),
        )
        for control in controls
    ]
    return Report(len(chosen), len(keys), mean_ci(by_map["trained"], rng()),
                  mean_ci(dist["trained"], rng()), comparisons)  # fmt: skip
