"""The claims in words: the sentences that carry their numbers, made from the scores, and a check
of any text that states them.

:func:`claim_sentences` writes each claim's answer (the site's panel shows the same sentences).
A README keeps them between the markers :data:`BEGIN` and :data:`END`; :func:`update_blocks`
rewrites those blocks from the scores (``mre-bench leaderboard claims --write FILE``) and
:func:`stale_blocks` says which differ. :func:`check_text` reads any other text the way a
reviewer would, clause by clause (split at ``;`` and sentence ends), and reports every clause
that names the claim's method and the reference and states a number, a direction or a setting
the scores do not support:

- a relative difference (``10.1 % more steps``, ``6 % behind``, ``+10.1 %``) must be the measured
  one of the condition the clause (or its sentence) names, to the decimals written, on the side
  written (behind / more: more steps);
- an interval (``[+6.4 %, +14.3 %]``, ``+7.4 [+4.7, +10.5] steps``) must be the measured one;
- an interval said to reach a figure (``reaching down to 6 %``) must hold it, unrounded;
- a figure the clause gives to the source (``the thesis: 6 %``, ``the claimed +6.0 %``) must be
  the claimed one, and the source's setting named beside it must be the claim's own
  (:attr:`Claim.conditions` ``[0]``, never "communication failures" for the thesis' 6 %);
- a clause that states such a number and names no setting the check can read is reported too.

A clause that names another version of the method (``1.1.0``) speaks of history and is skipped.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from benchmark.leaderboard.claims import (
    CLAIMS,
    Claim,
    ClaimRow,
    ClaimView,
    reference_label,
)

BEGIN = "<!-- claims: made from the scores by `mre-bench leaderboard claims --write` -->"
END = "<!-- /claims -->"


# ------------------------------------------------------------------------------ the sentences


def _runs(view: ClaimView) -> str:
    return f"over {view.n_runs} training runs" if view.n_runs > 1 else "over one training run"


def _measured(row: ClaimRow) -> str:
    d0, d1 = row.difference
    return f"{d0} {d1} steps, {row.relative} {row.relative_interval}"


def claim_sentences(view: ClaimView) -> list[str]:
    """The sentences of one claim: its headline setting, then the conditions beside it."""
    c = view.claim
    ref = reference_label(view.reference)
    side = "behind" if c.claimed > 0 else "ahead of"
    found = f"{c.source} found {c.label} {abs(100 * c.claimed):.0f} % {side} {ref}"
    if view.missing or not view.rows:
        return [f"{found}; here: no answer, {view.missing or 'no condition scored'}."]
    head, *beside = view.rows
    first = (
        f"{found} in its own setting: {c.setting}. Here that is {c.dataset} {head.condition} "
        f"({head.words}): {c.label} minus {ref}, {_runs(view)}, {_measured(head)} of {ref}'s "
        f"{head.reference_mean:.1f} steps; {head.state}: {head.answer}; {head.size}."
    )
    out = [first]
    if beside:
        parts = [f"{r.condition} ({r.words}), {_measured(r)}, {r.state}" for r in beside]
        out.append(f"Beside it on {c.dataset}, {c.label} minus {ref}: " + "; ".join(parts) + ".")
    return out


def claims_markdown(views: Iterable[ClaimView]) -> str:
    """Every claim's sentences as a Markdown list, between :data:`BEGIN` and :data:`END`."""
    lines = [BEGIN]
    for view in views:
        lines += [f"- {s}" for s in claim_sentences(view)]
    return "\n".join([*lines, END])


_BLOCK = re.compile(re.escape(BEGIN) + r".*?" + re.escape(END), flags=re.S)


def update_blocks(text: str, views: list[ClaimView]) -> str:
    """``text`` with every claims block replaced by the one the scores give."""
    block = claims_markdown(views)
    return _BLOCK.sub(lambda _: block, text)


def stale_blocks(text: str, views: list[ClaimView]) -> int:
    """How many claims blocks of ``text`` differ from the ones the scores give."""
    block = claims_markdown(views)
    return sum(m.group(0) != block for m in _BLOCK.finditer(text))


