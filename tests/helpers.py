"""Test helpers: hand-drawn maps, hand-built failure schedules, scripted policies and trajectories.

Everything here is deterministic by construction: a quiet schedule draws no failure at all, and a
test switches on exactly the failures it wants by writing into the schedule's arrays.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from benchmark.api.geometry import offsets
from benchmark.api.policy import Action, Cell, Observation, RobotContext, encode_message
from benchmark.api.protocol import Condition, Rules
from benchmark.sim.episode import EpisodeResult, EpisodeSpec, play, run_episode
from benchmark.sim.maps import from_text
from benchmark.sim.schedule import FailureSchedule
from benchmark.sim.trajectory import Trajectory
from benchmark.sim.world import World

QUIET = Condition("quiet", p_comm=0.0, p_scan=0.0, p_act=0.0)
"""No failure of any kind: make_schedule then draws all-False failure arrays."""


def grid(*rows: str) -> np.ndarray:
    """A map from text rows, ``.`` free and ``#`` obstacle."""
    return from_text("\n".join(rows))


def quiet_schedule(rules: Rules) -> FailureSchedule:
    """A schedule of ``rules.t_max`` steps with no failure; its arrays may be edited in place."""
    t, n = rules.t_max + 1, rules.n_robots
    k = len(offsets(rules.sensor_range))
    return FailureSchedule(
        act_fail=np.zeros((t, n), dtype=bool),
        act_choice=np.zeros((t, n), dtype=np.float64),
        scan_fail=np.zeros((t, n, k), dtype=bool),
        comm_fail=np.zeros((t, len(rules.pairs)), dtype=bool),
    )


def scan_index(dr: int, dc: int, radius: int = 4) -> int:
    """Index of sensor offset (dr, dc) in ``scan_fail``'s last axis: (dr+r)*(2r+1) + (dc+r)."""
    return (dr + radius) * (2 * radius + 1) + (dc + radius)


def pair_index(rules: Rules, i: int, j: int) -> int:
    """Index (and bit) of the pair of robots i < j in ``rules.pairs``."""
    return rules.pairs.index((i, j))


def as_action(a: Action | int) -> Action:
    return a if isinstance(a, Action) else Action(move=a)


class Scripted:
    """A policy that plays a fixed list of actions (move indices or Actions), then stays.

    Every observation it receives is kept in :attr:`seen`, for tests to inspect.
    """

    def __init__(self, script: Sequence[Action | int] = ()) -> None:
        self.script = [as_action(a) for a in script]
        self.seen: list[Observation] = []

    def act(self, obs: Observation) -> Action:
        self.seen.append(obs)
        i = len(self.seen) - 1
        return self.script[i] if i < len(self.script) else Action.stay()


class ScriptedTeam:
    """A :class:`benchmark.sim.episode.Team` of scripted policies, one script per robot."""

    def __init__(self, *scripts: Sequence[Action | int]) -> None:
        self.policies = [Scripted(s) for s in scripts]

    def act(self, robot: int, obs: Observation) -> Action:
        return self.policies[robot].act(obs)

    def factory(self, ctx: RobotContext) -> Scripted:
        """A policy factory for :func:`run_episode` that hands out this team's policies."""
        return self.policies[ctx.robot]


def play_scripted(
    world: World, *scripts: Sequence[Action | int]
) -> tuple[Trajectory, str | None, ScriptedTeam]:
    """Play ``world`` to its end with scripted robots; returns (trajectory, error, team)."""
    team = ScriptedTeam(*scripts)
    error = play(world, team)
    return world.trajectory(), error, team


def step(world: World, *actions: Action | int) -> None:
    """Play one step of ``world`` with these actions (one per robot), bypassing any policy."""
    acts = [as_action(a) for a in actions]
    limit = world.rules.message_bytes
    messages = [encode_message(a.message, limit, i, world.step + 1) for i, a in enumerate(acts)]
    world.play(acts, messages)


@dataclass(frozen=True, slots=True, eq=False)
class HandSpec(EpisodeSpec):
    """An episode spec whose schedule is given by hand instead of drawn from its seed."""

    fixed: FailureSchedule | None = None

    def schedule(self) -> FailureSchedule:
        assert self.fixed is not None
        return self.fixed


def run_scripted_episode(
    the_grid: np.ndarray,
    starts: Sequence[Cell],
    rules: Rules,
    scripts: Sequence[Sequence[Action | int]],
    schedule: FailureSchedule | None = None,
) -> tuple[EpisodeResult, ScriptedTeam]:
    """:func:`run_episode` with scripted robots and a hand-built (default: quiet) schedule."""
    team = ScriptedTeam(*scripts)
    seed = np.random.SeedSequence(0)
    spec = HandSpec(
        grid=the_grid,
        starts=tuple(starts),
        rules=rules,
        condition=QUIET,
        schedule_seed=seed,
        policy_seeds=tuple(np.random.SeedSequence(i) for i in range(rules.n_robots)),
        fixed=quiet_schedule(rules) if schedule is None else schedule,
    )
    return run_episode(team.factory, spec), team


def trajectory(
    positions: Sequence[Sequence[Cell]],
    known: Sequence[int],
    n_explorable: int,
    *,
    in_range: Sequence[int] | None = None,
    exchanged: Sequence[int] | None = None,
    attempt_failed: Sequence[int] | None = None,
    collisions: Sequence[Sequence[bool]] | None = None,
    act_failed: Sequence[Sequence[bool]] | None = None,
    goal_unreachable: Sequence[Sequence[bool]] | None = None,
    messages: Sequence[int] | None = None,
) -> Trajectory:
    """A hand-built trajectory: ``positions[t][i]`` is robot i's cell after step t."""
    pos = np.array(positions, dtype=np.int16)
    s, n = pos.shape[:2]

    def masks(v: Sequence[int] | None) -> np.ndarray:
        return np.zeros(s, dtype=np.uint32) if v is None else np.array(v, dtype=np.uint32)

    def flags(v: Sequence[Sequence[bool]] | None) -> np.ndarray:
        return np.zeros((s, n), dtype=bool) if v is None else np.array(v, dtype=bool)

    return Trajectory(
        positions=pos,
        known=np.array(known, dtype=np.int32),
        n_explorable=n_explorable,
        in_range=masks(in_range),
        exchanged=masks(exchanged),
        attempt_failed=masks(attempt_failed),
        collisions=flags(collisions),
        act_failed=flags(act_failed),
        goal_unreachable=flags(goal_unreachable),
        messages=np.zeros(s, dtype=np.int32) if messages is None else np.array(messages, np.int32),
    )
