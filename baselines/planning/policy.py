"""Distributed value functions (DVF) for multi-robot exploration, after Matignon, Jeanpierre and
Mouaddib (AAAI 2012).

Each robot solves, every step, an MDP on its own map by value iteration: states are its
known-free cells, actions stay and the 8 moves, the protocol's 10 % action failure is in the
transition, and the reward of a cell is the information gain of a scan from it. DVF couples the
robots through a repulsion: the robot's value at a state is reduced by each teammate's value
there, weighted by the probability that the teammate is there,

    V_i(s) = R(s) + gamma max_a sum_s' T(s, a, s') [V_i(s') - sum_j f Pr_j(s') V_j(s')],

which is plain value iteration on the reward R - f sum_j Pr_j V_j (same greedy action). V_j is
the value the robot computes for a teammate on its own map (the same MDP without repulsion) and
Pr_j spreads a teammate last seen k steps ago uniformly over the known-free cells it could have
reached in k moves. The robot then takes the greedy move on its value function.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

from benchmark.api.geometry import interior_table, offsets
from benchmark.api.planning import information_gain, nearest_frontier
from benchmark.api.policy import Action, Observation, RobotContext

from . import dvf  # numba kernels, cached on disk under the package's stable name

GAMMA = 0.5
"""Discount factor of the exploration MDP (see README for the choice)."""
REPULSION = 2.0
"""DVF weighting factor f of a teammate's value (0 turns DVF into independent value iteration)."""
P_FAIL = 0.1
"""Probability that a move is replaced by a random free neighbour: the protocol's p_act."""
TOL = 1e-6
"""Value iteration stops when no value changes by more than TOL of itself in a sweep."""
MAX_SWEEPS = 500
"""Hard cap on value-iteration sweeps per solve."""
PATIENCE = 2
"""Steps a robot may wait (stay on a cell with no gain while its map has gain) before it plans
one step without the repulsion: breaks standoffs of mutually repelled robots."""
MISSES = 3
"""Scans from a cell after which a cell its gain still counts is taken as hidden from it."""


@dataclass(frozen=True, slots=True)
class DVFParams:
    gamma: float = GAMMA
    repulsion: float = REPULSION
    p_fail: float = P_FAIL
    tol: float = TOL
    max_sweeps: int = MAX_SWEEPS
    misses: int = MISSES
    patience: int = PATIENCE


@dataclass(frozen=True, slots=True)
class Plan:
    """One solve on a robot's map, kept for tests and inspection."""

    gain: np.ndarray
    """float64[H, W]: information gain of a scan from each known-free cell (0 elsewhere)."""
    reward: np.ndarray
    """float64[H, W]: information gain minus the teammates' repulsion (0 off known-free cells)."""
    value: np.ndarray
    """float64[H, W]: the DVF value function."""
    q: np.ndarray
    """float64[9]: action values at the robot's cell (-inf for a move off known-free cells)."""
    sweeps: int
    """Value-iteration sweeps of the DVF solve."""
    reachable_gain: bool
    """Some cell the robot can reach over known-free cells has a positive gain."""


