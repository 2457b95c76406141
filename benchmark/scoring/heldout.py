"""Held-out results beside public ones, and the flag on a method that does better on public maps.

Held-out records are scored exactly as public ones (:func:`benchmark.scoring.scores.score`, over
the folder of held-out records). :func:`compare` then sets each held-out entry beside the same
method's entry on its track's public test split and flags the method when

    the 95 % bootstrap interval of (held-out mean steps - public mean steps) lies above zero,

i.e. the method needs significantly more steps on maps it has never seen. The maps differ, so
the comparison is unpaired: each resample draws the public maps and the held-out maps with
replacement, each set apart, and each map counts with its mean over all its episodes (every
condition, start and replicate). Maps are the unit because a method that memorised the public
maps is good on particular maps; resampling episodes within a map would understate the noise.
Every resample comes from a generator seeded by the maps it resamples (the datasets' identities
and their maps: :func:`benchmark.scoring.draws.episodes_rng`), not by the method, so two methods
with the same map means get the same intervals. :data:`SEED` stays in the file as its field.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict

from benchmark.dataset.heldout_rounds import HeldoutRounds
from benchmark.dataset.store import track_of
from benchmark.scoring.draws import episodes_rng
from benchmark.scoring.scores import RANK_METRIC, Entry, Interval, Refusal, Scores
from benchmark.scoring.stats import N_BOOTSTRAP

SEED = 20261217
COMPARISON_VERSION = 1
RULE = (
    "flagged: the 95 % bootstrap interval of (held-out mean steps - public mean steps) lies above "
    "zero; unpaired, resampling each side's maps with replacement"
)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class HeldoutRow(_Strict):
    name: str
    public: Interval | None
    """Mean steps on the track's public test split, with its interval over maps (None: no
    public entry)."""
    heldout: Interval
    """Mean steps on the held-out round, with its interval over maps."""
    difference: Interval | None
    """Held-out minus public mean steps, with its unpaired map bootstrap interval."""
    flagged: bool
    public_maps: int
    heldout_maps: int


class HeldoutTrack(_Strict):
    track: str
    round: str
    manifest_sha256: str
    seed: str | None
    """The round's seed once revealed (``heldout.toml``), else None."""
    rows: list[HeldoutRow]


class HeldoutComparison(_Strict):
    comparison_version: int = COMPARISON_VERSION
    seed: int = SEED
    rule: str = RULE
    tracks: list[HeldoutTrack]
    refused: list[Refusal]


def map_means(entry: Entry, metric: str = RANK_METRIC) -> np.ndarray:
    """float[maps]: each map's mean of ``metric`` over all its episodes (every condition has
    as many episodes per map, so this is the mean of the conditions' per-map means)."""
    per_condition = np.array([c.metrics[metric].per_map for c in entry.conditions], dtype=float)
    if per_condition.ndim != 2 or per_condition.size == 0 or np.isnan(per_condition).any():
        raise ValueError(f"entry {entry.name} on {entry.dataset}: no per-map {metric}")
    return per_condition.mean(axis=0)


def _boot(values: np.ndarray, rng: np.random.Generator, n_boot: int) -> np.ndarray:
    picks = rng.integers(0, len(values), size=(n_boot, len(values)))
    return values[picks].mean(axis=1)


def unpaired_difference(
    heldout: np.ndarray,
    public: np.ndarray,
    rng: np.random.Generator,
    alpha: float = 0.05,
    n_boot: int = N_BOOTSTRAP,
) -> Interval:
    """Mean of ``heldout`` minus mean of ``public`` (each float[maps]) with its percentile
    bootstrap interval, the two sides resampled independently."""
    a, b = np.asarray(heldout, dtype=float), np.asarray(public, dtype=float)
    if a.ndim != 1 or b.ndim != 1 or not a.size or not b.size:
        raise ValueError(f"need two non-empty 1-d arrays, got shapes {a.shape} and {b.shape}")
    diffs = _boot(a, rng, n_boot) - _boot(b, rng, n_boot)
    low, high = np.quantile(diffs, [alpha / 2, 1 - alpha / 2])
    return Interval(mean=float(a.mean() - b.mean()), low=float(low), high=float(high))