# ---------------------------------------------------------------------------------- the check


@dataclass(frozen=True)
class Problem:
    where: str
    clause: str
    why: str

    def __str__(self) -> str:
        return f"{self.where}: {self.why}: “{self.clause}”"


_PHRASES = (
    (r"perfect communication|100 % communication|communication always works", "comm-100"),
    (r"no communication|0 % communication|no message ever arrives", "comm-0"),
    (r"without failures|no failures", "ideal"),
)
_FAILURES = re.compile(r"\bunder failures\b|\bwith failures\b")
_CONDITION = re.compile(r"\b(comm-\d+|ideal)\b")
_NUM = r"[+-]?\d+(?:\.\d+)?"
_REL = re.compile(rf"({_NUM}) ?%(?! ?[,\]])(?:\s+(more|fewer|behind|ahead))?")
_REL_IV = re.compile(rf"\[({_NUM}) ?%, ?({_NUM}) ?%\]")
_STEPS_IV = re.compile(rf"({_NUM}) \[({_NUM}), ({_NUM})\] steps")
_VERSION = re.compile(r"\b\d+\.\d+\.\d+\b")
_REACHES = re.compile(
    rf"\b(?:reach\w*|includ\w*|hold\w*|down to|up to) (?:the claimed )?({_NUM}) ?%"
)
"""An interval said to reach a figure (``reaching down to 6 %``): it must hold it, unrounded."""


def _sentences(text: str) -> list[str]:
    """Paragraphs joined, split at sentence ends (a period before a space and a capital); a
    table's rows are left out (a table of claims belongs in a claims block)."""
    flat = re.sub(r"[*`]{1,2}", "", text)
    out = []
    for para in re.split(r"\n\s*\n", flat):
        lines = [ln.strip() for ln in para.splitlines() if not ln.lstrip().startswith("|")]
        joined = " ".join(ln.lstrip("-").strip() for ln in lines)
        out += [s for s in re.split(r"(?<=\.)\s+(?=[A-Z])", joined) if s]
    return out


def _names(text: str, claim: Claim, reference: str) -> bool:
    low = text.lower()
    ref = reference_label(reference).lower()
    return (claim.label.lower() in low or claim.method in low) and (ref in low or reference in low)


def _track(text: str) -> str | None:
    low = text.lower()
    if "floorplan-v1" in low or "floor plan" in low:
        return "floorplan-v1"
    if "usar" in low or "cluttered" in low:
        return "usar-v1"
    return None


def _conditions(clause: str, claim: Claim) -> list[str]:
    low = clause.lower()
    found = [c for c in _CONDITION.findall(low) if c in claim.conditions]
    for pattern, cond in _PHRASES:
        if re.search(pattern, low) and cond in claim.conditions and cond not in found:
            found.append(cond)
    if _FAILURES.search(low):
        found += [c for c in claim.conditions if c not in ("ideal", "comm-100") and c not in found]
    return found


def _close(stated: str, value: float) -> bool:
    """``stated`` is ``value`` rounded to the decimals written (``value`` in the same unit)."""
    decimals = len(stated.split(".")[1]) if "." in stated else 0
    return abs(abs(float(stated)) - abs(value)) <= 0.5 * 10.0**-decimals + 1e-9


_ATTRIBUTED = re.compile(
    r"\((?:the )?(?:thesis|paper|original paper)\b[^)]*\)"
    r"|\b(?:thesis|paper)(?:'s?)?(?: port)? found [^;:,]*"
    rf"|\bthe claimed {_NUM} ?%|\babout {_NUM} ?%",
    flags=re.I,
)
"""Where a clause gives a figure to the source: ``(the thesis: 6 %)``, ``the thesis found DME-DRL
6 % behind``, ``the claimed +6.0 %``, a question's ``about 6 %``."""


def _source(span: str) -> Claim | None:
    low = span.lower()
    ids = [c for c in CLAIMS if c.id in low]
    return ids[0] if len(ids) == 1 else None


