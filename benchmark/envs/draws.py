"""How the environments draw a training episode from a dataset split: the one function both the
ParallelEnv and each slot of the batched environment call at a reset, so that a slot seeded
like a ParallelEnv plays the same sequence of episodes."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from benchmark.dataset import Dataset
from benchmark.sim.schedule import EpisodeKey

FRESH_REPLICATES = 1 << 30
"""Training schedules use replicate numbers from here on, apart from the frozen ones."""

OPTION_KEYS = ("map", "condition", "start", "replicate")


def key_options(ds: Dataset, key: EpisodeKey) -> dict[str, Any]:
    """The reset ``options`` that fix every part of ``key``'s episode (:func:`draw_key` then
    draws ``key`` itself; replicate 0 is the benchmark's frozen episode)."""
    return {"map": key.map_index, "condition": ds.conditions[key.condition].name,
            "start": ds.manifest.start_corners[key.start], "replicate": key.replicate}  # fmt: skip


def draw_key(
    rng: np.random.Generator,
    ds: Dataset,
    split: str,
    condition_indices: list[int],
    options: dict[str, Any] | None = None,
) -> EpisodeKey:
    """The next episode of ``split`` drawn from ``rng``: the map, a condition among
    ``condition_indices``, the start and a fresh replicate, each unless ``options`` fixes it
    (``map``, ``condition`` a name, ``start`` a corner, ``replicate``: a frozen one reproduces the
    benchmark's episode exactly). Unknown options are warned about and ignored."""
    options = options or {}
    unknown = sorted(set(options) - set(OPTION_KEYS))
    if unknown:
        warnings.warn(f"reset options {unknown} are ignored (known: {OPTION_KEYS})", stacklevel=3)
    map_index = int(options.get("map", rng.integers(ds.split_size(split))))
    if "condition" in options:
        condition = ds.condition_index(options["condition"])
    else:
        condition = int(rng.choice(condition_indices))
    corners = list(ds.manifest.start_corners)
    start = (
        corners.index(options["start"]) if "start" in options else int(rng.integers(len(corners)))
    )
    replicate = int(options.get("replicate", FRESH_REPLICATES + rng.integers(1 << 30)))
    return EpisodeKey(split, map_index, condition, start, replicate)
