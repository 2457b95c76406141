"""The index's claims panel: the questions the thesis and the DME-DRL paper asked, each answered
with the measured paired difference in steps to Nearest Frontier, computed from the scores.

Each claim is asked in its source's own setting (:attr:`Claim.conditions` first) and answered in
one of three states (:data:`STATES`): **confirmed** (the interval of the difference excludes 0,
on the claimed side), **contradicted** (it excludes 0 on the other side) or **not established**
(it holds 0: the data cannot tell the direction). Where the claimed size lies against the
interval is said apart. The sentences that state these numbers, on the site and in the READMEs
(:mod:`benchmark.leaderboard.claims_text`), are made here, from the scores, and nowhere else.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchmark.leaderboard.conditions_text import condition_words
from benchmark.leaderboard.plots import condition
from benchmark.leaderboard.text import entry_trained, interval_text, method_page
from benchmark.scoring.scores import RANK_METRIC, Entry, Interval, Scores

CONFIRMED = "confirmed"
NOT_ESTABLISHED = "not established"
CONTRADICTED = "contradicted"
STATES = (CONFIRMED, NOT_ESTABLISHED, CONTRADICTED)


@dataclass(frozen=True)
class Claim:
    id: str
    source: str
    question: str
    method: str
    label: str
    """The method's name in prose."""
    dataset: str
    conditions: tuple[str, ...]
    """The first is the claim's own setting; the others are shown beside it."""
    claimed: float
    """The claimed relative difference in steps, method over reference minus 1."""
    setting: str
    """The source's own setting in words, and where it says so."""


CLAIMS: tuple[Claim, ...] = (
    Claim(
        "thesis", "The thesis (DME-DRL ported to urban search and rescue)",
        "Is DME-DRL about 6 % behind Nearest Frontier (more steps to full coverage) on cluttered "
        "20x20 maps with 100 % communication success and 10 % scan and action failures?",
        "dme_drl", "DME-DRL", "usar-v1", ("comm-100", "comm-80", "comm-50", "comm-0"), 0.06,
        "cluttered 20x20 maps, 100 % communication success, 10 % failed scans and actions (the "
        "thesis' abstract and section 4.2.1); it tested 80, 50 and 0 % success too but gave its "
        "6 % for this setting",
    ),
    Claim(
        "paper", "The DME-DRL paper (He et al., ICPADS 2020)",
        "Is DME-DRL about 3 % ahead of Nearest Frontier (fewer steps) on structured floor plans "
        "without failures?",
        "dme_drl", "DME-DRL", "floorplan-v1", ("ideal",), -0.03,
        "structured indoor maps without clutter, 100 % communication and no failures (as the "
        "thesis reports the paper, section 4.2.1)",
    ),
)  # fmt: skip

REFERENCE_LABELS = {"nearest_frontier": "Nearest Frontier"}
"""The reference's name in prose."""


def reference_label(name: str) -> str:
    return REFERENCE_LABELS.get(name, name)


@dataclass
class ClaimRow:
    condition: str
    words: str
    """What the condition is (:mod:`benchmark.leaderboard.conditions_text`)."""
    difference: tuple[str, str]
    relative: str
    """``+10.1 %``."""
    relative_interval: str
    """``[+6.4 %, +14.3 %]``: the difference's interval over the reference's mean."""
    state: str
    """One of :data:`STATES`."""
    answer: str
    """What the measurement says, in words."""
    size: str
    """Where the claimed size lies against the interval, in words."""
    interval: Interval
    """The difference in steps, as numbers."""
    relative_value: float
    relative_low: float
    relative_high: float
    reference_mean: float


@dataclass
class ClaimView:
    claim: Claim
    claimed: str
    href: str
    rows: list[ClaimRow]
    missing: str
    """Why there is no answer (no scored record of the method or of the reference)."""
    runs: str = ""
    """Over how many training runs the answer is, in words (one run: episodes' variation only)."""
    trained: str = ""
    """The split the method's weights on the claim's track came from (:func:`entry_trained`)."""
    reference: str = ""
    n_runs: int = 1
    version: str = ""
    """The method's version the answer is of."""


def runs_text(entry: Entry) -> str:
    """``over 5 training runs (seeds 0, 1, 2, 3, 4): the intervals include the runs'
    variation``, or what one run's intervals leave out."""
    runs = [r for r in entry.training_runs if r is not None]
    if len(runs) > 1:
        seeds = ", ".join(map(str, runs))
        return (f"over {len(runs)} training runs (seeds {seeds}): the intervals include the "
                "variation between runs as well as between episodes")  # fmt: skip
    return ("one training run: the intervals cover the episodes' variation only, not how much "
            "another training seed would differ")  # fmt: skip


