"""Running one episode: a team of policies in a world, from placement to the end."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from time import monotonic
from typing import Any, Protocol

import numpy as np

from benchmark.api.policy import (
    Action,
    Cell,
    Observation,
    PolicyError,
    PolicyFactory,
    RobotContext,
    check_action,
    describe,
    encode_message,
)
from benchmark.api.protocol import Condition, Rules
from benchmark.sim.extras import EpisodeExtras
from benchmark.sim.schedule import FailureSchedule, make_schedule
from benchmark.sim.trajectory import Trajectory
from benchmark.sim.watchdog import DecisionTimeout, DecisionTimer, InterruptWatch
from benchmark.sim.world import World


class ScheduleDriftError(RuntimeError):
    """A failure schedule no longer matches the digest its frozen dataset recorded."""


@dataclass(frozen=True, slots=True, eq=False)
class EpisodeSpec:
    """Everything that fixes an episode, apart from the method."""

    grid: np.ndarray
    starts: tuple[Cell, ...]
    rules: Rules
    condition: Condition
    schedule_seed: np.random.SeedSequence
    policy_seeds: tuple[np.random.SeedSequence, ...]
    sight: np.ndarray | None = None
    """Optional precomputed line-of-sight table of ``grid``, shared by a map's episodes."""
    schedule_digest: str | None = None
    """The digest a frozen dataset recorded for this episode's schedule: drift is an error."""
    label: str = "episode"
    """A readable name for messages, e.g. ``test/003/comm-80/top-left/1``."""
    dataset: str | None = None
    """The id of the frozen dataset the episode comes from, told to the robots."""

    def schedule(self) -> FailureSchedule:
        """The episode's failure schedule, checked against the recorded digest if there is one."""
        schedule = make_schedule(self.schedule_seed, self.rules, self.condition)
        if self.schedule_digest is not None and schedule.digest() != self.schedule_digest:
            raise ScheduleDriftError(
                f"{self.label}: the failure schedule drawn now has digest {schedule.digest()}, "
                f"the dataset recorded {self.schedule_digest}; the generator or numpy changed, "
                "so results would not be comparable"
            )
        return schedule


@dataclass(frozen=True, slots=True, eq=False)
class EpisodeResult:
    trajectory: Trajectory
    error: str | None = None
    """Why the episode was stopped early (a policy broke the interface), or None."""
    final_maps: np.ndarray | None = None
    """With ``record_maps``: every robot's own map at the end, int8[N, H, W]."""
    known_frames: np.ndarray | None = None
    """With ``record_maps``: the team's known cells after each step, bool[S, H, W]."""
    extras: EpisodeExtras | None = None
    """With ``record_maps``: goals, messages and every robot's map per step, for figures."""


def make_world(spec: EpisodeSpec, record_maps: bool = False) -> World:
    return World(spec.grid, spec.starts, spec.rules, spec.schedule(), spec.sight, record_maps)


def finish(world: World, error: str | None, record_maps: bool) -> EpisodeResult:
    if not record_maps:
        return EpisodeResult(world.trajectory(), error)
    maps, known = world.replay_maps()
    return EpisodeResult(world.trajectory(), error, maps, known, world.replay_extras())


def robot_contexts(spec: EpisodeSpec) -> list[RobotContext]:
    """One context per robot, each with its own generator seeded from the episode."""
    h, w = spec.grid.shape
    rules = spec.rules
    return [
        RobotContext(
            robot=robot,
            n_robots=rules.n_robots,
            shape=(int(h), int(w)),
            sensor_range=rules.sensor_range,
            comm_range=rules.comm_range,
            t_max=rules.t_max,
            rng=np.random.Generator(np.random.PCG64(seed)),
            dataset=spec.dataset,
        )
        for robot, seed in enumerate(spec.policy_seeds)
    ]


class Team(Protocol):
    """Where the policies live: in this process, or each in a process of its own."""

    def act(self, robot: int, obs: Observation) -> object: ...


