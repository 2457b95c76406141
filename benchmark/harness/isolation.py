"""Policies in sandboxes of their own: the boundary for code that is not trusted.

Each robot's policy runs in a bubblewrap sandbox (:mod:`benchmark.harness.sandbox`) served by
:mod:`benchmark.harness.policy_host`, which forks a fresh process for every episode. The runner
owns the episode: it gives each episode's process a socket of its own (the process never holds
the sandbox's control socket), reads every answer within a deadline, a size cap and a nesting
limit (:mod:`benchmark.harness.channel`), and when the episode is over tells the policy host to
kill every process of the sandbox and empty its writable places; a host that does not confirm
in time (:data:`~benchmark.harness.robot_sandbox.END_TIMEOUT_S`) has its whole sandbox killed,
and the episode fails (:mod:`benchmark.harness.robot_sandbox` holds one robot's). The simulator's
process reads answers as JSON text, never pickles, so a hostile policy cannot run code here.
What a policy prints is kept per episode (capped) instead of reaching the terminal. Where no
sandbox can be built, an :class:`IsolatedRunner` refuses to start; it never falls back to
weaker isolation.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.api.policy import Action, Observation, PolicyError, RobotContext
from benchmark.harness import channel
from benchmark.harness.channel import ChannelError
from benchmark.harness.robot_sandbox import END_TIMEOUT_S, LateAnswer, RobotSandbox
from benchmark.harness.sandbox import Limits, require_sandbox
from benchmark.harness.sandbox_files import numba_seed, seed_caches, stage_submission
from benchmark.harness.submission import digest_files
from benchmark.harness.warm_up import has_own_kernels, python_code, warm_up_spec
from benchmark.sim.episode import (
    EpisodeResult,
    EpisodeSpec,
    finish,
    make_world,
    play,
    robot_contexts,
)
from benchmark.sim.world import World

SETUP_TIMEOUT_S = 120.0
"""Default bound on starting a sandbox and on building one robot's policy for an episode."""

KERNEL_WORDS = ("planning", "frontier", "path_distances", "information_gain", "numba",
                "benchmark.dme_drl", "benchmark.mappo")  # fmt: skip
"""Words in a submission's code that say it calls the public kernels (or builds on a package
that does)."""

STALLED_EPISODES = 2
"""Episodes in a row in which a robot's policy was not built in time before a run stops."""


class PolicyStalled(RuntimeError):
    """A robot's policy could not be built in time in several episodes in a row: the run stops
    instead of waiting out the setup timeout in every remaining episode."""


def _context_fields(
    ctx: RobotContext, seed: np.random.SeedSequence, training_run: int | None
) -> dict[str, Any]:
    return {
        "robot": ctx.robot,
        "n_robots": ctx.n_robots,
        "shape": ctx.shape,
        "sensor_range": ctx.sensor_range,
        "comm_range": ctx.comm_range,
        "t_max": ctx.t_max,
        "dataset": ctx.dataset,
        "training_run": training_run,
        "seed": seed,
    }


def obs_fields(obs: Observation) -> tuple:
    """An observation as the tuple a policy process rebuilds it from (plain, picklable)."""
    return (
        obs.robot,
        obs.step,
        obs.position,
        obs.local_map,
        obs.teammate_positions,
        obs.teammate_seen_at,
        dict(obs.messages),
        obs.exchanged_with,
        obs.goal_unreachable,
    )


