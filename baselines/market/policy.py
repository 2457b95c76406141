"""Market-based exploration (Zlot, Stentz, Dias and Thayer, ICRA 2002), decentralized.

Goals are the reachable frontier cells of the robot's own map. A robot's bid for a goal is the
paper's profit, revenue minus cost: a revenue weight x the expected information gain of a scan
from the goal (unknown cells in sensor range and line of sight, on its own map) minus the
known-free path distance to it. Each step a robot announces its current goal and a few other
goals with its bids (one small JSON message). Robots that exchanged hold an auction round over the
bids they announced in the same step: the best bid wins a goal (ties to the lower robot id), goals
within a radius of a won goal count as the same goal, and a robot that lost takes its
next best bid. Every robot then heads for its most profitable goal that no teammate won or still
claims with a better bid. With no contact, a robot is a greedy profit maximiser.

Sections: parameters; messages; the auction round; the policy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from benchmark.api.planning import frontier_distances, information_gain_at, is_frontier
from benchmark.api.policy import Action, Cell, Observation, RobotContext

from . import kernels  # numba, cached on disk under the package's stable name

# ----------------------------------------------------------------------------------- parameters


@dataclass(frozen=True, slots=True)
class MarketConfig:
    """The method's parameters; ``README.md`` says where each value comes from."""

    revenue_weight: float = 0.05
    """Value of one expected newly observed cell, in moves of travel (revenue = weight x gain)."""
    same_goal_radius: int = 4
    """Goals at Chebyshev distance <= this count as the same goal (the sensor range r_s)."""
    claim_ttl: int = 10
    """A teammate's claim is forgotten this many steps after its last news."""
    n_bids: int = 5
    """Bids in a message: the current goal and up to n_bids - 1 other goals."""


Bid = tuple[Cell, float]
"""A goal and a robot's bid (profit) for it, rounded to 0.01 so every robot compares the same
numbers after a JSON round trip."""


# ------------------------------------------------------------------------------------- messages


def encode(bids: list[Bid]) -> dict[str, Any]:
    """The message: ``{"bids": [[row, col, profit], ...]}``, the current goal first."""
    return {"bids": [[r, c, b] for (r, c), b in bids]}


def decode(message: Any, shape: tuple[int, int], n_bids: int) -> list[Bid]:
    """A teammate's bids, or [] for anything that is not a well-formed market message."""
    if not isinstance(message, dict) or not isinstance(message.get("bids"), list):
        return []
    out: list[Bid] = []
    for item in message["bids"][:n_bids]:
        if (
            isinstance(item, list)
            and len(item) == 3
            and all(isinstance(v, int) and not isinstance(v, bool) for v in item[:2])
            and isinstance(item[2], int | float)
            and not isinstance(item[2], bool)
            and 0 <= item[0] < shape[0]
            and 0 <= item[1] < shape[1]
        ):
            out.append(((item[0], item[1]), float(item[2])))
    return out


# ---------------------------------------------------------------------------- the auction round


def same_goal(a: Cell, b: Cell, radius: int) -> bool:
    return max(abs(a[0] - b[0]), abs(a[1] - b[1])) <= radius


def clear(lists: dict[int, list[Bid]], radius: int) -> dict[int, Bid]:
    """One auction round: every (robot, goal, bid) in decreasing bid order (ties to the lower
    robot id, then the smaller cell) wins if the robot has no goal yet and no goal won so far is
    the same goal. Returns each winning robot's goal and bid."""
    entries = sorted((-bid, robot, cell) for robot, bids in lists.items() for cell, bid in bids)
    won: dict[int, Bid] = {}
    for neg_bid, robot, cell in entries:
        if robot in won or any(same_goal(cell, c, radius) for c, _ in won.values()):
            continue
        won[robot] = (cell, -neg_bid)
    return won


# ----------------------------------------------------------------------------------- the policy


