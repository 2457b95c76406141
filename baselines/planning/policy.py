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

from benchmark.api import search
from benchmark.api.geometry import interior_table, offsets
from benchmark.api.planning import nearest_frontier
from benchmark.api.policy import Action, Observation, RobotContext

from . import dvf, warm_start  # numba kernels, cached on disk under the package's stable name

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
FORGET = 10
"""Steps out of contact after which a teammate no longer repels (since 1.2.0): its spread then
covers most of the robot's known map, a faint uniform tax that changes every state's reward at
every step, which is where most of 1.1.0's backups went."""


@dataclass(frozen=True, slots=True)
class DVFParams:
    gamma: float = GAMMA
    repulsion: float = REPULSION
    p_fail: float = P_FAIL
    tol: float = TOL
    max_sweeps: int = MAX_SWEEPS
    misses: int = MISSES
    patience: int = PATIENCE
    forget: int = FORGET


@dataclass(frozen=True, slots=True)
class Plan:
    """One solve on a robot's map, kept for tests and inspection; the per-state arrays are
    indexed by state number (``states[i]`` is the flat cell of state ``i``)."""

    shape: tuple[int, int]
    states: np.ndarray
    """int64[S]: the known-free cells, in increasing flat index (the MDP's states)."""
    state_gain: np.ndarray
    """float64[S]: information gain of a scan from each state."""
    state_reward: np.ndarray
    """float64[S]: information gain minus the teammates' repulsion."""
    state_value: np.ndarray
    """float64[S]: the DVF value function."""
    q: np.ndarray
    """float64[9]: action values at the robot's cell (-inf for a move off known-free cells)."""
    backups: int
    """Bellman backups of the DVF solve (one per state per sweep, were it swept)."""
    reachable_gain: bool
    """Some cell the robot can reach over known-free cells has a positive gain."""
    gain_here: float
    """The gain of a scan from the robot's own cell."""

    def _on_map(self, per_state: np.ndarray) -> np.ndarray:
        out = np.zeros(self.shape[0] * self.shape[1], dtype=np.float64)
        out[self.states] = per_state
        return out.reshape(self.shape)

    @property
    def gain(self) -> np.ndarray:
        """float64[H, W]: ``state_gain`` on the map (0 off known-free cells)."""
        return self._on_map(self.state_gain)

    @property
    def reward(self) -> np.ndarray:
        return self._on_map(self.state_reward)

    @property
    def value(self) -> np.ndarray:
        return self._on_map(self.state_value)


class GainMap:
    """The information gain of a scan from every cell of one robot's map, kept up to date
    between decisions: only cells within sensor range of a cell that changed are recomputed
    (a scan from a cell reads nothing farther), so a step that revealed a few cells costs a few
    hundred gain evaluations, not one per known-free cell. The values are exactly those of
    ``information_gain`` on the whole map."""

    def __init__(self, shape: tuple[int, int], sensor_range: int) -> None:
        self.shape, self.sensor_range = shape, sensor_range
        self.known = np.full(shape[0] * shape[1], -1, dtype=np.int8)
        """The map the gains are for (all unknown: every gain 0 until a cell is known free)."""
        self.gain = np.zeros(shape[0] * shape[1], dtype=np.float64)

    def update(self, flat: np.ndarray) -> np.ndarray:
        """float64[H*W]: the gain on map ``flat`` (0 off known-free cells)."""
        h, w = self.shape
        stale = dvf.stale_views(flat, self.known, h, w, self.sensor_range)
        free = stale[flat[stale] == 0]
        self.gain[stale] = 0.0
        if free.size:
            self.gain[free] = search.information_gain(flat, h, w, free, *_sensor(self.sensor_range))
        return self.gain


class Misses:
    """Per (viewpoint cell, sensor offset): the scans from the viewpoint after which the cell
    at that offset was still unknown though its gain counted it; ``limit`` of them hide it."""

    def __init__(self, shape: tuple[int, int], sensor_range: int, limit: int) -> None:
        self.counts = np.zeros((shape[0] * shape[1], len(offsets(sensor_range))), dtype=np.int32)
        self.limit = limit
        self.any_hidden = np.zeros(shape[0] * shape[1], dtype=np.bool_)
        """Viewpoints with at least one hidden cell (kept so a decision need not scan counts)."""

    def add(self, cell: int, counted: np.ndarray) -> None:
        self.counts[cell, counted] += 1
        self.any_hidden[cell] = bool((self.counts[cell] >= self.limit).any())


class WarmMDP:
    """One robot's last solve of one MDP (the one it acts on, or its teammates'), which starts
    the next: consecutive maps differ in a few cells, so most values are already right."""

    def __init__(self, shape: tuple[int, int], params: DVFParams) -> None:
        n = shape[0] * shape[1]
        self.params = params
        self.was_state = np.zeros(n, dtype=np.bool_)
        self.value = np.zeros(n, dtype=np.float64)
        self.reward = np.zeros(n, dtype=np.float64)

    def solve(
        self, states: np.ndarray, nb: np.ndarray, lists: tuple[np.ndarray, np.ndarray],
        reward: np.ndarray,
    ) -> tuple[np.ndarray, int]:  # fmt: skip
        """(V, backups) of the MDP with these states (move table ``nb``, neighbour lists
        ``lists``: :func:`dvf.neighbour_lists`) and rewards."""
        p = self.params
        v0, seeds = warm_start.carry_over(
            states, self.was_state, self.value, self.reward, reward, nb, p.gamma, p.p_fail, p.tol
        )
        cap = p.max_sweeps * states.size
        v, backups = dvf.value_iteration_from(
            *lists, reward, v0, seeds, p.gamma, p.p_fail, p.tol, cap
        )
        warm_start.remember(states, v, reward, self.was_state, self.value, self.reward)
        return v, int(backups)