class IsolatedRunner:
    """Runs episodes with every robot's policy in a sandbox of its own; reuse it across episodes.

    ``decision_timeout`` bounds each ``act()`` call, ``setup_timeout`` starting a sandbox and
    building a policy, ``memory_bytes`` (and ``limits``) each robot's sandbox. A sandbox that
    hangs, dies, overruns or answers nonsense is stopped, the episode is recorded as failed, and
    a fresh sandbox serves the next one. ``outputs`` holds, after each episode, what each robot's
    policy printed (at most ``output_bytes``, then a truncation marker). ``training_run`` is
    told to every robot (``RobotContext.training_run``). Raises :class:`SandboxUnavailable`
    where no sandbox can be built, and :class:`PolicyStalled` from :meth:`run` when a policy
    was not built in time in :data:`STALLED_EPISODES` episodes in a row.
    """

    def __init__(
        self,
        folder: Path,
        entry_point: str,
        decision_timeout: float = 5.0,
        memory_bytes: int | None = 4 << 30,
        setup_timeout: float = SETUP_TIMEOUT_S,
        limits: Limits | None = None,
        output_bytes: int = 64 << 10,
        training_run: int | None = None,
    ) -> None:
        require_sandbox()
        self.training_run = training_run
        self.folder, self.entry_point = Path(folder).resolve(), entry_point
        self.decision_timeout, self.setup_timeout = decision_timeout, setup_timeout
        self.limits = dataclasses.replace(limits or Limits(), memory_bytes=memory_bytes)
        self.output_bytes = output_bytes
        self.files = digest_files(self.folder)
        self._stage = tempfile.TemporaryDirectory(prefix="mre-sandbox-")
        Path(self._stage.name).chmod(0o755)
        self.seed = numba_seed(self.folder, Path(self._stage.name) / "numba")
        self._copies: list[Path] = []
        code = python_code(self.folder, self.files)
        # What each policy host loads before it forks an episode's process, so that no episode
        # pays for it: PyTorch, the public kernels (about 1 s of CPU a sandbox: numba). Read off
        # the code's text; a policy that hides its use only loads them in every episode.
        fields = dataclasses.asdict(self.limits)
        fields["preload_torch"] = "torch" in code
        fields["warm_kernels"] = any(word in code for word in KERNEL_WORDS)
        self.host_limits = json.dumps(fields)
        self.sandboxes: list[RobotSandbox] = []
        self.outputs: dict[int, str] = {}
        self._stalled = 0
        self._warm = has_own_kernels(code)
        """Whether the submission has numba kernels of its own, compiled by a warm-up episode."""

    def __enter__(self) -> IsolatedRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        for box in self.sandboxes:
            if box.alive():
                with contextlib.suppress(ChannelError):
                    channel.send(box.control, None, time.monotonic() + 1.0)
            box.kill()
        self.sandboxes = []
        self._stage.cleanup()

    def _copy(self, robot: int) -> Path:
        """Robot ``robot``'s own copy of the submission's files (no inode shared with another
        robot's sandbox; read-only, so nothing in it outlives an episode)."""
        while len(self._copies) <= robot:
            where = Path(self._stage.name) / f"robot-{len(self._copies)}"
            self._copies.append(stage_submission(self.folder, self.files, where))
        return self._copies[robot]

    def _ready(self, n: int) -> None:
        """A live sandbox for each of ``n`` robots: the ones there, dead ones replaced."""
        if len(self.sandboxes) != n:
            for box in self.sandboxes:
                box.kill()
            self.sandboxes = [RobotSandbox(self, self._copy(i)) for i in range(n)]
        for i, box in enumerate(self.sandboxes):
            if not box.alive():
                box.kill()  # its sockets and output
                self.sandboxes[i] = RobotSandbox(self, self._copy(i))

    def warm_up(self, spec: EpisodeSpec) -> int:
        """Play robot 0 of the warm-up episode of ``spec`` (:mod:`benchmark.harness.warm_up`),
        its teammates standing still, with the setup timeout per decision, and seed every later
        episode with the numba caches it compiled: the submission's kernels compile once, in
        the sandbox, not in every episode. The number of caches added; what else the episode
        did is dropped."""
        synthetic = warm_up_spec(spec)
        self._ready(spec.rules.n_robots)
        box = self.sandboxes[0]
        caches: dict[str, bytes] = {}
        with contextlib.suppress(PolicyError):
            box.wait_ready(0)
            ctx = robot_contexts(synthetic)[0]
            fields = _context_fields(ctx, synthetic.policy_seeds[0], self.training_run)
            box.begin(fields, self.setup_timeout, 0)
            play(make_world(synthetic), _WarmUpTeam(box, self.setup_timeout))
        if box.end(harvest=caches) is None:
            return 0
        box.output.take()  # what the warm-up printed is not an episode's
        return seed_caches(self.seed, caches)

    def _begin_all(self, spec: EpisodeSpec) -> None:
        """Every robot's policy built for ``spec``: all sandboxes told at once, so that they
        build in parallel, their answers then read in robot order (the first failure raised,
        as if they had been built one by one)."""
        self._ready(spec.rules.n_robots)
        for box, ctx in zip(self.sandboxes, robot_contexts(spec), strict=True):
            box.wait_ready(ctx.robot)
        started: list[float | PolicyError] = []
        for ctx, seed, box in zip(
            robot_contexts(spec), spec.policy_seeds, self.sandboxes, strict=True
        ):
            fields = _context_fields(ctx, seed, self.training_run)
            try:
                started.append(box.start(fields, self.setup_timeout, ctx.robot))
            except PolicyError as exc:
                started.append(exc)
                break  # as one by one: the robots after it are not started
        for robot, (box, deadline) in enumerate(zip(self.sandboxes, started, strict=False)):
            if isinstance(deadline, PolicyError):
                raise deadline
            box.ask_episode(None, self.setup_timeout, robot, 0, deadline=deadline)

    def _end_all(self) -> list[tuple[Any, Any] | None]:
        """End the episode in every sandbox: all told at once (each host cleans up in
        parallel), then each confirmation read; see :meth:`RobotSandbox.end`."""
        deadlines = [box.ask_end() for box in self.sandboxes]
        return [box.confirm_end(d) for box, d in zip(self.sandboxes, deadlines, strict=True)]

    def run(self, spec: EpisodeSpec, record_maps: bool = False) -> EpisodeResult:
        if self._warm:
            self._warm = False
            self.warm_up(spec)
        world = make_world(spec, record_maps)
        error: str | None = None
        stalled = False
        try:
            self._begin_all(spec)
        except PolicyError as exc:
            error = str(exc)
            stalled = isinstance(exc, LateAnswer)
        if error is None:
            error = play(world, _RemoteTeam(self, world))
        ended = self._end_all()
        for robot, confirmed in enumerate(ended):
            if confirmed is None and error is None:
                error = str(PolicyError(robot, world.step, "its sandbox did not end the episode "
                                        f"within {END_TIMEOUT_S:g} s (stopped)"))  # fmt: skip
        self.outputs = {robot: box.output.take() for robot, box in enumerate(self.sandboxes)}
        self._stalled = self._stalled + 1 if stalled else 0
        if self._stalled >= STALLED_EPISODES:
            raise PolicyStalled(
                f"{self.folder}: a robot's sandbox or policy was not ready within "
                f"{self.setup_timeout:g} s in {self._stalled} episodes in a row ({error}); the "
                "run stops (episodes recorded so far stay; raise --setup-timeout if it needs "
                "longer)"
            )
        return finish(world, error, record_maps)


