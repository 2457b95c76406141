"""The conformance check's items and how each is judged from the episodes played: the item
names, :class:`CheckItem`, the episode, isolation and determinism verdicts, and
:func:`first_difference` (see :mod:`benchmark.harness.conformance`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from benchmark.sim.episode import EpisodeResult, EpisodeSpec
from benchmark.sim.trajectory import Trajectory

MANIFEST = "manifest"
FILES = "files"
ENTRY_POINT = "entry point"
EPISODE = "episode"
ISOLATION = "isolation"
DETERMINISM = "determinism"
ITEMS = (MANIFEST, FILES, ENTRY_POINT, EPISODE, ISOLATION, DETERMINISM)
"""The names of the check's items, in the order they run."""


@dataclass(frozen=True)
class CheckItem:
    name: str
    """One of :data:`ITEMS`."""
    ok: bool
    detail: str
    """What was checked and found; on a failure, what is wrong and where (file, field, robot,
    step)."""


def episode_item(first: EpisodeSpec, a: EpisodeResult) -> CheckItem:
    if a.error is None:
        steps = a.trajectory.steps
        return CheckItem(EPISODE, True, f"{first.label}: {steps} steps, every action valid")
    return CheckItem(EPISODE, False, f"{first.label}: {a.error}")


Pair = tuple[EpisodeSpec | None, EpisodeResult | None, EpisodeResult | None]


def determinism_item(pairs: list[Pair]) -> CheckItem:
    nondeterministic = []
    for spec, one, two in pairs:
        if spec is not None and one is not None and two is not None:
            problem = _compare(one, two)
            if problem is not None:
                nondeterministic.append(f"{spec.label}: two runs with the same seeds {problem}")
    if nondeterministic:
        return CheckItem(
            DETERMINISM,
            False,
            "; ".join(nondeterministic)
            + ". Draw every random choice from ctx.rng (never the random module, np.random or "
            "the clock) and keep no state from one episode to the next",
        )
    n = sum(spec is not None for spec, _, _ in pairs)
    return CheckItem(
        DETERMINISM, True, f"{n} episode(s), each played twice with identical trajectories"
    )


def isolation_item(
    first: EpisodeSpec,
    together: EpisodeResult,
    together_again: EpisodeResult,
    isolated: EpisodeResult,
    how: str,
) -> CheckItem:
    """Item 5: ``together`` (twice) is the team in one process, ``isolated`` each policy in a
    process of its own, as ``how`` says."""
    a, iso = together, isolated
    if iso.error is not None and iso.error != a.error:
        return CheckItem(ISOLATION, False, f"{first.label}, isolated: {iso.error}")
    if (problem := _compare(a, iso)) is not None:
        cause = (
            "the policy is not deterministic even in one process (see determinism)"
            if _compare(a, together_again) is not None
            else "the policy depends on state shared between robots in one process (module "
            "globals, class attributes) or on its caller; robots may share only messages"
        )
        return CheckItem(
            ISOLATION, False, f"{first.label}: in-process and isolated runs {problem}: {cause}"
        )
    if iso.error is not None:
        return CheckItem(
            ISOLATION, False, f"{first.label}, isolated: failed as in-process: {iso.error}"
        )
    return CheckItem(
        ISOLATION,
        True,
        f"{first.label}: trajectory {iso.trajectory.digest()[:12]} identical with the team in "
        f"one process and with {how}",
    )


def _compare(one: EpisodeResult, two: EpisodeResult) -> str | None:
    """None if two results of one episode are identical, else how they first differ."""
    if one.error != two.error:
        return f"ended differently ({one.error or 'no error'} / {two.error or 'no error'})"
    da, db = one.trajectory.digest(), two.trajectory.digest()
    if da == db:
        return None
    where = first_difference(one.trajectory, two.trajectory)
    return f"gave trajectories {da[:12]} and {db[:12]} ({where})"


def first_difference(a: Trajectory, b: Trajectory) -> str:
    """Where two trajectories of one episode first part: the robot and the step."""
    steps = min(len(a.known), len(b.known))
    pa, pb = a.positions[:steps], b.positions[:steps]
    moved = np.argwhere((pa != pb).any(axis=2))
    if len(moved):
        t, robot = (int(v) for v in moved[0])
        return (
            f"first difference: robot {robot} at step {t}, at {tuple(pa[t, robot].tolist())} "
            f"in one and {tuple(pb[t, robot].tolist())} in the other"
        )
    for name in ("messages", "goal_unreachable", "known", "exchanged"):
        va, vb = getattr(a, name)[:steps], getattr(b, name)[:steps]
        rows = np.argwhere(va != vb)
        if len(rows):
            return f"first difference: {name} at step {int(rows[0][0])}"
    if a.steps != b.steps:
        return f"one ended at step {a.steps}, the other at step {b.steps}"
    return "the trajectories differ"