def _attributed(clause: str) -> list[tuple[int, int, Claim | None]]:
    return [(m.start(), m.end(), _source(m[0])) for m in _ATTRIBUTED.finditer(clause)]


def _check_sources(clause: str, claim_of_clause: Claim | None) -> list[str]:
    """Figures given to a source must be its claimed ones, said of its own setting."""
    why = []
    for start, end, source in _attributed(clause):
        source = source or claim_of_clause
        if source is None:
            continue
        for m in _REL.finditer(clause[start:end]):
            if not _close(m[1], 100 * source.claimed):
                why.append(f"{m[1]} % is not the {source.id}'s {100 * source.claimed:+.0f} %")
        if source.id == "thesis" and "communication failures" in clause[start:].lower():
            why.append(f"the thesis gave its {100 * source.claimed:.0f} % for "
                       f"{source.conditions[0]}, without communication failures")  # fmt: skip
    if claim_of_clause and re.search(r"\bsetting\b", clause) and _attributed(clause):
        wrong = [c for c in _conditions(clause, claim_of_clause)
                 if c != claim_of_clause.conditions[0]]  # fmt: skip
        if wrong and not re.search(r"\bbeside\b", clause, flags=re.I):
            why.append(f"the {claim_of_clause.id}'s setting is {claim_of_clause.conditions[0]}, "
                       f"not {', '.join(wrong)}")  # fmt: skip
    return why


def _free(clause: str) -> list[re.Match[str]]:
    """The relative differences the clause states itself (not a source's, not an interval's)."""
    skip = [(a, b) for a, b, _ in _attributed(clause)]
    skip += [(m.start(), m.end()) for m in _REL_IV.finditer(clause)]
    out = []
    for m in _REL.finditer(clause):
        if not any(a <= m.start() < b for a, b in skip) and (m[2] or m[1][0] in "+-"):
            out.append(m)
    return out


def _mentions(clause: str, claim: Claim) -> list[tuple[int, list[str]]]:
    """Where the clause names a setting: (position, its conditions of ``claim``)."""
    low = clause.lower()
    out = [(m.start(), [m[1]]) for m in _CONDITION.finditer(low)]
    for pattern, cond in _PHRASES:
        out += [(m.start(), [cond]) for m in re.finditer(pattern, low)]
    failures = [c for c in claim.conditions if c not in ("ideal", "comm-100")]
    out += [(m.start(), failures) for m in _FAILURES.finditer(low)]
    return [(p, [c for c in conds if c in claim.conditions]) for p, conds in out]


def _bound(at: int, clause: str, view: ClaimView, fallback: list[str]) -> list[ClaimRow] | None:
    """The rows a number at ``at`` speaks of: the setting named nearest to it in the clause
    (None: a setting that is not the claim's, so not checked), else ``fallback``'s."""
    mentions = _mentions(clause, view.claim)
    if not mentions:
        return [r for r in view.rows if r.condition in fallback]
    _, conds = min(mentions, key=lambda pc: abs(pc[0] - at))
    return [r for r in view.rows if r.condition in conds] or None


def _check_numbers(clause: str, view: ClaimView, fallback: list[str]) -> tuple[list[str], bool]:
    """Why the clause's own numbers are not the measured ones of the settings they stand
    beside; and whether any number was read against a setting."""
    why: list[str] = []
    read = False
    for m in _REL_IV.finditer(clause):
        rows = _bound(m.start(), clause, view, fallback)
        if rows is None:
            continue
        read = read or bool(rows)
        if not any(_close(m[1], 100 * r.relative_low) and _close(m[2], 100 * r.relative_high)
                   for r in rows):  # fmt: skip
            why.append(f"the interval [{m[1]} %, {m[2]} %] is not the measured one")
    for m in _STEPS_IV.finditer(clause):
        rows = _bound(m.start(), clause, view, fallback)
        if rows is None:
            continue
        read = read or bool(rows)
        if not any(_close(m[1], r.interval.mean) and _close(m[2], r.interval.low)
                   and _close(m[3], r.interval.high) for r in rows):  # fmt: skip
            why.append(f"{m[0]} is not the measured difference")
    for m in _REACHES.finditer(clause):
        rows = _bound(m.start(), clause, view, fallback)
        if rows and not any(r.relative_low <= float(m[1]) / 100 <= r.relative_high for r in rows):
            why.append(f"the interval does not reach {m[1]} %")
    for m in _free(clause):
        rows = _bound(m.start(), clause, view, fallback)
        if rows is None:
            continue
        read = read or bool(rows)
        number, word = m[1], m[2]
        more = (word in ("more", "behind")) if word else number[0] == "+"
        if not any(_close(number, 100 * r.relative_value) and (r.relative_value > 0) == more
                   for r in rows):  # fmt: skip
            why.append(f"{m[0].strip()} is not the measured difference")
    return why, read


