"""Does the trained actor beat its controls? The paired comparison every learned method makes
(``benchmark.learning.compare``) on frozen training episodes, with DME-DRL's three policies.

They share DME-DRL's controller and differ only in how a direction is chosen: the trained
actors, the same architecture with untrained weights (drawn from a seed), and a uniform random
choice among the allowed directions (from the robot's own generator).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import torch

from benchmark.dataset import load_dataset
from benchmark.dme_drl.acting import actor_factory, random_direction_factory
from benchmark.dme_drl.controller import n_extras
from benchmark.dme_drl.model import Actor, initialise
from benchmark.dme_drl.weights import load_weights
from benchmark.learning.compare import CONTROLS, Report, compare_factories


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
    return compare_factories(ds, actor_factory(trained, distance_inputs), controls, maps,
                             progress)  # fmt: skip
