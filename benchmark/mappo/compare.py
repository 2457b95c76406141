"""Does the trained MAPPO actor beat its controls? The paired comparison every learned method
makes (:func:`benchmark.learning.compare.compare_factories`, frozen training episodes, 95%
stratified bootstrap intervals of trained-minus-control steps and distance): the trained
actor, the same actor with untrained weights (drawn from a seed, as training initialises them),
and a uniform choice among the allowed directions every step (from the robot's own
generator)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import torch

from benchmark.dataset import load_dataset
from benchmark.learning.compare import CONTROLS, Report, compare_factories
from benchmark.mappo.acting import greedy_factory, random_direction_factory, sampling_factory
from benchmark.mappo.model import Actor
from benchmark.mappo.weights import build_actor, load_weights


def untrained_actor(meta: dict, seed: int) -> Actor:
    """The shipped architecture freshly initialised as training initialises it (orthogonal
    weights, the small last layer), from ``seed``."""
    return build_actor(meta, torch.Generator().manual_seed(seed)).eval()


def compare(weights: Path, dataset: str | None = None, maps: int = 20, seed: int = 0,
            progress: Callable[[int, int], None] | None = None) -> Report:  # fmt: skip
    """Play ``maps`` training maps of ``dataset`` (default: the weights') by each policy, the
    trained and the untrained actor choosing as the shipped policy does."""
    meta, trained = load_weights(weights)
    ds = load_dataset(dataset or str(meta["dataset"]))
    play = sampling_factory if meta.get("test_policy") == "sample" else greedy_factory
    controls = {
        CONTROLS[0]: play(untrained_actor(meta, seed)),
        CONTROLS[1]: random_direction_factory(trained),
    }
    return compare_factories(ds, play(trained), controls, maps, progress)
