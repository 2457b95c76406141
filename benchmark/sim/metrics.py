"""The metrics of one episode, computed from its recorded trajectory alone (never from the world).

Every metric is a pure function of a :class:`~benchmark.sim.trajectory.Trajectory` and the
:class:`~benchmark.api.protocol.Rules` it was played under (for the number of robot pairs the
bitmasks hold). Where the protocol leaves a detail open, the choice is stated on the field it
affects:

- Sums over steps run over every recorded step, 0 .. ``steps``: the exchange at placement (step 0)
  counts towards exchanges, messages and contact steps like any other step's.
- Distance is counted move by move: ``cardinal + sqrt(2) * diagonal``, from the recorded positions,
  so moves caused by action failure are included and a collision (the robot stays) costs nothing.
- ``objective`` and ``time_to`` follow the definitions given on their fields.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from pydantic import ConfigDict

from benchmark.api.protocol import Rules
from benchmark.sim.trajectory import Trajectory

OBJECTIVE_POINTS = 9000
"""Points t_k at which the thesis' equation 4 samples the interpolated curves."""
TIME_TO_TENTHS = tuple(range(2, 11))
"""Coverage levels of :attr:`EpisodeMetrics.time_to`, in tenths: 0.2, 0.3, ..., 1.0."""


@dataclass(frozen=True, slots=True)
class EpisodeMetrics:
    """The protocol's metrics of one episode."""

    # Run records validate this class with pydantic: an unknown field in a results file is an error.
    __pydantic_config__ = ConfigDict(extra="forbid")

    steps: int
    """The last step played: the step at which coverage reached 1, or T_max (or the step at which
    an episode stopped early on a policy error)."""
    completed: bool
    """Coverage reached 1: the team knows every explorable cell after the last step."""
    coverage: float
    """Final coverage, known explorable cells / explorable cells."""
    distance: float
    """Team distance: cardinal moves + sqrt(2) * diagonal moves, summed over robots and steps."""
    distance_per_robot: tuple[float, ...]
    """Each robot's distance, by robot id (the same formula, per robot)."""
    local_interactions: int
    """Times a pair comes into communication range: pair in range at step t, not at t-1; a pair in
    range at step 0 counts once. Pairs count separately (three robots meeting at once count 3)."""
    contact_steps: int
    """Sum over steps 0 .. ``steps`` of the number of pairs in range."""
    objective: float
    """The thesis' equation 4: sum over 9000 points t_k = linspace(1, steps, 9000) of
    E(t_k) / max(D(t_k), 1), with E the coverage in percent and D the team's cumulative distance,
    both linearly interpolated between integer steps 0 .. steps. An episode over at step 0 samples
    its one recorded step: the 9000 points all sit at t = 0. Not normalised by the number of
    points, as in the thesis."""
    coverage_curve: tuple[float, ...]
    """Coverage after each step 0 .. ``steps``."""
    time_to: dict[float, int | None]
    """Level -> first step with coverage >= level, for 0.2, 0.3, ..., 1.0 (None: never reached).
    Compared exactly on integers, ``known * 10 >= k * explorable``, so 2 of 10 cells reach 0.2."""
    collisions: int
    """Moves into an obstacle or off the map, team total (a replaced move never collides)."""
    collisions_per_robot: tuple[int, ...]
    """Collisions by robot id."""
    action_failures: int
    """Intended moves replaced by a random free neighbour (or by a stay where none was free)."""
    exchanges: int
    """Successful exchanges, one per pair and step (a pair swapping maps both ways counts once)."""
    exchanges_failed: int
    """Exchange attempts that drew a failure (and took both radios down), one per pair and step."""
    messages: int
    """Messages delivered: one per receiving robot and sender."""
    unreachable_goals: int
    """Goal actions the simulator found no known-free path to (played as stays), team total."""


def _pair_bits(masks: np.ndarray, n_pairs: int, name: str) -> np.ndarray:
    """bool[S, P] from uint32[S] pair bitmasks; rejects bits beyond the last pair."""
    masks = np.asarray(masks, dtype=np.uint64)
    if (masks >> np.uint64(n_pairs)).any():
        raise ValueError(f"trajectory.{name} has bits set beyond its {n_pairs} robot pairs")
    return ((masks[:, None] >> np.arange(n_pairs, dtype=np.uint64)) & np.uint64(1)).astype(bool)


