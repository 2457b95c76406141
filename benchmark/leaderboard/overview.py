"""The index's first screen, per track: a method x condition matrix of mean steps, each cell
marked where its paired interval to the reference excludes 0, with its letters, and an overall
ranking across conditions by the rule :data:`OVERALL_RULE` states.

Tracks come in the order :data:`benchmark.dataset.SPECS` advertises them (usar-v1, the thesis'
track, first), then any other scored dataset; a track with no scored record is still listed, with
the reason (:data:`NO_RECORDS`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from benchmark.dataset import SPECS
from benchmark.dataset.bundled import SHARES_TEST_OF
from benchmark.leaderboard.conditions_text import ConditionWords, condition_words
from benchmark.leaderboard.letters_view import Letters
from benchmark.leaderboard.plots import condition
from benchmark.leaderboard.text import entry_trained, interval_text, method_page
from benchmark.scoring.scores import RANK_METRIC, Entry, Interval, Ranking

OVERALL_RULE = (
    "Overall rank: the mean over the track's conditions of each method's rank by mean steps in "
    "that condition (1 = fewest steps; equal means share the average of their ranks); ties are "
    "broken by mean normalised steps, the method's mean steps over the reference's in each "
    "condition, averaged over conditions (1.00 = as many steps as the reference)."
)
MARKS = {"better": "▲", "worse": "▼", "same": "", "reference": "", "none": ""}
"""The mark of a cell: significantly fewer (better) or more (worse) steps than the reference;
``none`` where the interval has no width (one episode per map and one run: nothing to
resample, as on large-v1), which is no evidence either way."""

NO_RECORDS: dict[str, str] = {
    "large-v1": (
        "No record of large-v1 is scored here: it is a scaling track (100x100 and 200x200 maps, "
        "T_max 30 000), and its full protocols are long for the coordinating baselines, minutes "
        "per 200x200 episode, planning over an hour and a half in all (docs/datasets.md, "
        '"Records"). Run one with `mre-bench run baselines/<name> --dataset large-v1`, then '
        "`mre-bench score submissions/`."
    ),
}
"""Why a track advertised by the benchmark has no scored record (shown in place of its table)."""


def average_ranks(values: np.ndarray) -> np.ndarray:
    """Rank 1 for the smallest value; equal values share the average of their ranks."""
    less = (values[None, :] < values[:, None]).sum(axis=1)
    equal = (values[None, :] == values[:, None]).sum(axis=1)
    return 1.0 + less + (equal - 1) / 2.0


def track_order(scored: set[str]) -> list[str]:
    """Every advertised track (in :data:`SPECS` order), then any other scored dataset, sorted."""
    return [*SPECS, *sorted(scored - set(SPECS))]


def no_records_note(track: str) -> str:
    if track in SHARES_TEST_OF:
        same = SHARES_TEST_OF[track]
        return (
            f"{track} is {same} with a validation split carved from its training maps, for "
            f'checkpoint and hyperparameter selection (docs/datasets.md, "Validation splits"). '
            f"Its test split is {same}'s, byte for byte, so methods are ranked on {same}."
        )
    return NO_RECORDS.get(
        track,
        f"No method has a scored record of the full {track} test protocol yet: run "
        f"`mre-bench run baselines/<name> --dataset {track}`, then `mre-bench score submissions/`.",
    )


@dataclass
class OverviewCell:
    text: str
    detail: str
    mark: str
    verdict: str
    """``better``, ``worse``, ``same`` (not distinguishable) or ``reference``."""
    letters: str
    """Its letters in this condition (:mod:`benchmark.scoring.letters`)."""
    rank: float
    best: bool
    """Fewest mean steps of its condition."""
    interval: Interval


@dataclass
class OverviewRow:
    position: int
    name: str
    href: str
    swatch: str
    reference: bool
    mean_rank: float
    normalised: float | None
    cells: list[OverviewCell | None]
    counts: dict[str, int]
    """How many conditions are ``better``, ``same`` and ``worse`` than the reference."""
    trained: str = ""
    """How its weights on this track are named (:func:`entry_trained`); empty if untrained."""
    trained_on: str | None = None
    """The split a learned method's weights on this track learned from."""