def solve(
    local_map: np.ndarray,
    position: tuple[int, int],
    teammates: list[tuple[tuple[int, int], int]],
    params: DVFParams,
    sensor_range: int = 4,
    misses: Misses | None = None,
    gains: GainMap | None = None,
    warm: tuple[WarmMDP, WarmMDP] | None = None,
) -> Plan:
    """The DVF plan at ``position``; ``teammates`` holds (last known cell, steps since) pairs.

    ``misses`` (optional) says which cells are hidden from which viewpoints: they are left out
    of those viewpoints' gain. ``gains`` carries a robot's gains from its last decision (a fresh
    :class:`GainMap` computes them all).
    """
    h, w = local_map.shape
    flat = np.ascontiguousarray(local_map, dtype=np.int8).ravel()
    index, states, nb = dvf.state_graph(flat, h, w, dvf.MOVE_DR, dvf.MOVE_DC)
    lists = dvf.neighbour_lists(nb)
    gain = (gains or GainMap((h, w), sensor_range)).update(flat)[states]
    if misses is not None:
        views = np.flatnonzero(misses.any_hidden[states] & (gain > 0))
        if views.size:
            gain[views] -= dvf.excluded_gain(
                flat, h, w, states[views], misses.counts, misses.limit, *_sensor(sensor_range)
            )
    mates_mdp, own_mdp = warm or (WarmMDP((h, w), params), WarmMDP((h, w), params))
    reward = gain
    if teammates and params.repulsion != 0.0:
        # A teammate's value on this robot's map: the same MDP, solved without repulsion.
        v_mate, _ = mates_mdp.solve(states, nb, lists, gain)
        spread = np.zeros(states.size, dtype=np.float64)
        for (r, c), k in teammates:
            # A teammate last seen on a cell this map does not know free repels nowhere.
            if (i := index[r * w + c]) >= 0:
                spread += dvf.occupancy(nb, i, k)
        reward = gain - params.repulsion * spread * v_mate
    value, backups = own_mdp.solve(states, nb, lists, reward)
    here = index[position[0] * w + position[1]]
    if here < 0:  # not a state (never on the protocol's maps): no move and nothing reachable
        q = np.full(9, -np.inf)
        q[0] = 0.0
        return Plan((h, w), states, gain, reward, value, q, backups, False, 0.0)
    q = dvf.action_values(here, value, nb, reward, params.gamma, params.p_fail)
    reachable = bool(dvf.reaches_gain(nb, here, gain))
    return Plan((h, w), states, gain, reward, value, q, backups, reachable, float(gain[here]))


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
        self.misses = Misses(ctx.shape, ctx.sensor_range, params.misses)
        self.gains = GainMap(ctx.shape, ctx.sensor_range)
        self.warm = (WarmMDP(ctx.shape, params), WarmMDP(ctx.shape, params))
        self.waited = 0
        """Steps in a row this robot stayed on a cell with no gain while its map had gain."""

    def teammates(self, obs: Observation) -> list[tuple[tuple[int, int], int]]:
        """(last known cell, steps it may have moved since) of every teammate met in the last
        ``forget`` steps."""
        out = []
        for j, (cell, seen) in enumerate(
            zip(obs.teammate_positions, obs.teammate_seen_at, strict=True)
        ):
            if j == self.robot or cell is None or seen < 0:
                continue
            # Seen after its move of step `seen`; by the end of this step it makes step - seen
            # more moves (1 when it was met in the last step: DVF's one-step Pr(s' | s_j)).
            moves = obs.step - seen
            if moves <= self.params.forget:
                out.append(((int(cell[0]), int(cell[1])), moves))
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
        self.misses.add(s, dvf.counted_offsets(flat, h, w, s, *_sensor(self.sensor_range)))

    def act(self, obs: Observation) -> Action:
        self.note_scan(obs)
        # The MDP is stationary: a robot held back by a teammate's repulsion waits as if the
        # teammate stayed there forever, and robots that repel each other can all wait. After
        # `patience` such steps the robot plans one step without the repulsion.
        mates = self.teammates(obs) if self.waited < self.params.patience else []
        plan = solve(
            obs.local_map, obs.position, mates, self.params, self.sensor_range,
            self.misses, self.gains, self.warm,
        )  # fmt: skip
        self.last_plan = plan
        if not plan.reachable_gain:
            # Nothing left to gain where this robot can go: the value function is flat, so head
            # for the nearest frontier if one is left (there should be none), or stay.
            self.waited = 0
            goal = nearest_frontier(obs.local_map, obs.position)
            return Action.stay() if goal is None or goal == obs.position else Action.to(goal)
        move = greedy_move(plan.q)
        waiting = move == 0 and plan.gain_here == 0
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
