"""The generator of every resampling, derived from what is resampled.

A bootstrap over episodes draws from a generator seeded by a digest of the episodes' record keys
(split, map, condition, start, replicate), sorted, and the identity of the data they are
episodes of (the dataset's id and its manifest's digest, which covers every map and failure
schedule). Nothing else enters: not the method's name, not a global seed, not the order the
episodes were read in. So the same episodes give the same draws wherever they are resampled
(``score``, ``mre-bench compare``, the leaderboard, a trainer's comparison): two methods that
played identical episodes get identical intervals, and one comparison gets one interval
everywhere it is shown. The values are laid out in the same canonical order everywhere (map by
map, each map's episodes in the dataset's order), which is what makes the same draws pick the
same episodes.
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Iterable, Sequence

import numpy as np

from benchmark.dataset import Dataset, load_dataset
from benchmark.harness.run_plan import line_key

Key = tuple[str, int, str, str, int]
"""An episode's record key: split, map index, condition, start corner, replicate."""
DRAWS_VERSION = 1
"""Part of every digest: a change of how draws are derived changes every seed, on purpose."""


def episodes_seed(dataset: str, manifest_sha256: str, keys: Iterable[Sequence[object]]) -> int:
    """A 128-bit seed from the dataset's identity and the set of episode keys (order-free)."""
    ordered = sorted(tuple(k) for k in keys)
    if not ordered:
        raise ValueError("no episodes to resample")
    text = json.dumps([DRAWS_VERSION, dataset, manifest_sha256, ordered], separators=(",", ":"))
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:16], "big")


def episodes_rng(
    dataset: str, manifest_sha256: str, keys: Iterable[Sequence[object]]
) -> np.random.Generator:
    """The generator that resamples these episodes of this dataset."""
    return np.random.default_rng(episodes_seed(dataset, manifest_sha256, keys))


def condition_keys(ds: Dataset, split: str, conditions: Iterable[str]) -> list[Key]:
    """Every episode key of ``conditions`` on ``split`` in the dataset's order: the episodes a
    full-protocol record holds there, which is what ``score`` resamples per condition."""
    wanted = set(conditions)
    keys = [line_key(ds, k) for k in ds.episode_keys(split)]
    return [k for k in keys if k[2] in wanted]


def dataset_rng(ds: Dataset, split: str, conditions: Iterable[str]) -> np.random.Generator:
    """The generator of a full-protocol resampling of ``conditions`` on ``split`` (one
    condition's scores, or several pooled): :func:`episodes_rng` of their keys."""
    return episodes_rng(ds.id, ds.manifest_sha256(), condition_keys(ds, split, conditions))


@functools.lru_cache(maxsize=256)
def _full_protocol_seed(dataset: str, split: str, conditions: tuple[str, ...]) -> int:
    ds = load_dataset(dataset)
    return episodes_seed(ds.id, ds.manifest_sha256(), condition_keys(ds, split, conditions))


def full_protocol_rng(dataset: str, split: str, conditions: Iterable[str]) -> np.random.Generator:
    """:func:`dataset_rng` by the dataset's id, for code that holds a scored entry (always a
    full-protocol record) rather than its records: the leaderboard's views draw with it, so the
    same episodes resample there as in ``score``. Raises ``DatasetError`` if the dataset is not
    available."""
    return np.random.default_rng(_full_protocol_seed(dataset, split, tuple(conditions)))