def pct(value: float, signed: bool = True) -> str:
    """A share as the claims show it: one decimal, so an interval's end is never rounded onto
    the claimed figure (6.4 % is not "6 %")."""
    return f"{100 * value:+.1f} %" if signed else f"{abs(100 * value):.1f} %"


def state_of(low: float, high: float, claimed: float) -> str:
    """:data:`CONFIRMED`, :data:`CONTRADICTED` or :data:`NOT_ESTABLISHED` for a difference
    interval ``[low, high]`` and a claim of sign ``claimed``."""
    if low <= 0 <= high:
        return NOT_ESTABLISHED
    return CONFIRMED if (low > 0) == (claimed > 0) else CONTRADICTED


def size_text(claimed: float, low: float, high: float) -> str:
    """Where the claimed relative difference lies against the relative interval."""
    what = f"the claimed {pct(claimed)}"
    if claimed < low:
        return f"{what} lies below the interval"
    if claimed > high:
        return f"{what} lies above the interval"
    return f"{what} lies inside the interval"


def _answer(state: str, mean: float, reference: str) -> str:
    if state == NOT_ESTABLISHED:
        side = "more" if mean > 0 else "fewer"
        return (f"{side} steps than {reference} on average, but not distinguishable from it at "
                "95 % (the interval holds 0)")  # fmt: skip
    side = "more steps than" if mean > 0 else "fewer steps than"
    return f"{side} {reference}, the interval excluding 0"


def _row(claim: Claim, entry: Entry, ref: Entry | None, cond_name: str,
         reference: str) -> ClaimRow | None:  # fmt: skip
    cond = condition(entry, cond_name)
    score = cond.metrics.get(RANK_METRIC) if cond else None
    vs = score.vs_reference if score else None
    ref_cond = condition(ref, cond_name) if ref else None
    if vs is None or ref_cond is None or RANK_METRIC not in ref_cond.metrics:
        return None
    diff = vs.difference
    base = ref_cond.metrics[RANK_METRIC].estimate.mean
    rel, low, high = (diff.mean / base, diff.low / base, diff.high / base) if base else (
        float("nan"), float("nan"), float("nan"))  # fmt: skip
    state = state_of(diff.low, diff.high, claim.claimed)
    answer = _answer(state, diff.mean, reference_label(reference))
    finite = bool(np.isfinite(rel))
    return ClaimRow(
        cond_name, condition_words(claim.dataset, cond_name, cond.p_comm if cond else None).long,
        interval_text(diff, RANK_METRIC, signed=True), pct(rel) if finite else "–",
        f"[{pct(low)}, {pct(high)}]" if finite else "", state, answer,
        size_text(claim.claimed, low, high) if finite else "", diff, rel, low, high, base,
    )  # fmt: skip


def claim_views(entries: dict[tuple[str, str], Entry], reference: str) -> list[ClaimView]:
    """Every claim of :data:`CLAIMS`, answered from ``entries`` (per (name, dataset))."""
    views = []
    for claim in CLAIMS:
        claimed = f"{100 * claim.claimed:+.0f} % steps"
        entry = entries.get((claim.method, claim.dataset))
        ref = entries.get((reference, claim.dataset))
        if entry is None or ref is None:
            who = claim.method if entry is None else reference
            views.append(ClaimView(claim, claimed, "", [], f"no scored record of {who} on "
                                   f"{claim.dataset}: run it, score it, build again",
                                   reference=reference))  # fmt: skip
            continue
        rows = [r for c in claim.conditions if (r := _row(claim, entry, ref, c, reference))]
        missing = "" if rows else f"{claim.method} has none of these conditions on {claim.dataset}"
        views.append(ClaimView(claim, claimed, method_page(claim.method), rows, missing,
                               runs_text(entry), entry_trained(entry), reference,
                               len(entry.training_runs), entry.version))  # fmt: skip
    return views


def claims_of(scores: Scores) -> list[ClaimView]:
    """:func:`claim_views` of a scores file, each method's test entry where it has several."""
    ordered = sorted(scores.entries, key=lambda e: e.split == "test")
    entries = {(e.name, e.dataset): e for e in ordered}
    return claim_views(entries, scores.reference)
