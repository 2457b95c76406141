"""Does the trained actor beat its controls? Paired comparison on frozen training episodes.

Three policies share DME-DRL's controller and differ only in how a direction is chosen: the
trained actors, the same architecture with untrained weights (drawn from a seed), and a uniform
random choice among the allowed directions (from the robot's own generator). Each plays the same
training-split episodes (frozen maps and failure schedules); the differences in steps and
distance are paired per episode, with 95% stratified bootstrap intervals.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from benchmark.api.policy import PolicyFactory
from benchmark.dataset import Dataset, load_dataset
from benchmark.dme_drl.acting import actor_factory, random_direction_factory
from benchmark.dme_drl.controller import n_extras
from benchmark.dme_drl.model import Actor, initialise
from benchmark.dme_drl.weights import load_weights
from benchmark.scoring.stats import Estimate, Paired, mean_ci, paired
from benchmark.sim.episode import run_episode
from benchmark.sim.metrics import episode_metrics

CONTROLS = ("random weights", "random direction")


@dataclass(frozen=True)
class Comparison:
    control: str
    steps: Estimate
    """The control's mean steps."""
    distance: Estimate
    steps_vs: Paired
    """Trained minus control steps, paired per episode: below zero, the trained actor is faster."""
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
        """The trained actor needs fewer steps than every control, beyond the 95% interval."""
        return all(c.steps_vs.difference.high < 0 for c in self.comparisons)


def compare(weights: Path, dataset: str | None = None, maps: int = 20, seed: int = 0,
            progress: Callable[[int, int], None] | None = None) -> Report:  # fmt: skip
    """Play ``maps`` training maps of ``dataset`` (default: the one the weights trained on),
    spread over the split, with every condition, start and the first frozen replicate, by each
    policy, and compare."""
    meta, trained = load_weights(weights)
    ds = load_dataset(dataset or str(meta["dataset"]))
    distance_inputs = bool(meta["distance_inputs"])
    n = int(meta["n_robots"])
    generator = torch.Generator()
    generator.manual_seed(seed)
    untrained = []
    for _ in range(n):
        actor = Actor(n_extras(n, distance_inputs), int(meta["lstm_hidden"]))
        initialise(actor, generator)
        untrained.append(actor.eval())
    controls = {
        CONTROLS[0]: actor_factory(untrained, distance_inputs),
        CONTROLS[1]: random_direction_factory(distance_inputs),
    }
    return compare_factories(ds, actor_factory(trained, distance_inputs), controls, maps, seed,
                             progress)  # fmt: skip


def compare_factories(ds: Dataset, trained: PolicyFactory, controls: dict[str, PolicyFactory],
                      maps: int = 20, seed: int = 0,
                      progress: Callable[[int, int], None] | None = None) -> Report:  # fmt: skip
    """Play ``maps`` training maps of ``ds``, spread over the split, with every condition, start
    and the first frozen replicate, by the trained policy and each control, and compare (any
    learned method's check: MAPPO's uses it too)."""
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
    rng = np.random.default_rng(seed)
    comparisons = [
        Comparison(
            control,
            mean_ci(by_map[control], rng),
            mean_ci(dist[control], rng),
            paired(by_map["trained"], by_map[control], rng, higher_is_better=False),
            paired(dist["trained"], dist[control], rng, higher_is_better=False),
        )
        for control in controls
    ]
    return Report(len(chosen), len(keys), mean_ci(by_map["trained"], rng),
                  mean_ci(dist["trained"], rng), comparisons)  # fmt: skip