class _RemoteTeam:
    """Every robot's observation of a step is sent when robot 0 is asked, so that the robots'
    sandboxes decide in parallel; each answer is then read when the simulator asks for it, in
    robot order, within the decision timeout from when its observation was sent. A robot's
    observation does not depend on its teammates' actions of the same step (the world plays
    them all at once), so what each robot is sent and answers is what it would be one by one.
    """

    def __init__(self, runner: IsolatedRunner, world: World) -> None:
        self.runner, self.world = runner, world
        self.due: list[float | PolicyError] = []

    def act(self, robot: int, obs: Observation) -> object:
        runner, timeout = self.runner, self.runner.decision_timeout
        if robot == 0:
            self.due = []
            for r, box in enumerate(runner.sandboxes):
                seen = obs if r == 0 else self.world.observe(r)
                try:
                    self.due.append(box.post(("obs", obs_fields(seen)), timeout, r, obs.step))
                except PolicyError as exc:  # raised when that robot's answer is asked for
                    self.due.append(exc)
        due = self.due[robot]
        if isinstance(due, PolicyError):
            raise due
        reply = runner.sandboxes[robot].ask_episode(None, timeout, robot, obs.step, deadline=due)
        return _action(reply)


def _action(reply: dict[str, Any]) -> Action:
    """The action a sandbox answered, as the policy returned it: the simulator judges it."""
    goal = reply.get("goal")
    if goal is not None and reply.get("goal_tuple") is True and isinstance(goal, list):
        goal = tuple(goal)  # a tuple the policy returned (JSON has none)
    return Action(move=reply.get("move", 0), goal=goal, message=reply.get("message"))


class _WarmUpTeam:
    """Robot 0 in its sandbox, every other robot standing still."""

    def __init__(self, box: RobotSandbox, timeout: float) -> None:
        self.box, self.timeout = box, timeout

    def act(self, robot: int, obs: Observation) -> object:
        if robot != 0:
            return Action.stay()
        return _action(self.box.ask_episode(("obs", obs_fields(obs)), self.timeout, 0, obs.step))