def _moves(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """bool[S, N] masks of the cardinal and diagonal moves ending at each step (row 0 all False)."""
    pos = positions.astype(np.int64)
    delta = np.abs(np.diff(pos, axis=0, prepend=pos[:1]))
    if (delta > 1).any():
        raise ValueError("trajectory.positions jumps more than one cell in a step")
    size = delta.sum(axis=2)
    return size == 1, size == 2


def step_distances(positions: np.ndarray) -> np.ndarray:
    """float64[S, N]: the distance each robot moved at step t (1 cardinal, sqrt 2 diagonal)."""
    cardinal, diagonal = _moves(positions)
    return cardinal * 1.0 + diagonal * math.sqrt(2.0)


def _objective(known_pct: np.ndarray, distance: np.ndarray) -> float:
    steps = len(known_pct) - 1
    t = np.linspace(1.0, steps, OBJECTIVE_POINTS) if steps else np.zeros(OBJECTIVE_POINTS)
    grid = np.arange(steps + 1, dtype=np.float64)
    e = np.interp(t, grid, known_pct)
    d = np.maximum(np.interp(t, grid, distance), 1.0)
    return float(np.sum(e / d))


def episode_metrics(traj: Trajectory, rules: Rules) -> EpisodeMetrics:
    """The metrics of one recorded episode; ``rules`` are those it was played under."""
    if traj.n_robots != rules.n_robots:
        raise ValueError(f"trajectory has {traj.n_robots} robots, rules say {rules.n_robots}")
    n_pairs = len(rules.pairs)
    known = traj.known.astype(np.int64)
    total = int(traj.n_explorable)

    cardinal, diagonal = _moves(traj.positions)
    sqrt2 = math.sqrt(2.0)
    per_robot = cardinal.sum(axis=0) + sqrt2 * diagonal.sum(axis=0)
    cumulative = np.cumsum(cardinal.sum(axis=1) + sqrt2 * diagonal.sum(axis=1))

    in_range = _pair_bits(traj.in_range, n_pairs, "in_range")
    before = np.vstack([np.zeros((1, n_pairs), dtype=bool), in_range[:-1]])
    exchanged = _pair_bits(traj.exchanged, n_pairs, "exchanged")
    failed = _pair_bits(traj.attempt_failed, n_pairs, "attempt_failed")

    if (np.diff(known) < 0).any():
        raise ValueError("trajectory.known decreases: the team never forgets a cell")
    # known only grows, so the first step reaching each level is a sorted search for the least
    # integer count that reaches it: known * 10 >= k * total  <=>  known >= ceil(k * total / 10).
    needed = [-(-k * total // 10) for k in TIME_TO_TENTHS]
    first = np.searchsorted(known, needed, side="left").tolist()
    time_to = {
        k / 10: (step if step < len(known) else None)
        for k, step in zip(TIME_TO_TENTHS, first, strict=True)
    }

    collisions = traj.collisions.sum(axis=0)
    return EpisodeMetrics(
        steps=traj.steps,
        completed=bool(known[-1] == total),
        coverage=float(known[-1] / total),
        distance=float(cardinal.sum() + sqrt2 * diagonal.sum()),
        distance_per_robot=tuple(per_robot.tolist()),
        local_interactions=int((in_range & ~before).sum()),
        contact_steps=int(in_range.sum()),
        objective=_objective(100.0 * known / total, cumulative),
        coverage_curve=tuple((known / total).tolist()),
        time_to=time_to,
        collisions=int(collisions.sum()),
        collisions_per_robot=tuple(collisions.tolist()),
        action_failures=int(traj.act_failed.sum()),
        exchanges=int(exchanged.sum()),
        exchanges_failed=int(failed.sum()),
        messages=int(traj.messages.sum()),
        unreachable_goals=int(traj.goal_unreachable.sum()),
    )


def metrics_dict(m: EpisodeMetrics) -> dict[str, Any]:
    """The metrics as plain JSON values: tuples become lists, ``time_to`` keys strings ("0.2")."""
    out: dict[str, Any] = {}
    for field in fields(m):
        value = getattr(m, field.name)
        if isinstance(value, tuple):
            value = list(value)
        elif isinstance(value, dict):
            value = {str(level): step for level, step in value.items()}
        out[field.name] = value
    return out
