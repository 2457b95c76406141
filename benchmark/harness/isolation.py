"""Policies in sandboxes of their own: the boundary for code that is not trusted.

Each robot's policy runs in a bubblewrap sandbox (:mod:`benchmark.harness.sandbox`) served by
:mod:`benchmark.harness.policy_host`, which forks a fresh process for every episode and kills
whatever it started when the episode ends. The simulator's process sends observations and reads
answers as JSON text, never pickles, so a hostile policy cannot run code here. Each decision has
a time limit, each episode's setup a time limit, each process resource limits, and what a policy
prints is kept per episode (capped) instead of reaching the terminal. Where no sandbox can be
built, an :class:`IsolatedRunner` refuses to start; it never falls back to weaker isolation.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import socket
import subprocess
import sys
import tempfile
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.api.policy import Action, Observation, PolicyError, RobotContext
from benchmark.harness.policy_output import OutputCapture
from benchmark.harness.sandbox import Limits, bwrap_command, numba_seed, require_sandbox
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


class _Sandbox:
    """One robot's sandbox: its policy host, the socket to it, and what it prints."""

    def __init__(self, runner: IsolatedRunner) -> None:
        ours, theirs = socket.socketpair()
        fd = theirs.fileno()
        host = [sys.executable, "-P", "-m", "benchmark.harness.policy_host", str(fd)]
        host += [str(runner.folder), runner.entry_point, runner.host_limits]
        command = bwrap_command(runner.folder, runner.files, runner.seed, runner.limits, host)
        self.proc = subprocess.Popen(
            command,
            pass_fds=(fd,),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        theirs.close()
        self.conn = Connection(ours.detach())
        assert self.proc.stdout is not None
        self.output = OutputCapture(self.proc.stdout, runner.output_bytes)
        self.in_episode = False
        self.receive(runner.setup_timeout, -1, 0, " starting the sandbox")

    def receive(self, timeout: float, robot: int, step: int, doing: str = "") -> dict[str, Any]:
        if not self.conn.poll(timeout):
            self.kill()
            raise PolicyError(robot, step, f"no answer within {timeout:g} s{doing} (stopped)")
        try:
            reply = json.loads(self.conn.recv_bytes(1 << 20))
        except (EOFError, OSError, ValueError):
            self.kill()
            raise PolicyError(
                robot, step, f"policy sandbox died{doing} (exit code {self.proc.poll()})"
            ) from None
        if not isinstance(reply, dict):
            self.kill()
            raise PolicyError(robot, step, f"policy sandbox answered {reply!r}{doing}")
        return reply

    def ask(self, request: tuple, timeout: float, robot: int, step: int) -> dict[str, Any]:
        self.conn.send(request)
        reply = self.receive(timeout, robot, step, "" if step else " building the policy")
        if reply.get("ended"):
            # The episode's process is gone (it exited, or broke a limit); the host is ready again.
            self.in_episode = False
            why = reply.get("reason") or f"policy process died (exit code {reply.get('exit_code')})"
            raise PolicyError(robot, step, str(why))
        if "error" in reply:
            raise PolicyError(robot, step, str(reply["error"]))
        return reply

    def end_episode(self, timeout: float) -> None:
        """Stop the episode's process and wait until the host has cleaned up after it."""
        if not self.in_episode:
            return
        self.in_episode = False
        try:
            self.conn.send(("end",))
            while not self.receive(timeout, -1, 0, " ending the episode").get("ended"):
                pass
        except (PolicyError, OSError):
            self.kill()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(5)
        self.conn.close()
        self.output.close()


class IsolatedRunner:
    """Runs episodes with every robot's policy in a sandbox of its own; reuse it across episodes.

    ``decision_timeout`` bounds each ``act()`` call, ``setup_timeout`` starting a sandbox and
    building a policy, ``memory_bytes`` (and ``limits``) each policy process. A sandbox that hangs,
    dies or overruns is stopped, the episode is recorded as failed, and a fresh sandbox serves the
    next one. ``outputs`` holds, after each episode, what each robot's policy printed (at most
    ``output_bytes``, then a truncation marker). ``training_run`` is told to every robot
    (``RobotContext.training_run``). Raises :class:`SandboxUnavailable` where no sandbox can be
    built.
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
        self._stage = tempfile.TemporaryDirectory(prefix="mre-numba-")
        self.seed = numba_seed(self.folder, Path(self._stage.name))
        fields = dataclasses.asdict(self.limits)
        fields["preload_torch"] = any(
            "torch" in (self.folder / p).read_text(errors="replace")
            for p in self.files
            if p.suffix == ".py"
        )
        self.host_limits = json.dumps(fields)
        self.sandboxes: list[_Sandbox] = []
        self.outputs: dict[int, str] = {}

    def __enter__(self) -> IsolatedRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        for box in self.sandboxes:
            if box.alive():
                with contextlib.suppress(OSError):
                    box.conn.send(None)
            box.kill()
        self.sandboxes = []
        self._stage.cleanup()

    def _ready(self, n: int) -> None:
        if len(self.sandboxes) != n:
            for box in self.sandboxes:
                box.kill()
            self.sandboxes = []
        for i in range(n):
            if i < len(self.sandboxes) and self.sandboxes[i].alive():
                continue
            box = _Sandbox(self)
            if i < len(self.sandboxes):
                self.sandboxes[i] = box
            else:
                self.sandboxes.append(box)

    def run(self, spec: EpisodeSpec, record_maps: bool = False) -> EpisodeResult:
        world = make_world(spec, record_maps)
        error: str | None = None
        try:
            self._ready(spec.rules.n_robots)
            for ctx, seed, box in zip(
                robot_contexts(spec), spec.policy_seeds, self.sandboxes, strict=True
            ):
                box.in_episode = True
                fields = _context_fields(ctx, seed, self.training_run)
                box.ask(("new", fields), self.setup_timeout, ctx.robot, 0)
        except PolicyError as exc:
            error = str(exc)
        if error is None:
            error = play(world, _RemoteTeam(self))
        for box in self.sandboxes:
            box.end_episode(self.setup_timeout)
        self.outputs = {robot: box.output.take() for robot, box in enumerate(self.sandboxes)}
        return finish(world, error, record_maps)


class _RemoteTeam:
    def __init__(self, runner: IsolatedRunner) -> None:
        self.runner = runner

    def act(self, robot: int, obs: Observation) -> object:
        reply = self.runner.sandboxes[robot].ask(
            ("obs", _obs_fields(obs)), self.runner.decision_timeout, robot, obs.step
        )
        goal = reply.get("goal")
        if goal is not None:
            if not isinstance(goal, list) or len(goal) != 2:
                raise PolicyError(robot, obs.step, f"goal {goal!r} is not a (row, col) pair")
            goal = (goal[0], goal[1])
        return Action(move=reply.get("move", 0), goal=goal, message=reply.get("message"))