@dataclass
class Overview:
    track: str
    anchor: str
    conditions: list[tuple[str, float]]
    rows: list[OverviewRow] = field(default_factory=list)
    words: list[ConditionWords] = field(default_factory=list)
    """What each condition is, in the order of :attr:`conditions`."""
    exact_letters: bool = True
    winners: list[tuple[str, list[str]]] = field(default_factory=list)
    """(condition, the methods with letter ``a`` there: the best and those not told from it)."""
    note: str = ""
    """Why there is no table (a track without scored records)."""


def _verdict(entry: Entry, cond_name: str, reference: str) -> str:
    cond = condition(entry, cond_name)
    score = cond.metrics.get(RANK_METRIC) if cond else None
    if entry.name == reference:
        return "reference"
    vs = score.vs_reference if score else None
    if vs is not None and vs.difference.low == vs.difference.high:
        return "none"
    if vs is None or not vs.distinguishable:
        return "same"
    return "better" if vs.difference.mean < 0 else "worse"


def overview(
    track: str, anchor: str, rankings: list[Ranking], entries: dict[tuple[str, str], Entry],
    letters: dict[tuple[str, str], Letters], swatches: dict[str, str], reference: str,
) -> Overview:  # fmt: skip
    """The overview of one track from its rankings (one per condition)."""
    if not rankings:
        return Overview(track, anchor, [], note=no_records_note(track))
    names = [r.name for r in rankings[0].rows]
    means = np.array([[next(r.mean for r in rk.rows if r.name == n) for rk in rankings]
                      for n in names])  # fmt: skip  # methods x conditions
    ranks = np.column_stack([average_ranks(means[:, k]) for k in range(len(rankings))])
    ref = names.index(reference) if reference in names else None
    base = means[ref] if ref is not None else means.min(axis=0)
    normalised = (means / np.where(base > 0, base, 1.0)).mean(axis=1)
    order = sorted(range(len(names)), key=lambda i: (ranks[i].mean(), normalised[i], names[i]))
    p_comm: list[float] = []
    for rk in rankings:
        conds = [condition(e, rk.condition) for (n, d), e in entries.items() if d == track]
        p_comm.append(next((c.p_comm for c in conds if c is not None), float("nan")))
    pairs = [(rk.condition, p) for rk, p in zip(rankings, p_comm, strict=True)]
    view = Overview(track, anchor, pairs, words=[condition_words(track, *cp) for cp in pairs])
    view.exact_letters = all(letters[track, rk.condition].exact for rk in rankings)
    for position, i in enumerate(order, start=1):
        name = names[i]
        entry = entries.get((name, track))
        cells: list[OverviewCell | None] = []
        for k, rk in enumerate(rankings):
            row = next(r for r in rk.rows if r.name == name)
            iv = Interval(mean=row.mean, low=row.low, high=row.high)
            text, detail = interval_text(iv, RANK_METRIC)
            verdict = _verdict(entry, rk.condition, reference) if entry else "same"
            shown = "".join(letters[track, rk.condition].letters[name])
            cells.append(OverviewCell(
                text, detail, MARKS[verdict], verdict, shown,
                float(ranks[i, k]), bool(means[i, k] == means[:, k].min()), iv,
            ))  # fmt: skip
        counts = {v: sum(c is not None and c.verdict == v for c in cells)
                  for v in ("better", "same", "worse")}  # fmt: skip
        view.rows.append(OverviewRow(
            position, name, method_page(name) if entry else "", swatches.get(name, ""),
            name == reference, float(ranks[i].mean()), float(normalised[i]), cells, counts,
            entry_trained(entry), entry.trained_on if entry and entry.trained else None,
        ))  # fmt: skip
    for rk in rankings:
        marks = letters[track, rk.condition].letters
        view.winners.append((rk.condition, [r.name for r in rk.rows if "a" in marks[r.name]]))
    return view
