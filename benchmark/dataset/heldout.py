"""Held-out test sets: a track's test protocol on maps drawn at evaluation time from a secret seed.

A held-out round of a track is a dataset like the track's own, with the same generator, rules,
conditions, start corners and replicates, but another seed and no training split; its id is
``<track>-heldout-v<round>`` (``usar-v1-heldout-v1``: the version is the round). The seed is the
maintainers' secret, read from ``$MRE_HELDOUT_SEED`` and never written anywhere but the held-out
manifest, which lives outside the repository and is never published while its round runs. When
the next round starts the seed is revealed (``leaderboard/heldout.toml``), and anyone regenerates
the round's maps from it: :func:`build_heldout` is deterministic, so the regenerated manifest has
the digest the round's records name. ``docs/heldout.md`` describes the process.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from benchmark import PACKAGE_ROOT
from benchmark.dataset.base import DatasetError
from benchmark.dataset.generate import build_dataset
from benchmark.dataset.generators import Generator, ImportedGenerator, MixedGenerator
from benchmark.dataset.manifest import MANIFEST_NAME, DatasetSpec
from benchmark.dataset.store import Dataset, load_dataset, track_of

SEED_ENV = "MRE_HELDOUT_SEED"
"""Environment variable holding the current round's secret seed (a CI secret)."""
MIN_SEED = 10**18
"""Smallest seed accepted: the round's manifest digest is published when it starts, and a seed
of 60 bits or more cannot be found by building datasets until one matches it."""


class HeldoutError(DatasetError):
    """A held-out set that cannot be built or checked; the message names the variable, file or
    field at fault."""


def heldout_id(track: str, round_: int) -> str:
    """The dataset id of round ``round_`` of ``track``."""
    return f"{track}-heldout-v{round_}"


def is_heldout(dataset_id: str) -> bool:
    return track_of(dataset_id) != dataset_id


def secret_seed(environ: Mapping[str, str] = os.environ) -> int:
    """The seed in ``$MRE_HELDOUT_SEED``; a :class:`HeldoutError` naming the variable when it is
    missing or not a valid seed. No message ever contains the value."""
    text = environ.get(SEED_ENV, "").strip()
    if not text:
        raise HeldoutError(
            f"{SEED_ENV} is not set: the held-out seed is the maintainers' secret (docs/heldout.md)"
        )
    return parse_seed(text, SEED_ENV)


def parse_seed(text: str, source: str) -> int:
    """A seed written in decimal; ``source`` (a variable, an option, a field) names it in the
    error when it is not a decimal integer of at least :data:`MIN_SEED`."""
    if not text.strip().isdigit():
        raise HeldoutError(f"{source} is not a decimal integer")
    seed = int(text)
    if seed < MIN_SEED:
        raise HeldoutError(f"{source} is below {MIN_SEED}: too few bits to stay secret")
    return seed


def heldout_spec(track: DatasetSpec, round_: int, seed: int) -> DatasetSpec:
    """The definition of round ``round_`` of ``track``: its test split on maps from ``seed``."""
    g = track.generator
    if isinstance(g, ImportedGenerator):
        raise HeldoutError(
            f"{track.id}: field 'generator' is 'imported': its maps come from files, so there is "
            "no generator to draw held-out maps from"
        )
    generator: Generator
    if isinstance(g, MixedGenerator):
        parts = tuple(p.model_copy(update={"n_train": 0}) for p in g.parts)
        generator = g.model_copy(update={"seed": seed, "parts": parts})
    else:
        generator = g.model_copy(update={"seed": seed, "n_train": 0})
    fields: dict[str, Any] = {name: getattr(track, name) for name in DatasetSpec.model_fields}
    fields |= {
        "id": heldout_id(track.id, round_),
        "version": round_,
        "description": f"held-out test maps of {track.id}, round {round_}",
        "generator": generator,
    }
    return DatasetSpec(**fields)


def _outside_repository(out_root: Path) -> None:
    resolved = out_root.expanduser().resolve()
    if resolved == PACKAGE_ROOT or PACKAGE_ROOT in resolved.parents:
        raise HeldoutError(
            f"{out_root}: inside the repository; a held-out set is written outside it (it must "
            "never be committed)"
        )


def build_heldout(track_id: str, round_: int, seed: int, out_root: Path) -> Dataset:
    """Build round ``round_`` of the frozen track ``track_id`` into ``out_root/<id>`` and load it.

    ``out_root`` must lie outside the repository. The held-out maps are checked against every map
    of the track: a held-out map that is a public one would not be held out.
    """
    _outside_repository(out_root)
    if round_ < 1:
        raise HeldoutError(f"round {round_}: rounds are numbered from 1")
    track = load_dataset(track_id)
    if is_heldout(track.id):
        raise HeldoutError(f"{track.id}: a held-out set, not a track")
    spec = heldout_spec(track.manifest.spec(), round_, seed)
    folder = build_dataset(spec, out_root / spec.id)
    heldout = load_dataset(folder)
    public = {track.map(m.split, m.index).tobytes(): m.path for m in track.manifest.maps}
    for record in heldout.manifest.maps:
        same = public.get(heldout.map(record.split, record.index).tobytes())
        if same is not None:
            raise HeldoutError(f"{folder / record.path}: the same map as {track_id}'s {same}")
    return heldout


def manifest_digest(dataset: Dataset) -> str:
    """sha256 of the held-out manifest file: what its records pin and ``heldout.toml`` lists."""
    return dataset.manifest_sha256()


def regenerate_digest(track_id: str, round_: int, seed: int) -> str:
    """Build a round from a (revealed) seed in a temporary folder; its manifest's sha256."""
    with tempfile.TemporaryDirectory(prefix="mre-heldout-") as tmp:
        ds = build_heldout(track_id, round_, seed, Path(tmp))
        return hashlib.sha256((ds.root / MANIFEST_NAME).read_bytes()).hexdigest()
