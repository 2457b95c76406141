"""What each test condition is, in words, for every table that names one.

A condition's name (``comm-100``) and its exchange-failure probability (``p_comm 0``) read
wrongly on their own: ``ideal`` and ``comm-100`` both have ``p_comm 0``, and ``comm-0`` has
``p_comm 1``. The words come from the condition's own probabilities (the dataset's manifest, or
the bundled spec), so they cannot drift from what the episodes ran under.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from benchmark.dataset import SPECS, DatasetError, load_dataset


@dataclass(frozen=True)
class ConditionWords:
    name: str
    short: str
    """A few words for a column header: ``no failures``, ``0 % comm., 10 % fail``."""
    long: str
    """The whole definition, for a caption or a tooltip."""


def _pct(p: float) -> str:
    return f"{100 * p:g} %"


def describe(
    name: str, p_comm: float, p_scan: float, p_act: float, radio_down_steps: int
) -> ConditionWords:
    """The words of a condition with these failure probabilities, under rules whose failed
    exchange silences both radios for ``radio_down_steps``."""
    if p_comm == p_scan == p_act == 0:
        every = "no failures at all: every scan, move and exchange succeeds"
        return ConditionWords(name, "no failures", every)
    parts = []
    if p_scan or p_act:
        same = p_scan == p_act
        parts.append(f"{_pct(p_scan)} scan and action failures" if same else
                     f"{_pct(p_scan)} scan and {_pct(p_act)} action failures")  # fmt: skip
    else:
        parts.append("no scan or action failures")
    success = 1.0 - p_comm
    if p_comm == 0:
        comm = "communication always works (every exchange in range succeeds)"
    elif p_comm == 1:
        comm = "no message ever arrives (every exchange attempt fails)"
    else:
        comm = (f"{_pct(success)} of exchange attempts succeed (a failure silences both "
                f"radios for {radio_down_steps} steps)")  # fmt: skip
    others = f"{_pct(max(p_scan, p_act))} fail" if p_scan or p_act else "no other failures"
    short = f"{_pct(success)} comm., {others}"
    return ConditionWords(name, short, f"{parts[0]}, {comm}")


@cache
def _conditions(dataset: str) -> dict[str, tuple[float, float, float, int]]:
    """Each condition's failure probabilities and the rules' radio silence after a failure."""
    if dataset in SPECS:
        spec = SPECS[dataset]
        down = spec.rules.to_rules().radio_down_steps
        return {c.name: (c.p_comm, c.p_scan, c.p_act, down) for c in spec.conditions}
    try:
        ds = load_dataset(dataset)
    except DatasetError:
        return {}
    down = ds.rules.radio_down_steps
    return {c.name: (c.p_comm, c.p_scan, c.p_act, down) for c in ds.conditions}


def condition_words(dataset: str, name: str, p_comm: float | None = None) -> ConditionWords:
    """The words of ``dataset``'s condition ``name``; from ``p_comm`` alone (and saying so)
    when the dataset cannot be read."""
    probs = _conditions(dataset).get(name)
    if probs is not None:
        return describe(name, *probs)
    if p_comm is None:
        return ConditionWords(name, "", "its failure probabilities are unknown here")
    return ConditionWords(name, f"{_pct(1 - p_comm)} comm.",
                          f"exchange attempts fail with probability {p_comm:g} (scan and action "
                          "failures unknown: the dataset is not installed here)")  # fmt: skip
