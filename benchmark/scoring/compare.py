"""``mre-bench compare``: two run records, paired over the episodes they share.

Any two run folders of one frozen dataset compare, whatever their split or subset, complete or
not: the episodes are matched by their record key (split, map, condition, start, replicate; the
dataset is the one both provenances name) and only those recorded in both count. Each record is
read with the run's own reader (every checksum; a torn last line, left by a run killed
mid-write, is dropped as a resume drops it) and checked as ``score`` checks it: its dataset's
manifest digest and files, its protocol version, and every episode's metrics recomputed from its
trajectory. The code digest is not checked: comparing a method before and after a change of its
code is what this is for.

Per condition and over all shared episodes, every metric ``score`` reports: the mean of A and of
B, the paired difference A - B with its stratified bootstrap interval (strata: maps, each
resampled with as many episodes as it shares, so a partial run's unequal maps keep their weight),
and the share of episodes where A is strictly better. A failed episode scores as one that never
finished, as in ``score``. Every interval draws from a generator seeded by the group's episodes
(their keys and the dataset: :mod:`benchmark.scoring.draws`), laid out map by map in the
dataset's order as ``score`` lays them out, so a comparison of two complete records gives, per
condition, exactly the interval ``score`` gives their difference, and the interval does not
depend on which other conditions or episodes are compared, nor on the order they were recorded.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.api.protocol import PROTOCOL_VERSION
from benchmark.dataset import Dataset, DatasetError, load_dataset
from benchmark.harness.records import (
    EPISODES_FILE,
    PROVENANCE_FILE,
    EpisodeLine,
    Provenance,
    RecordError,
    read_episodes,
    read_provenance,
)
from benchmark.harness.run_plan import line_key, select_keys
from benchmark.harness.verify import RecordCheck
from benchmark.scoring.draws import DRAWS_VERSION, episodes_rng
from benchmark.scoring.scores import METRICS, as_scored
from benchmark.scoring.stats import N_BOOTSTRAP, Estimate, strata_mean_ci
from benchmark.scoring.trust import metric_problems

COMPARE_VERSION = 2
"""2: intervals drawn from the episodes compared (1: from a fixed seed and the names)."""
ALPHA = 0.05
OVERALL = "overall"
"""The label of the group of all shared episodes."""


class CompareError(Exception):
    """Two records that cannot be compared; the message names both folders and why."""


@dataclass(frozen=True)
class RunSide:
    """One of the two records."""

    folder: Path
    name: str
    version: str
    split: str
    recorded: int
    """Episodes in its ``episodes.jsonl`` (a torn last line not counted)."""
    selected: int
    """Episodes its options select: ``recorded < selected`` is a partial run."""
    torn_tail: bool
    """Its last line was cut short (the run was killed mid-write) and was left out."""


@dataclass(frozen=True)
class MetricComparison:
    metric: str
    higher_is_better: bool
    mean_a: float
    mean_b: float
    difference: Estimate
    """Mean of A - B per shared episode, with its (1 - alpha) interval."""
    a_better: float
    """Share of shared episodes where A is strictly better."""
    tied: float
    """Share of shared episodes with equal values."""

    @property
    def distinguishable(self) -> bool:
        """The interval of the difference excludes zero."""
        return self.difference.low > 0 or self.difference.high < 0


@dataclass(frozen=True)
class GroupComparison:
    condition: str
    """A condition's name, or :data:`OVERALL`."""
    episodes: int
    maps: int
    failed_a: int
    failed_b: int
    metrics: list[MetricComparison]