def solve(
    local_map: np.ndarray,
    position: tuple[int, int],
    teammates: list[tuple[tuple[int, int], int]],
    params: DVFParams,
    sensor_range: int = 4,
    hidden: np.ndarray | None = None,
) -> Plan:
    """The DVF plan at ``position``; ``teammates`` holds (last known cell, steps since) pairs.

    ``hidden[s, k]`` (bool[H*W, K], optional) marks the cell at sensor offset k from cell s as
    hidden from s: it is left out of the gain of s.
    """
    h, w = local_map.shape
    flat = np.ascontiguousarray(local_map, dtype=np.int8).ravel()
    nb = dvf.neighbour_table(flat, h, w, dvf.MOVE_DR, dvf.MOVE_DC)
    free = np.flatnonzero(flat == 0)
    gain = np.zeros(h * w, dtype=np.float64)
    cells = [(int(s // w), int(s % w)) for s in free]
    if cells:
        gain[free] = information_gain(local_map, cells, sensor_range)
    if hidden is not None:
        views = np.flatnonzero(hidden.any(axis=1) & (gain > 0))
        if views.size:
            gain[views] -= dvf.excluded_gain(flat, h, w, views, hidden, *_sensor(sensor_range))
    reward = gain
    if teammates and params.repulsion != 0.0:
        # A teammate's value on this robot's map: the same MDP, solved without repulsion.
        v_mate, _ = dvf.value_iteration(
            nb, gain, params.gamma, params.p_fail, params.tol, params.max_sweeps
        )
        spread = np.zeros(h * w, dtype=np.float64)
        for (r, c), k in teammates:
            spread += dvf.occupancy(nb, r * w + c, k)
        reward = gain - params.repulsion * spread * v_mate
    value, sweeps = dvf.value_iteration(
        nb, reward, params.gamma, params.p_fail, params.tol, params.max_sweeps
    )
    s = position[0] * w + position[1]
    q = dvf.action_values(s, value, nb, reward, params.gamma, params.p_fail)
    reachable = bool((gain[dvf.hop_distances(nb, s) >= 0] > 0).any())
    return Plan(
        gain.reshape(h, w), reward.reshape(h, w), value.reshape(h, w), q, int(sweeps), reachable
    )


@cache
def _sensor(radius: int) -> tuple[np.ndarray, ...]:
    """(offset rows, offset cols, interior start, interior rows, interior cols) of the sensor."""
    offs = offsets(radius)
    return (offs[:, 0].copy(), offs[:, 1].copy(), *interior_table(radius))


def greedy_move(q: np.ndarray) -> int:
    """The best action; values within 1e-9 (relative) of the best go to the first in TIE_ORDER."""
    best = float(q.max())
    for a in dvf.TIE_ORDER:
        if q[a] >= best - 1e-9 * abs(best):
            return int(a)
    return 0


class DVFExplorer:
    def __init__(self, ctx: RobotContext, params: DVFParams) -> None:
        self.robot = ctx.robot
        self.sensor_range = ctx.sensor_range
        self.params = params
        self.last_plan: Plan | None = None
        h, w = ctx.shape
        k = len(offsets(ctx.sensor_range))
        self.misses = np.zeros((h * w, k), dtype=np.int32)
        """Scans from each cell after which the cell at each sensor offset was still unknown."""
        self.waited = 0
        """Steps in a row this robot stayed on a cell with no gain while its map had gain."""

    def teammates(self, obs: Observation) -> list[tuple[tuple[int, int], int]]:
        """(last known cell, steps it may have moved since) of every teammate met so far."""
        out = []
        for j, (cell, seen) in enumerate(
            zip(obs.teammate_positions, obs.teammate_seen_at, strict=True)
        ):
            if j == self.robot or cell is None or seen < 0:
                continue
            # Seen after its move of step `seen`; by the end of this step it makes step - seen
            # more moves (1 when it was met in the last step: DVF's one-step Pr(s' | s_j)).
            out.append(((int(cell[0]), int(cell[1])), obs.step - seen))
        return out

    def note_scan(self, obs: Observation) -> None:
        """The robot scanned from its cell at the end of the last step: every cell the gain of
        that cell still counts was missed once more. A missed cell is a failed scan (10 %) or is
        hidden behind an unknown obstacle the map's gain model cannot see: Bresenham lines to
        different cells are not prefixes of one another, so a cell behind an unknown cell may be
        counted although it is blocked. After ``misses`` scans it is left out of that cell's gain,
        so no robot waits forever on a gain it cannot collect."""
        h, w = obs.local_map.shape
        s = obs.position[0] * w + obs.position[1]
        flat = np.ascontiguousarray(obs.local_map, dtype=np.int8).ravel()
        counted = dvf.counted_offsets(flat, h, w, s, *_sensor(self.sensor_range))
        self.misses[s, counted] += 1

    def act(self, obs: Observation) -> Action:
        self.note_scan(obs)
        hidden = self.misses >= self.params.misses
        # The MDP is stationary: a robot held back by a teammate's repulsion waits as if the
        # teammate stayed there forever, and robots that repel each other can all wait. After
        # `patience` such steps the robot plans one step without the repulsion.
        mates = self.teammates(obs) if self.waited < self.params.patience else []
        plan = solve(obs.local_map, obs.position, mates, self.params, self.sensor_range, hidden)
        self.last_plan = plan
        if not plan.reachable_gain:
            # Nothing left to gain where this robot can go: the value function is flat, so head
            # for the nearest frontier if one is left (there should be none), or stay.
            self.waited = 0
            goal = nearest_frontier(obs.local_map, obs.position)
            return Action.stay() if goal is None or goal == obs.position else Action.to(goal)
        move = greedy_move(plan.q)
        waiting = move == 0 and plan.gain[obs.position] == 0
        self.waited = self.waited + 1 if waiting else 0
        return Action(move=move)


def make_policy_with(**overrides: Any) -> Callable[[RobotContext], DVFExplorer]:
    """A factory with some :class:`DVFParams` changed, e.g. ``make_policy_with(repulsion=0.0)``."""
    params = DVFParams(**overrides)

    def factory(ctx: RobotContext) -> DVFExplorer:
        return DVFExplorer(ctx, params)

    return factory


def make_policy(ctx: RobotContext) -> DVFExplorer:
    return DVFExplorer(ctx, DVFParams())
