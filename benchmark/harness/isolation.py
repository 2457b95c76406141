"""Policies in sandboxes of their own: the boundary for code that is not trusted.

Each robot's policy runs in a bubblewrap sandbox (:mod:`benchmark.harness.sandbox`) served by
:mod:`benchmark.harness.policy_host`, which forks a fresh process for every episode. The runner
owns the episode: it gives each episode's process a socket of its own (the process never holds
the sandbox's control socket), reads every answer within a deadline, a size cap and a nesting
limit (:mod:`benchmark.harness.channel`), and when the episode is over tells the policy host to
kill every process of the sandbox and empty its writable places; a host that does not confirm
in :data:`END_TIMEOUT_S` has its whole sandbox killed, and the episode fails. The simulator's
process reads answers as JSON text, never pickles, so a hostile policy cannot run code here.
What a policy prints is kept per episode (capped) instead of reaching the terminal. Where no
sandbox can be built, an :class:`IsolatedRunner` refuses to start; it never falls back to
weaker isolation.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.api.policy import Action, Observation, PolicyError, RobotContext
from benchmark.harness import channel
from benchmark.harness.channel import ChannelError
from benchmark.harness.policy_output import OutputCapture
from benchmark.harness.sandbox import (
    Limits,
    bwrap_command,
    closing_fds,
    numba_seed,
    require_sandbox,
    stage_submission,
)
from benchmark.harness.submission import digest_files
from benchmark.sim.episode import (
    EpisodeResult,
    EpisodeSpec,
    finish,
    make_world,
    play,
    robot_contexts,
)

SETUP_TIMEOUT_S = 120.0
"""Default bound on starting a sandbox and on building one robot's policy for an episode."""

END_TIMEOUT_S = 10.0
"""Bound on a policy host's cleaning up after an episode (milliseconds when nothing is amiss)."""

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


def _obs_fields(obs: Observation) -> tuple:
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


def _last_line(text: str) -> str:
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1][:300] if lines else ""