@dataclass(frozen=True)
class Comparison:
    a: RunSide
    b: RunSide
    dataset: str
    manifest_sha256: str
    protocol_version: str
    shared: int
    groups: list[GroupComparison]
    """Each condition with shared episodes, in the dataset's order, then :data:`OVERALL`."""

    def to_json(self) -> dict[str, Any]:
        """Everything, as plain JSON values."""
        return {
            "compare_version": COMPARE_VERSION,
            "draws": f"seeded by each group's episode keys and the dataset (draws version "
                     f"{DRAWS_VERSION})",
            "alpha": ALPHA,
            "n_bootstrap": N_BOOTSTRAP,
            "difference": "A - B",
            "metrics": {
                name: f"{what} ({'higher' if up else 'lower'} is better)"
                for name, (_, up, what) in METRICS.items()
            },
            "dataset": self.dataset,
            "manifest_sha256": self.manifest_sha256,
            "protocol_version": self.protocol_version,
            "a": {**dataclasses.asdict(self.a), "folder": str(self.a.folder)},
            "b": {**dataclasses.asdict(self.b), "folder": str(self.b.folder)},
            "shared": self.shared,
            "groups": [
                {
                    **{k: v for k, v in dataclasses.asdict(g).items() if k != "metrics"},
                    "metrics": {
                        m.metric: {
                            **dataclasses.asdict(m), "distinguishable": m.distinguishable
                        }
                        for m in g.metrics
                    },
                }
                for g in self.groups
            ],
        }  # fmt: skip


# ------------------------------------------------------------------------------ reading


@dataclass(frozen=True)
class _Record:
    side: RunSide
    provenance: Provenance
    lines: list[EpisodeLine]


def _refuse(a: Path, b: Path, why: str) -> CompareError:
    return CompareError(f"cannot compare {a} with {b}: {why}")


def _read_provenance(folder: Path) -> Provenance:
    if not folder.is_dir():
        raise RecordError(f"{folder}: not a folder")
    if not (folder / PROVENANCE_FILE).is_file():
        raise RecordError(f"{folder / PROVENANCE_FILE}: missing; not a run folder")
    if not (folder / EPISODES_FILE).is_file():
        raise RecordError(f"{folder / EPISODES_FILE}: missing; the run recorded no episode")
    return read_provenance(folder)


def _same_dataset(a: Path, b: Path, pa: Provenance, pb: Provenance) -> None:
    """The two records name one frozen dataset (its manifest's digest covers every map file and
    every failure schedule's digest) under one protocol, or a CompareError says what differs."""
    checks = [
        ("datasets", pa.options.dataset, pb.options.dataset),
        ("dataset manifests (maps and failure schedules)", pa.dataset.manifest_sha256,
         pb.dataset.manifest_sha256),
        ("protocol versions", pa.protocol_version, pb.protocol_version),
    ]  # fmt: skip
    for what, va, vb in checks:
        if va != vb:
            raise _refuse(a, b, f"different {what}: {va} in A, {vb} in B")


def _check_dataset(ds: Dataset, provenance: Provenance) -> None:
    """The dataset on disk is the one recorded, under this benchmark's protocol (raises
    RecordError; the caller names both folders)."""
    if provenance.protocol_version != PROTOCOL_VERSION:
        raise RecordError(
            f"protocol {provenance.protocol_version} recorded, this benchmark runs "
            f"{PROTOCOL_VERSION}"
        )
    if ds.manifest_sha256() != provenance.dataset.manifest_sha256:
        raise RecordError(f"{ds.root}: dataset manifest differs from the recorded digest")
    ds.verify_files()


def _read_lines(folder: Path, provenance: Provenance, ds: Dataset) -> _Record:
    """The record's lines, each checked: checksum, no duplicate, selected by the run's options,
    metrics those of the trajectory. Raises RecordError naming the file."""
    lines, valid_bytes = read_episodes(folder, allow_torn_tail=True)
    torn = valid_bytes != (folder / EPISODES_FILE).stat().st_size
    keys = select_keys(ds, provenance.options)
    wanted = {line_key(ds, k) for k in keys}
    for number, line in enumerate(lines, start=1):
        if line.key not in wanted:
            raise RecordError(
                f"{folder / EPISODES_FILE}: line {number}, episode {line.key} is not one its "
                f"{PROVENANCE_FILE} options select"
            )
    problems = metric_problems(RecordCheck(folder, provenance, lines, ds, keys, []))
    if problems:
        raise RecordError(problems[0])
    sub = provenance.submission
    side = RunSide(folder=folder, name=sub.name, version=sub.version,
                   split=provenance.options.split, recorded=len(lines),
                   selected=len(keys), torn_tail=torn)  # fmt: skip
    return _Record(side, provenance, lines)