def check_text(text: str, views: list[ClaimView], where: str) -> list[Problem]:
    """Every clause of ``text`` (outside claims blocks) that states a claim's number, direction
    or setting the views (the scores) do not support."""
    problems = []
    for sentence in _sentences(_BLOCK.sub("", text)):
        for clause in re.split(r";\s*", sentence):
            problems += [Problem(where, clause, why) for why in _check_clause(clause, sentence,
                                                                              views)]  # fmt: skip
    return problems


def _subject(sentence: str, view: ClaimView) -> bool:
    """The sentence names the claim's method, before the reference (so the method is the one
    compared: "DME-DRL ... than Nearest Frontier", not "... behind DME-DRL")."""
    low = sentence.lower()
    names = [low.find(n) for n in (view.claim.label.lower(), view.claim.method) if n in low]
    refs = [low.find(n) for n in (reference_label(view.reference).lower(), view.reference)
            if n in low]  # fmt: skip
    return bool(names and refs) and min(names) < min(refs)


def _check_clause(clause: str, sentence: str, views: list[ClaimView]) -> list[str]:
    if not re.search(r"\d ?%|\] steps", clause) or re.search(r"\bruns? \d", clause, flags=re.I):
        return []  # no number, or one training run's: not a claim's answer
    track = _track(clause) or _track(sentence)
    mine = [v for v in views if v.rows and _subject(sentence, v)
            and track in (v.claim.dataset, None)]  # fmt: skip
    if not mine or any(v != view.version for view in mine for v in _VERSION.findall(clause)):
        return []  # not about a claim's method and reference, or about another version
    against = r"\b(?:behind|than|ahead of|to|against|vs\.?) (?:the )?"
    if any(re.search(against + re.escape(v.claim.label.lower()), clause.lower()) for v in mine):
        return []  # another method measured against the claim's
    why = _check_sources(clause, mine[0].claim if len(mine) == 1 else None)
    stated = _free(clause) or _REL_IV.search(clause) or _STEPS_IV.search(clause)
    results = [_check_numbers(clause, v, _conditions(sentence, v.claim)) for v in mine]
    read = [problems for problems, was_read in results if was_read]
    if read and all(read):
        why += read[0]  # wrong in every claim it could speak of
    if stated and not read:
        why.append("states a difference but no setting the check can read (a condition's "
                   "name, or its words)")  # fmt: skip
    return why


def check_files(paths: Iterable[Path], views: list[ClaimView], root: Path) -> list[Problem]:
    """:func:`check_text` and :func:`stale_blocks` of each file, named relative to ``root``
    where it lies under it."""
    out = []
    for path in paths:
        text = path.read_text(encoding="utf-8")
        full = path.resolve()
        where = (
            full.relative_to(root.resolve()).as_posix() if full.is_relative_to(root) else str(path)
        )
        if stale_blocks(text, views):
            fix = f"`mre-bench leaderboard claims --write {where}`"
            out.append(Problem(where, BEGIN, f"the claims block is not the scores' ({fix})"))
        out += check_text(text, views, where)
    return out


__all__ = ["BEGIN", "CLAIMS", "END", "Problem", "check_files", "check_text", "claim_sentences",
           "claims_markdown", "stale_blocks", "update_blocks"]  # fmt: skip
