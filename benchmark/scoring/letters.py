"""Compact letter displays: which methods of a ranking can be told apart, as statistics papers
show it (Piepho 2004, "An algorithm for a letter-based representation of all-pair comparisons").

Two methods share a letter when their paired difference is not distinguishable from 0 at 95 %;
two methods with no letter in common are distinguishable. Unlike a rank written "=", letters do
not chain: A may share "a" with B and B "b" with C while A and C share none.
"""

from __future__ import annotations

import string
import zlib
from collections.abc import Callable, Sequence
from itertools import combinations

import numpy as np

from benchmark.scoring.seeds import runs_paired

Pair = frozenset[str]


def pair_rng(seed: int, *parts: str) -> np.random.Generator:
    """The generator of one pairwise comparison: the scores' seed and the names it compares."""
    return np.random.default_rng([seed, *(zlib.crc32(p.encode()) for p in parts)])


def distinguishable_pairs(
    scores: dict[str, np.ndarray],
    rng_of: Callable[[str, str], np.random.Generator],
    higher_is_better: bool,
) -> set[Pair]:
    """Every pair of methods whose paired bootstrap interval (over the same (maps, episodes)
    cells, each method's training runs resampled too: ``scores`` are (runs, maps, episodes))
    excludes 0; ``rng_of(a, b)`` gives each comparison's generator (``a < b``)."""
    out: set[Pair] = set()
    for a, b in combinations(sorted(scores), 2):
        if runs_paired(scores[a], scores[b], rng_of(a, b), higher_is_better).distinguishable:
            out.add(frozenset((a, b)))
    return out


def _letter(i: int) -> str:
    """a .. z, then aa, ab, ..."""
    letters = string.ascii_lowercase
    return letters[i] if i < 26 else _letter(i // 26 - 1) + letters[i % 26]


def compact_letters(order: Sequence[str], different: set[Pair]) -> dict[str, tuple[str, ...]]:
    """Each method's letters (``order``: best first); methods not in ``different`` together
    share at least one letter, methods in it share none.

    Insert-and-absorb: start with one group of everyone; for each distinguishable pair, split
    every group holding both into the group without one and the group without the other; drop
    any group inside another. Letters go to the groups in the order of their best member, so
    the best method always has ``a``.
    """
    pos = {name: i for i, name in enumerate(order)}
    groups: list[frozenset[str]] = [frozenset(order)] if order else []
    for pair in sorted(different, key=lambda p: sorted(pos[n] for n in p)):
        a, b = sorted(pair, key=pos.__getitem__)
        split: list[frozenset[str]] = []
        for g in groups:
            split += [g - {a}, g - {b}] if a in g and b in g else [g]
        groups = [g for g in dict.fromkeys(split) if g and not any(g < h for h in split)]
    groups.sort(key=lambda g: sorted(pos[n] for n in g))
    return {name: tuple(_letter(i) for i, g in enumerate(groups) if name in g) for name in order}
