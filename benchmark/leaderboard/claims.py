"""The index's claims panel: the questions the thesis and the DME-DRL paper asked, each answered
with the measured paired difference in steps to Nearest Frontier, computed from the scores."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchmark.leaderboard.plots import condition
from benchmark.leaderboard.text import entry_trained, interval_text, method_page
from benchmark.scoring.scores import RANK_METRIC, Entry, Interval


@dataclass(frozen=True)
class Claim:
    id: str
    source: str
    question: str
    method: str
    dataset: str
    conditions: tuple[str, ...]
    """The first is the claim's own setting; the others are shown beside it."""
    claimed: float
    """The claimed relative difference in steps, method over reference minus 1."""


CLAIMS: tuple[Claim, ...] = (
    Claim(
        "thesis", "The thesis (DME-DRL ported to urban search and rescue)",
        "Is DME-DRL about 6 % behind Nearest Frontier (more steps to full coverage) on cluttered "
        "20x20 maps with scan, action and communication failures?",
        "dme_drl", "usar-v1", ("comm-100", "comm-80", "comm-50", "comm-0"), 0.06,
    ),
    Claim(
        "paper", "The DME-DRL paper (He et al., ICPADS 2020)",
        "Is DME-DRL about 3 % ahead of Nearest Frontier (fewer steps) on structured floor plans "
        "without failures?",
        "dme_drl", "floorplan-v1", ("ideal",), -0.03,
    ),
)  # fmt: skip


@dataclass
class ClaimRow:
    condition: str
    difference: tuple[str, str]
    relative: str
    answer: str
    """What the measurement says, in words."""
    agrees: bool
    """The measured difference lies on the claim's side of 0, its interval excluding 0."""
    interval: Interval
    """The difference in steps, as numbers."""
    relative_value: float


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


def _row(claim: Claim, entry: Entry, cond_name: str, reference: str) -> ClaimRow | None:
    cond = condition(entry, cond_name)
    score = cond.metrics.get(RANK_METRIC) if cond else None
    vs = score.vs_reference if score else None
    if vs is None:
        return None
    diff = vs.difference
    rel = f"{100 * vs.relative:+.1f} %" if np.isfinite(vs.relative) else "–"
    size = f"{abs(100 * vs.relative):.0f} %" if np.isfinite(vs.relative) else "some"
    if not vs.distinguishable:
        answer = f"not distinguishable from {reference} at 95 % (the interval holds 0)"
    elif diff.mean > 0:
        answer = f"{size} behind {reference}: more steps, the interval excluding 0"
    else:
        answer = f"{size} ahead of {reference}: fewer steps, the interval excluding 0"
    agrees = vs.distinguishable and (diff.mean > 0) == (claim.claimed > 0)
    return ClaimRow(cond_name, interval_text(diff, RANK_METRIC, signed=True), rel, answer, agrees,
                    diff, vs.relative)  # fmt: skip


def claim_views(entries: dict[tuple[str, str], Entry], reference: str) -> list[ClaimView]:
    """Every claim of :data:`CLAIMS`, answered from ``entries`` (per (name, dataset))."""
    views = []
    for claim in CLAIMS:
        claimed = f"{100 * claim.claimed:+.0f} % steps"
        entry = entries.get((claim.method, claim.dataset))
        if entry is None or (reference, claim.dataset) not in entries:
            who = claim.method if entry is None else reference
            views.append(ClaimView(claim, claimed, "", [], f"no scored record of {who} on "
                                   f"{claim.dataset}: run it, score it, build again"))  # fmt: skip
            continue
        rows = [r for c in claim.conditions if (r := _row(claim, entry, c, reference))]
        missing = "" if rows else f"{claim.method} has none of these conditions on {claim.dataset}"
        views.append(ClaimView(claim, claimed, method_page(claim.method), rows, missing,
                               runs_text(entry), entry_trained(entry)))  # fmt: skip
    return views
