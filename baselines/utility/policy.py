"""Utility-based coordinated exploration (Burgard, Moors, Stachniss and Schneider, T-RO 2005).

Targets are the frontier cells of the robot's own map. A target's utility starts at the paper's
unit utility plus its expected information gain as a fraction of the map's cells (the unknown
cells a scan from it could reveal, the protocol's line-of-sight sensor model on the robot's own
map); a robot's cost for a target is its known-free path distance. The greedy assignment of the
paper's Algorithm 1 repeatedly takes the (robot, target) pair with the largest
``U(t) - beta * V(robot, t)``, then discounts every target t' visible from the assigned target:
``U(t') <- U(t') * (1 - P_SEEN)``.

Decentralized under protocol v1: every step, each robot runs the assignment on its own map for
itself and every teammate whose position it has ever learnt (at that last known position), and
follows its own assignment only. Teammates it has never met are left out. No messages are sent.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache

import numpy as np

from benchmark.api.geometry import interior_table
from benchmark.api.planning import frontier_distances, information_gain_at
from benchmark.api.policy import Action, Cell, Observation, RobotContext

from . import kernels  # numba, cached on disk under the package's stable name

BETA = 0.1
"""Weight of one move of path cost against the unit utility of a target (training sweep)."""
P_SEEN = 0.9
"""Probability that a target visible from an assigned target is seen from it: 1 - p_scan."""
MAX_AGE: int | None = None
"""Oldest teammate position (in steps) taken into the assignment; None: any known position."""


def assign(
    local_map: np.ndarray,
    robots: Sequence[tuple[int, Cell]],
    sensor_range: int,
    beta: float = BETA,
    p_seen: float = P_SEEN,
    until: int | None = None,
) -> dict[int, Cell]:
    """The paper's greedy assignment of frontier targets to ``robots`` ((id, cell) pairs).

    Returns each robot's target; a robot that reaches no frontier gets none. Targets may be
    shared (after the discount a target is still a candidate, as in the paper). Ties go to the
    smaller robot id, then the smaller target (row, col). With ``until`` a robot id, the loop
    stops once that robot has its target (the later rounds cannot change it).
    """
    order = sorted(robots)
    ids = [rid for rid, _ in order]
    rows, cols, cost = frontier_distances(local_map, [pos for _, pos in order])
    if rows.size == 0:
        return {}
    gain = information_gain_at(local_map, rows, cols, sensor_range)
    utility = 1.0 + gain / local_map.size
    stop = ids.index(until) if until in ids else -1
    target = kernels.greedy_assignment(
        np.ascontiguousarray(local_map, dtype=np.int8).ravel(),
        local_map.shape[1],
        rows,
        cols,
        cost,
        utility,
        beta,
        1.0 - p_seen,
        stop,
        _tables(sensor_range),
    )
    return {
        rid: (int(rows[t]), int(cols[t]))
        for rid, t in zip(ids, target.tolist(), strict=True)
        if t >= 0
    }


@cache
def _tables(radius: int) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    return (radius, *interior_table(radius))


def known_team(obs: Observation, max_age: int | None = MAX_AGE) -> list[tuple[int, Cell]]:
    """This robot and each teammate at its last known position, if known and recent enough."""
    team = [(obs.robot, obs.position)]
    for rid, (pos, seen_at) in enumerate(
        zip(obs.teammate_positions, obs.teammate_seen_at, strict=True)
    ):
        if rid == obs.robot or pos is None or seen_at < 0:
            continue
        if max_age is not None and obs.step - seen_at > max_age:
            continue
        if obs.local_map[pos] != 0:
            continue  # a path needs a known-free start (always true after a map exchange)
        team.append((rid, (int(pos[0]), int(pos[1]))))
    return team


class UtilityExploration:
    def __init__(
        self,
        ctx: RobotContext,
        beta: float = BETA,
        p_seen: float = P_SEEN,
        max_age: int | None = MAX_AGE,
    ) -> None:
        self.sensor_range = ctx.sensor_range
        self.beta, self.p_seen, self.max_age = beta, p_seen, max_age

    def act(self, obs: Observation) -> Action:
        team = known_team(obs, self.max_age)
        plan = assign(
            obs.local_map, team, self.sensor_range, self.beta, self.p_seen, until=obs.robot
        )
        target = plan.get(obs.robot)
        return Action.stay() if target is None else Action.to(target)


def make_policy(ctx: RobotContext) -> UtilityExploration:
    return UtilityExploration(ctx)