class Market:
    def __init__(self, ctx: RobotContext, config: MarketConfig | None = None) -> None:
        self.config = cfg = config or MarketConfig()
        self.radius = cfg.same_goal_radius
        self.me = ctx.robot
        self.shape = ctx.shape
        self.sensor_range = ctx.sensor_range
        self.announced: list[Bid] = []
        """The bids this robot sent with its last action (what teammates received)."""
        self.claims: dict[int, tuple[Cell, float, int]] = {}
        """Teammate -> (goal, bid, step of the news): the goal it won, as far as we know."""

    def act(self, obs: Observation) -> Action:
        local = obs.local_map
        won_by_others, stale = self.auction(obs)
        rows, cols, dist = frontier_distances(local, [obs.position])
        reach = np.isfinite(dist[0])
        rows, cols = rows[reach], cols[reach]
        if rows.size == 0:
            self.announced = []
            return Action.stay()
        gains = information_gain_at(local, rows, cols, self.sensor_range)
        bids = np.round(self.config.revenue_weight * gains - dist[0, reach], 2)
        ranked = np.lexsort((cols, rows, -bids))  # best bid first, ties to the smaller cell

        chosen = self.choose(rows, cols, bids, ranked, won_by_others, stale)
        r, c, b = rows[chosen].tolist(), cols[chosen].tolist(), bids[chosen].tolist()
        self.announced = [((r[i], c[i]), b[i]) for i in range(len(chosen))]
        return Action.to(self.announced[0][0], message=encode(self.announced))

    def choose(
        self,
        rows: np.ndarray,
        cols: np.ndarray,
        bids: np.ndarray,
        ranked: np.ndarray,
        won_by_others: list[Cell],
        stale: list[tuple[int, Cell, float]],
    ) -> np.ndarray:
        """Indices of the goal, then the other goals to announce: the best goal no teammate won
        this round or still claims with a better bid (the best of all if every one is taken),
        then the next best of the same list, each apart from every goal chosen before it."""
        return kernels.choose(
            rows,
            cols,
            bids,
            ranked,
            np.array(won_by_others, dtype=np.int64).reshape(-1, 2),
            np.array([(j, *cell) for j, cell, _ in stale], dtype=np.int64).reshape(-1, 3),
            np.array([b for _, _, b in stale], dtype=np.float64),
            self.me,
            self.radius,
            self.config.n_bids,
        )

    def auction(self, obs: Observation) -> tuple[list[Cell], list[tuple[int, Cell, float]]]:
        """The auction round over the bids announced last step by us and by those who reached
        us, and the claims that still hold: (goals teammates won this round, older claims as
        (teammate, goal, bid))."""
        local = obs.local_map

        def still_open(cell: Cell) -> bool:
            # Unknown to us, or a frontier: a known cell that is no longer a frontier is done.
            return bool(local[cell] == -1 or is_frontier(local, cell))

        fresh = {
            j: decode(m, self.shape, self.config.n_bids)
            for j, m in obs.messages.items()
            if j != self.me
        }
        won_by_others: list[Cell] = []
        if fresh:
            # Bids of the same step, as sent: every robot of the round clears the same numbers.
            won = clear({**fresh, self.me: self.announced}, self.radius)
            for j in fresh:
                if j in won:
                    self.claims[j] = (won[j][0], won[j][1], obs.step)
                    won_by_others.append(won[j][0])
                else:
                    self.claims.pop(j, None)
        # Claims expire claim_ttl steps after their last news, or once their goal is explored.
        self.claims = {
            j: (cell, bid, at)
            for j, (cell, bid, at) in self.claims.items()
            if obs.step - at <= self.config.claim_ttl and still_open(cell)
        }
        stale = [(j, c, b) for j, (c, b, at) in self.claims.items() if at != obs.step]
        return won_by_others, stale


def make_policy(ctx: RobotContext) -> Market:
    return Market(ctx)