def _read_pair(a: Path, b: Path) -> tuple[_Record, _Record, Dataset]:
    """Both records, read and checked; raises CompareError naming both folders."""
    try:
        pa, pb = _read_provenance(a), _read_provenance(b)
    except RecordError as exc:
        raise _refuse(a, b, str(exc)) from None
    _same_dataset(a, b, pa, pb)
    try:
        ds = load_dataset(pa.options.dataset)
        _check_dataset(ds, pa)
        ra = _read_lines(a, pa, ds)
        rb = ra if a.resolve() == b.resolve() else _read_lines(b, pb, ds)
    except (RecordError, DatasetError) as exc:
        raise _refuse(a, b, str(exc)) from None
    return ra, rb, ds


# ------------------------------------------------------------------------------ comparing


def _compare_group(
    condition: str | None, pairs: list[tuple[EpisodeLine, EpisodeLine]], t_max: int,
    rng_of: Callable[[list[tuple[EpisodeLine, EpisodeLine]]], np.random.Generator],
) -> GroupComparison:  # fmt: skip
    """One group of shared episodes (a condition's, or every one for ``condition=None``), the
    pairs in canonical order; ``rng_of`` gives the generator of the group's episodes."""
    by_map: dict[tuple[str, int], list[tuple[EpisodeLine, EpisodeLine]]] = {}
    for la, lb in pairs:
        by_map.setdefault((la.split, la.map), []).append((la, lb))
    metrics = []
    for name, (read, up, _) in METRICS.items():
        va = [np.array([read(as_scored(x, t_max), t_max) for x, _ in g]) for g in by_map.values()]
        vb = [np.array([read(as_scored(y, t_max), t_max) for _, y in g]) for g in by_map.values()]
        d = np.concatenate(va) - np.concatenate(vb)
        better = d > 0 if up else d < 0
        metrics.append(
            MetricComparison(
                metric=name, higher_is_better=up, mean_a=float(np.concatenate(va).mean()),
                mean_b=float(np.concatenate(vb).mean()),
                difference=strata_mean_ci([x - y for x, y in zip(va, vb, strict=True)],
                                          rng_of(pairs), ALPHA),
                a_better=float(better.mean()), tied=float((d == 0).mean()),
            )
        )  # fmt: skip
    return GroupComparison(
        condition=OVERALL if condition is None else condition,
        episodes=len(pairs),
        maps=len(by_map),
        failed_a=sum(la.error is not None for la, _ in pairs),
        failed_b=sum(lb.error is not None for _, lb in pairs),
        metrics=metrics,
    )


def compare(a: Path, b: Path) -> Comparison:
    """Compare run folder ``a`` with run folder ``b`` over their shared episodes (A - B).

    Raises CompareError, naming both folders, when either is not a run folder or fails a check,
    when they name different datasets, dataset manifests or protocol versions, or when they share
    no episode. Every interval's generator comes from the episodes it resamples."""
    ra, rb, ds = _read_pair(a, b)
    in_b = {line.key: line for line in rb.lines}
    pairs = [(line, in_b[line.key]) for line in ra.lines if line.key in in_b]
    if not pairs:
        sa, sb = ra.side, rb.side
        raise _refuse(
            a, b,
            f"no shared episodes (A: {sa.recorded} episodes of split {sa.split}, B: "
            f"{sb.recorded} of split {sb.split})",
        )  # fmt: skip
    # The dataset's order (map, condition, start, replicate), whatever order A recorded in.
    order = {line_key(ds, k): i for i, k in enumerate(ds.episode_keys(pairs[0][0].split))}
    pairs.sort(key=lambda p: order[p[0].key])
    digest = ra.provenance.dataset.manifest_sha256

    def rng_of(group: list[tuple[EpisodeLine, EpisodeLine]]) -> np.random.Generator:
        return episodes_rng(ds.id, digest, [la.key for la, _ in group])

    t_max = ds.rules.t_max
    groups = []
    for cond in ds.conditions:
        mine = [p for p in pairs if p[0].condition == cond.name]
        if mine:
            groups.append(_compare_group(cond.name, mine, t_max, rng_of))
    groups.append(_compare_group(None, pairs, t_max, rng_of))
    return Comparison(
        a=ra.side, b=rb.side, dataset=ds.id, manifest_sha256=digest,
        protocol_version=ra.provenance.protocol_version, shared=len(pairs), groups=groups,
    )  # fmt: skip
