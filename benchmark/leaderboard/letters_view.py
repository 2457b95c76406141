"""The letters of each ranking (:mod:`benchmark.scoring.letters`): every pair of ranked methods
compared by the paired bootstrap, over the episodes of the run records the scores were made from.

The scores file holds each method's comparison with the reference and with the method ranked just
above it, not every pair; the pairs come from the records' steps (a failed episode at T_max, as
scored). Where a ranked method's record is missing, or its steps do not give the mean the scores
state, the ranking's letters are made from the adjacent comparisons alone, and say so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from benchmark.dataset import SPECS, DatasetError, load_dataset
from benchmark.harness.records import RecordError, read_episodes
from benchmark.scoring.draws import full_protocol_rng
from benchmark.scoring.letters import Pair, compact_letters, distinguishable_pairs
from benchmark.scoring.scores import METRICS, Entry, Ranking, Scores

Arrays = dict[str, np.ndarray]
"""condition -> steps, float[runs, maps, episodes per map]."""


@dataclass(frozen=True)
class Letters:
    letters: dict[str, tuple[str, ...]]
    exact: bool
    """Every pair compared (False: from the ranking's adjacent comparisons only)."""


def _t_max(dataset: str) -> int | None:
    if dataset in SPECS:
        return SPECS[dataset].rules.t_max
    try:
        return load_dataset(dataset).rules.t_max
    except DatasetError:
        return None


def step_arrays(entry: Entry, records_root: Path) -> Arrays | None:
    """The steps of every episode of ``entry``'s records (one per training run), per condition;
    None if one is unreadable."""
    t_max = _t_max(entry.dataset)
    if t_max is None:
        return None
    folders = entry.records or [entry.record]
    runs = [r for f in folders if (r := _run_steps(records_root / f, t_max)) is not None]
    if len(runs) != len(folders) or any(run.keys() != runs[0].keys() for run in runs):
        return None
    try:
        return {c: np.stack([run[c] for run in runs]) for c in runs[0]}
    except ValueError:  # runs of different shapes
        return None


def _run_steps(folder: Path, t_max: int) -> Arrays | None:
    """condition -> steps, float[maps, episodes per map], of one record."""
    try:
        lines, _ = read_episodes(folder)
    except (RecordError, OSError, ValidationError):
        return None
    by_condition: dict[str, list[tuple[int, float]]] = {}
    for line in lines:
        steps = float(t_max if line.error is not None else line.metrics.steps)
        by_condition.setdefault(line.condition, []).append((line.map, steps))
    out: Arrays = {}
    for condition, values in by_condition.items():
        n_maps = len({m for m, _ in values})
        if not values or len(values) % n_maps:
            return None
        out[condition] = np.array([v for _, v in values]).reshape(n_maps, -1)
    return out


def _matches(arrays: Arrays | None, ranking: Ranking, name: str) -> bool:
    row = next(r for r in ranking.rows if r.name == name)
    steps = None if arrays is None else arrays.get(ranking.condition)
    return steps is not None and math.isclose(float(steps.mean()), row.mean, abs_tol=1e-9)


def _adjacent(ranking: Ranking) -> set[Pair]:
    """The pairs the ranking itself tells apart: a method and the one above it where they are
    distinguishable, and (within no chain of ties) everything across such a break."""
    names = [r.name for r in ranking.rows]
    breaks = [i for i, r in enumerate(ranking.rows) if i and not r.tied_with_previous]
    out: set[Pair] = set()
    for i, a in enumerate(names):
        for j in range(i + 1, len(names)):
            if any(i < b <= j for b in breaks):
                out.add(frozenset((a, names[j])))
    return out


def ranking_letters(
    ranking: Ranking, arrays: dict[tuple[str, str], Arrays | None], scores: Scores
) -> Letters:
    """The letters of one ranking; ``arrays`` per (method, dataset), from :func:`step_arrays`."""
    names = [r.name for r in ranking.rows]
    found = {n: arrays.get((n, ranking.dataset)) for n in names}
    if all(_matches(found[n], ranking, n) for n in names):
        steps = {n: a[ranking.condition] for n, a in found.items() if a is not None}
        up = METRICS[ranking.metric][1]
        if all(a.shape[0] == 1 and a.shape[2] == 1 for a in steps.values()):
            # One episode per map, one run each (large-v1): every interval would have zero
            # width, which tells no pair apart; all share a letter.
            return Letters(compact_letters(names, set()), True)

        split = next(e.split for e in scores.entries
                     if e.dataset == ranking.dataset and e.name == names[0])  # fmt: skip

        def rng(a: str, b: str) -> np.random.Generator:
            # The condition's episodes, drawn as `score` draws them: one pair, one verdict.
            return full_protocol_rng(ranking.dataset, split, [ranking.condition])

        return Letters(compact_letters(names, distinguishable_pairs(steps, rng, up)), True)
    return Letters(compact_letters(names, _adjacent(ranking)), False)


def record_steps(scores: Scores, records_root: Path) -> dict[tuple[str, str], Arrays | None]:
    """(name, dataset) -> :func:`step_arrays` of its entry, the test split's where there are
    several: the records read once for every view that compares episodes."""
    chosen = {
        (e.name, e.dataset): e for e in sorted(scores.entries, key=lambda e: e.split == "test")
    }
    return {key: step_arrays(e, records_root) for key, e in chosen.items()}


def all_letters(
    scores: Scores, records_root: Path, arrays: dict[tuple[str, str], Arrays | None] | None = None
) -> dict[tuple[str, str], Letters]:
    """(dataset, condition) -> the letters of its ranking (``arrays``: :func:`record_steps`,
    read here when not given)."""
    if arrays is None:
        arrays = record_steps(scores, records_root)
    return {(r.dataset, r.condition): ranking_letters(r, arrays, scores) for r in scores.rankings}