def _maps_rng(*entries: Entry) -> np.random.Generator:
    """The generator of a resampling of these entries' maps (each dataset's id, manifest digest
    and map indices), whoever played them."""
    keys = [(e.dataset, e.split, i) for e in entries for i in range(len(map_means(e)))]
    return episodes_rng("maps", "+".join(e.dataset_manifest_sha256 for e in entries), keys)


def _map_interval(values: np.ndarray, rng: np.random.Generator) -> Interval:
    """The mean of map means, with its percentile bootstrap interval over maps."""
    low, high = np.quantile(_boot(values, rng, N_BOOTSTRAP), [0.025, 0.975])
    return Interval(mean=float(values.mean()), low=float(low), high=float(high))


def _row(entry: Entry, public: Entry | None) -> HeldoutRow:
    mine = map_means(entry)
    heldout = _map_interval(mine, _maps_rng(entry))
    if public is None:
        return HeldoutRow(name=entry.name, public=None, heldout=heldout, difference=None,
                          flagged=False, public_maps=0, heldout_maps=len(mine))  # fmt: skip
    theirs = map_means(public)
    diff = unpaired_difference(mine, theirs, _maps_rng(entry, public))
    return HeldoutRow(
        name=entry.name, public=_map_interval(theirs, _maps_rng(public)),
        heldout=heldout, difference=diff, flagged=diff.low > 0, public_maps=len(theirs),
        heldout_maps=len(mine),
    )  # fmt: skip


def _problems(entry: Entry, public: Entry | None, rounds: HeldoutRounds | None) -> list[str]:
    where = f"held-out record {entry.record}"
    problems = []
    if entry.split != "test":
        problems.append(f"{where}: field 'split' is {entry.split!r}; a held-out round is a test")
    if public is not None and public.code_sha256 != entry.code_sha256:
        problems.append(
            f"{where}: code digest {entry.code_sha256[:12]}... differs from the public record's "
            f"{public.code_sha256[:12]}...: not the same method"
        )
    if rounds is not None:
        found = [r for r in rounds.round if r.id == entry.dataset]
        if not found:
            problems.append(f"{where}: round {entry.dataset!r} is not in heldout.toml")
        elif found[0].manifest_sha256 not in (None, entry.dataset_manifest_sha256):
            problems.append(
                f"{where}: dataset manifest {entry.dataset_manifest_sha256[:12]}... is not round "
                f"{entry.dataset!r}'s ({found[0].manifest_sha256[:12]}... in heldout.toml)"
            )
    return problems


def compare(
    public: Scores, heldout: Scores, rounds: HeldoutRounds | None = None
) -> HeldoutComparison:
    """Every held-out entry beside its method's public test entry on the round's track; an entry
    that is not a held-out test of a known round, or ran other code, is refused."""
    by_key = {(e.name, e.dataset): e for e in public.entries if e.split == "test"}
    refused = [Refusal(record=r.record, reasons=r.reasons) for r in heldout.refused]
    groups: dict[tuple[str, str, str], list[HeldoutRow]] = {}
    for entry in sorted(heldout.entries, key=lambda e: (e.dataset, e.name)):
        track = track_of(entry.dataset)
        if track == entry.dataset:
            refused.append(Refusal(record=entry.record, reasons=[
                f"held-out record {entry.record}: dataset {entry.dataset!r} is not a held-out round"
            ]))  # fmt: skip
            continue
        mine = by_key.get((entry.name, track))
        if problems := _problems(entry, mine, rounds):
            refused.append(Refusal(record=entry.record, reasons=problems))
            continue
        key = (track, entry.dataset, entry.dataset_manifest_sha256)
        groups.setdefault(key, []).append(_row(entry, mine))
    tracks = []
    for (track, round_id, digest), rows in sorted(groups.items()):
        seed = None
        if rounds is not None:
            seed = next((r.seed for r in rounds.round if r.id == round_id), None)
        rows.sort(key=lambda r: (r.heldout.mean, r.name))
        tracks.append(HeldoutTrack(track=track, round=round_id, manifest_sha256=digest,
                                   seed=seed, rows=rows))  # fmt: skip
    return HeldoutComparison(tracks=tracks, refused=refused)