class InProcessTeam:
    """Policies called directly: fast, for trusted code (see :mod:`benchmark.harness.isolation`).

    With a ``timer``, every call (the factory's too) runs under its per-decision time limit.
    """

    def __init__(
        self, factory: PolicyFactory, spec: EpisodeSpec, timer: DecisionTimer | None = None
    ) -> None:
        self.timer = timer
        self.policies = [self._timed(factory, ctx) for ctx in robot_contexts(spec)]
        self._acts = [p.act for p in self.policies]
        if timer is not None:
            self.act = self._timed_act  # type: ignore[method-assign]

    def _timed(self, call: Callable[[Any], Any], arg: Any) -> Any:
        if self.timer is None:
            return call(arg)
        self.timer.arm()
        deadline = self.timer.deadline
        try:
            answer = call(arg)
        finally:
            self.timer.disarm()
        self.timer.refuse_late(deadline)
        return answer

    def act(self, robot: int, obs: Observation) -> object:
        return self._acts[robot](obs)

    def _timed_act(self, robot: int, obs: Observation) -> object:
        timer = self.timer
        assert timer is not None
        deadline = timer.deadline = monotonic() + timer.limit  # inlined arm(): runs every decision
        try:
            answer = self._acts[robot](obs)
        finally:
            timer.deadline = 0.0
        if monotonic() > deadline:  # the policy swallowed the timeout and answered late
            timer.refuse_late(deadline)
        return answer


OWN_INTERRUPT = "of its own (no Ctrl-C was pressed)"
"""Said of a ``KeyboardInterrupt`` a policy raised without a user's Ctrl-C."""


def play(world: World, team: Team, interrupts: InterruptWatch | None = None) -> str | None:
    """Play ``world`` to its end; returns why a policy broke the interface, or None.

    With ``interrupts`` (entered by the caller), a ``KeyboardInterrupt`` that a policy raised
    itself fails the episode like any other exception, while a user's Ctrl-C still propagates,
    even one the policy caught; without it every ``KeyboardInterrupt`` propagates.
    """
    shape = world.shape
    limit = world.rules.message_bytes
    robots = range(world.rules.n_robots)
    while not world.done:
        step = world.step + 1
        actions: list[Action] = []
        messages: list[str | None] = []
        try:
            for robot in robots:
                try:
                    raw = team.act(robot, world.observe(robot))
                except PolicyError:
                    raise
                except DecisionTimeout as exc:
                    raise PolicyError(robot, step, str(exc)) from exc
                except KeyboardInterrupt as exc:
                    if interrupts is None or interrupts.real:
                        raise
                    reason = f"act() raised {describe(exc)} {OWN_INTERRUPT}"
                    raise PolicyError(robot, step, reason) from exc
                except (Exception, SystemExit) as exc:  # a policy's exit ends its episode only
                    raise PolicyError(robot, step, f"act() raised {describe(exc)}") from exc
                action = check_action(raw, shape, robot, step)
                actions.append(action)
                messages.append(encode_message(action.message, limit, robot, step))
        except PolicyError as exc:
            _unless_interrupted(interrupts)  # a Ctrl-C the policy turned into another error
            return str(exc)
        _unless_interrupted(interrupts)  # a Ctrl-C the policy swallowed
        world.play(actions, messages)
    return None


def _unless_interrupted(interrupts: InterruptWatch | None) -> None:
    if interrupts is not None and interrupts.real:
        raise KeyboardInterrupt


def run_episode(
    factory: PolicyFactory,
    spec: EpisodeSpec,
    record_maps: bool = False,
    timer: DecisionTimer | None = None,
) -> EpisodeResult:
    """Play one episode in-process; a policy that breaks the interface ends it with an error.

    ``record_maps`` also returns the robots' final maps, the team's known area per step and the
    :class:`~benchmark.sim.extras.EpisodeExtras` (goals, messages, each robot's map per step);
    ``timer`` (entered by the caller) bounds every decision. A ``KeyboardInterrupt`` that the
    factory or a policy raises itself fails the episode; a user's Ctrl-C (SIGINT) propagates.
    """
    world = make_world(spec, record_maps)
    with InterruptWatch() as interrupts:
        try:
            team = InProcessTeam(factory, spec, timer)
        except KeyboardInterrupt as exc:
            if interrupts.real:
                raise
            return finish(world, f"policy factory raised {describe(exc)} {OWN_INTERRUPT}",
                          record_maps)  # fmt: skip
        except (Exception, SystemExit) as exc:
            _unless_interrupted(interrupts)
            return finish(world, f"policy factory raised {describe(exc)}", record_maps)
        _unless_interrupted(interrupts)
        error = play(world, team, interrupts)
    return finish(world, error, record_maps)