class _Sandbox:
    """One robot's sandbox: its policy host, the control socket to it, what it prints, and the
    socket of the episode being played, if any."""

    def __init__(self, runner: IsolatedRunner, stage: Path) -> None:
        ours, theirs = socket.socketpair()
        fd = theirs.fileno()
        host = [sys.executable, "-P", "-m", "benchmark.harness.policy_host", str(fd)]
        host += [str(runner.folder), runner.entry_point, runner.host_limits]
        fds: list[int] = []
        with closing_fds(fds):
            command = bwrap_command(
                stage, runner.seed, runner.limits, host, folder=runner.folder, fds=fds
            )
            self.proc = subprocess.Popen(
                command,
                pass_fds=(fd, *fds),
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        theirs.close()
        ours.setblocking(False)
        self.control = ours
        self.episode: socket.socket | None = None
        assert self.proc.stdout is not None
        self.output = OutputCapture(self.proc.stdout, runner.output_bytes)
        self.ready_by = time.monotonic() + runner.setup_timeout
        self.ready = False

    def wait_ready(self, robot: int) -> None:
        if self.ready:
            return
        try:
            reply = channel.receive(self.control, self.ready_by)
        except ChannelError as exc:
            raise self._broken(robot, 0, exc, " starting the sandbox") from None
        if reply.get("ready") is not True:
            self.kill()
            why = reply.get("error") or reply
            raise PolicyError(robot, 0, f"policy sandbox failed to start: {why}")
        self.ready = True

    def _broken(self, robot: int, step: int, exc: ChannelError, doing: str) -> PolicyError:
        """The error for an answer that did not come whole and in time; the sandbox is killed."""
        late = exc.late
        self.kill()
        if late:
            return PolicyError(robot, step, f"no answer in time{doing} (stopped)")
        if exc.closed:
            said = _last_line(self.output.take())
            why = f"policy sandbox died{doing} (exit code {self.proc.poll()})"
            return PolicyError(robot, step, f"{why}: {said}" if said else why)
        return PolicyError(robot, step, f"policy sandbox sent {exc}{doing} (stopped)")

    def begin(self, fields: dict[str, Any], timeout: float, robot: int) -> None:
        """Start the robot's episode: a fresh socket for its process, then its policy built."""
        ours, theirs = socket.socketpair()
        try:
            channel.send(self.control, ("new", fields), time.monotonic() + timeout)
            socket.send_fds(self.control, [b"\0"], [theirs.fileno()])
        except (ChannelError, OSError) as exc:
            ours.close()
            error = exc if isinstance(exc, ChannelError) else ChannelError(str(exc), closed=True)
            raise self._broken(robot, 0, error, " building the policy") from None
        finally:
            theirs.close()
        ours.setblocking(False)
        self.episode = ours
        self.ask_episode(None, timeout, robot, 0)

    def ask_episode(self, request: tuple | None, timeout: float, robot: int, step: int) -> dict:
        """Send ``request`` (None: just read) to the episode's process and read its answer."""
        assert self.episode is not None
        deadline = time.monotonic() + timeout
        doing = "" if step or request is not None else " building the policy"
        try:
            if request is not None:
                channel.send(self.episode, request, deadline)
            reply = channel.receive(self.episode, deadline)
        except ChannelError as exc:
            if exc.closed and not exc.late:
                raise PolicyError(robot, step, self._ended_why(doing)) from None
            raise self._broken(robot, step, exc, doing) from None
        if "error" in reply:
            raise PolicyError(robot, step, str(reply["error"]))
        return reply

    def _ended_why(self, doing: str) -> str:
        """Why the episode's process went away (it exited, or broke a limit): ends the episode
        here to learn it from the host."""
        ended = self.end()
        if ended is None:
            return f"policy process died{doing}; its sandbox did not clean up (stopped)"
        code, reason = ended
        return str(reason or f"policy process died{doing} (exit code {code})")

    def end(self) -> tuple[Any, Any] | None:
        """End the episode: its socket closed, every process of the sandbox killed and its
        writable places emptied by the host. The host's (exit code, reason), or None if it did
        not confirm in time, and then the whole sandbox is killed."""
        if self.episode is None:
            return (None, None)
        self.episode.close()
        self.episode = None
        deadline = time.monotonic() + END_TIMEOUT_S
        try:
            channel.send(self.control, ("end",), deadline)
            reply = channel.receive(self.control, deadline)
        except ChannelError:
            reply = {}
        if reply.get("ended") is not True:
            self.kill()
            return None
        return reply.get("exit_code"), reply.get("reason")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill(self) -> None:
        if self.episode is not None:
            self.episode.close()
            self.episode = None
        if self.proc.poll() is None:
            self.proc.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(5)
        self.control.close()
        self.output.close()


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
        fields = dataclasses.asdict(self.limits)
        fields["preload_torch"] = any(
            "torch" in (self.folder / p).read_text(errors="replace")
            for p in self.files
            if p.suffix == ".py"
        )
        self.host_limits = json.dumps(fields)
        self.sandboxes: list[_Sandbox] = []
        self.outputs: dict[int, str] = {}
        self._stalled = 0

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
        if len(self.sandboxes) != n:
            for box in self.sandboxes:
                box.kill()
            self.sandboxes = []
        for i in range(n):
            if i < len(self.sandboxes) and self.sandboxes[i].alive():
                continue
            if i < len(self.sandboxes):
                self.sandboxes[i].kill()
            box = _Sandbox(self, self._copy(i))
            if i < len(self.sandboxes):
                self.sandboxes[i] = box
            else:
                self.sandboxes.append(box)

    def run(self, spec: EpisodeSpec, record_maps: bool = False) -> EpisodeResult:
        world = make_world(spec, record_maps)
        error: str | None = None
        stalled = False
        try:
            self._ready(spec.rules.n_robots)
            for box, ctx in zip(self.sandboxes, robot_contexts(spec), strict=True):
                box.wait_ready(ctx.robot)
            for ctx, seed, box in zip(
                robot_contexts(spec), spec.policy_seeds, self.sandboxes, strict=True
            ):
                fields = _context_fields(ctx, seed, self.training_run)
                box.begin(fields, self.setup_timeout, ctx.robot)
        except PolicyError as exc:
            error = str(exc)
            stalled = "no answer in time" in exc.reason
        if error is None:
            error = play(world, _RemoteTeam(self))
        for robot, box in enumerate(self.sandboxes):
            if box.end() is None and error is None:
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
    def __init__(self, runner: IsolatedRunner) -> None:
        self.runner = runner

    def act(self, robot: int, obs: Observation) -> object:
        reply = self.runner.sandboxes[robot].ask_episode(
            ("obs", _obs_fields(obs)), self.runner.decision_timeout, robot, obs.step
        )
        goal = reply.get("goal")
        if goal is not None and reply.get("goal_tuple") is True and isinstance(goal, list):
            goal = tuple(goal)  # a tuple the policy returned; anything else the simulator judges
        return Action(move=reply.get("move", 0), goal=goal, message=reply.get("message"))
