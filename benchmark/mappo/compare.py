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
from benchmark.mappo.acting import actor_factory, random_direction_factory
from benchmark.mappo.model import Actor, input_scale
from benchmark.mappo.weights import load_weights


def untrained_actor(meta: dict, seed: int) -> Actor:
    """The shipped architecture freshly initialised as training initialises it (PyTorch's
    default initialisation, then the small last layer), from ``seed``, in a forked generator so
    the caller's is untouched."""
    shape, n, t_max = tuple(meta["shape"]), int(meta["n_robots"]), int(meta["t_max"])
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        actor = Actor(input_scale(shape, n, t_max), int(meta["hidden"]), int(meta["depth"]))
    return actor.eval()


def compare(weights: Path, dataset: str | None = None, maps: int = 20, seed: int = 0,
            progress: Callable[[int, int], None] | None = None) -> Report:  # fmt: skip
    """Play ``maps`` training maps of ``dataset`` (default: the weights') by each policy."""
    meta, trained = load_weights(weights)
    ds = load_dataset(dataset or str(meta["dataset"]))
    controls = {
        CONTROLS[0]: actor_factory(untrained_actor(meta, seed)),
        CONTROLS[1]: random_direction_factory(),
    }
    return compare_factories(ds, actor_factory(trained), controls, maps, seed, progress)
