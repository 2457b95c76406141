"""Each condition's leader and every method's distance to it: the answer to "which method is best
under this condition, and by how much", first on a track's page.

The leader of a condition is the method with the fewest mean steps (its ranking's first). Every
other method's paired difference to it, over identical episodes, comes from the scoring
package's own comparison (:func:`benchmark.scoring.seeds.runs_paired`, each method's training
runs resampled too) on the steps of the run records, drawn from the generator the letters and
``score`` draw with (:func:`_rng`: the condition's episodes,
:func:`benchmark.scoring.draws.full_protocol_rng`), so a pair's interval and its letters always
agree. Where a record cannot be read, or there is nothing to resample (one episode per map and
one training run each, as on large-v1, where every interval would have zero width), the cell
keeps the means' difference and says it has no interval.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from benchmark.dataset import DatasetError
from benchmark.leaderboard.conditions_text import ConditionWords, condition_words
from benchmark.leaderboard.letters_view import Arrays
from benchmark.leaderboard.text import interval_text, method_page, number
from benchmark.scoring.draws import full_protocol_rng
from benchmark.scoring.scores import METRICS, RANK_METRIC, Interval, Ranking, Scores
from benchmark.scoring.seeds import runs_paired


@dataclass
class LeaderCell:
    text: str
    """The difference to the leader (``+12.3``), or ``leader``."""
    detail: str
    """Its interval, or why there is none."""
    relative: str
    distinguishable: bool
    leader: bool
    interval: Interval | None


@dataclass
class LeaderRow:
    name: str
    href: str
    swatch: str
    cells: list[LeaderCell | None]


@dataclass
class LeaderView:
    track: str
    anchor: str
    words: list[ConditionWords] = field(default_factory=list)
    leaders: list[tuple[str, str]] = field(default_factory=list)
    """Per condition: the leader and its mean steps with interval, as text."""
    rows: list[LeaderRow] = field(default_factory=list)
    answers: list[str] = field(default_factory=list)
    """Per condition, the answer in one sentence."""


def _rng(scores: Scores, ranking: Ranking) -> np.random.Generator | None:
    """The generator of a comparison in this ranking: the letters' and ``score``'s, drawn from
    the condition's episodes (None where the dataset is not installed here)."""
    split = next((e.split for e in scores.entries if e.dataset == ranking.dataset), "test")
    try:
        return full_protocol_rng(ranking.dataset, split, [ranking.condition])
    except DatasetError:
        return None


def difference(
    scores: Scores, ranking: Ranking, arrays: dict[tuple[str, str], Arrays | None], name: str,
    leader: str,
) -> Interval | None:  # fmt: skip
    """``name`` minus ``leader`` in the ranking's metric over identical episodes, with its
    interval; None where either's record steps are missing."""
    a, b = (arrays.get((n, ranking.dataset)) for n in (name, leader))
    steps_a = a.get(ranking.condition) if a else None
    steps_b = b.get(ranking.condition) if b else None
    if steps_a is None or steps_b is None or steps_a.shape[1:] != steps_b.shape[1:]:
        return None
    if steps_a.shape[2] == 1 and steps_a.shape[0] == steps_b.shape[0] == 1:
        return None  # one episode per map and one run each: nothing to resample (large-v1)
    rng = _rng(scores, ranking)
    if rng is None:
        return None
    first = min(name, leader)  # the pair in the letters' order
    x, y = (steps_a, steps_b) if first == name else (steps_b, steps_a)
    up = METRICS[ranking.metric][1]
    d = runs_paired(x, y, rng, up).difference
    if first == name:
        return Interval(mean=d.mean, low=d.low, high=d.high)
    return Interval(mean=-d.mean, low=-d.high, high=-d.low)  # leader - name, turned round


def _cell(iv: Interval | None, mean_gap: float, base: float) -> LeaderCell:
    relative = f"{100 * mean_gap / base:+.1f} %" if base else "–"
    if iv is None:
        return LeaderCell(number(mean_gap, RANK_METRIC, True), "no interval",
                          relative, False, False, None)  # fmt: skip
    text, detail = interval_text(iv, RANK_METRIC, signed=True)
    apart = iv.low > 0 or iv.high < 0
    return LeaderCell(text, detail, relative, apart, False, iv)


def leader_view(
    track: str, anchor: str, rankings: list[Ranking], arrays: dict[tuple[str, str], Arrays | None],
    scores: Scores, swatches: dict[str, str],
) -> LeaderView:  # fmt: skip
    """The leader of each of the track's rankings (one per condition) and every method's
    difference to it."""
    view = LeaderView(track, anchor)
    if not rankings:
        return view
    names = [r.name for r in rankings[0].rows]
    cells: dict[str, list[LeaderCell | None]] = {n: [] for n in names}
    for ranking in rankings:
        lead = ranking.rows[0]
        shown = interval_text(Interval(mean=lead.mean, low=lead.low, high=lead.high), RANK_METRIC)
        view.leaders.append((lead.name, " ".join(shown)))
        p_comm = _p_comm(scores, track, ranking.condition)
        view.words.append(condition_words(track, ranking.condition, p_comm))
        means = {r.name: r.mean for r in ranking.rows}
        for name in names:
            if name not in means:
                cells[name].append(None)
            elif name == lead.name:
                cells[name].append(LeaderCell("leader", "", "", False, True, None))
            else:
                iv = difference(scores, ranking, arrays, name, lead.name)
                cells[name].append(_cell(iv, means[name] - lead.mean, lead.mean))
        view.answers.append(_answer(view.words[-1], ranking, [cells[n][-1] for n in names], names))
    view.rows = [LeaderRow(n, method_page(n), swatches.get(n, ""), cells[n]) for n in names]
    return view


def _p_comm(scores: Scores, track: str, cond: str) -> float | None:
    for e in scores.entries:
        if e.dataset == track:
            for c in e.conditions:
                if c.condition == cond:
                    return c.p_comm
    return None


def _answer(
    words: ConditionWords, ranking: Ranking, cells: list[LeaderCell | None], names: list[str]
) -> str:
    """``comm-0 (...): fewest steps market, 250.1; next planning, +12.3 [+5.1, +19.0] steps
    (+4.9 %), distinguishable; 2 others not distinguishable from it.``"""
    lead = ranking.rows[0]
    head = (
        f"{words.name} ({words.long}): fewest steps {lead.name}, {number(lead.mean, RANK_METRIC)}"
    )
    if len(ranking.rows) < 2:
        return head + "."
    second = ranking.rows[1].name
    cell = cells[names.index(second)]
    if cell is None:
        return head + "."
    if cell.interval is None:
        return f"{head}; next {second}, {cell.text} steps ({cell.relative}), no interval."
    verdict = "distinguishable" if cell.distinguishable else "not distinguishable at 95 %"
    others = [c for c in cells if c and not c.leader]
    tied = [c for c in others if c.interval and not c.distinguishable]
    rest = "; every other method distinguishable from it"
    if tied:
        rest = f"; {len(tied)} method{'s' if len(tied) != 1 else ''} not distinguishable from it"
    elif any(c.interval is None for c in others):
        rest = "; some without an interval"
    return (f"{head}; next {second}, {cell.text} {cell.detail} steps ({cell.relative}), "
            f"{verdict}{rest}.")  # fmt: skip
