"""One robot's sandbox as the runner holds it: the policy host's process, the control socket
to it, what it prints, and the socket of the episode being played (see
:mod:`benchmark.harness.isolation`, which owns the episodes)."""

from __future__ import annotations

import base64
import contextlib
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from benchmark.api.policy import PolicyError
from benchmark.harness import channel
from benchmark.harness.channel import ChannelError
from benchmark.harness.policy_output import OutputCapture
from benchmark.harness.sandbox import bwrap_command, closing_fds

END_TIMEOUT_S = 10.0
"""Bound on a policy host's cleaning up after an episode (milliseconds when nothing is amiss)."""


class LateAnswer(PolicyError):
    """A sandbox that did not answer within its time limit (and was stopped)."""


HARVEST_FRAME = 48 << 20
"""Largest answer the warm-up episode's host may send (its compiled caches, base64)."""


def _last_line(text: str) -> str:
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1][:300] if lines else ""


class RobotSandbox:
    """One robot's sandbox: its policy host, the control socket to it, what it prints, and the
    socket of the episode being played, if any."""

    def __init__(self, runner: Any, stage: Path) -> None:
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
        self.setup_timeout = runner.setup_timeout
        self.ready_by = time.monotonic() + runner.setup_timeout
        self.ready = False

    def wait_ready(self, robot: int) -> None:
        if self.ready:
            return
        try:
            reply = channel.receive(self.control, self.ready_by)
        except ChannelError as exc:
            raise self._broken(robot, 0, exc, " starting the sandbox", self.setup_timeout) from None
        if reply.get("ready") is not True:
            self.kill()
            why = reply.get("error") or reply
            raise PolicyError(robot, 0, f"policy sandbox failed to start: {why}")
        self.ready = True

    def _broken(
        self, robot: int, step: int, exc: ChannelError, doing: str, limit: float
    ) -> PolicyError:
        """The error for an answer that did not come whole within ``limit`` seconds, or came
        broken; the sandbox is killed."""
        late = exc.late
        self.kill()
        if late:
            return LateAnswer(robot, step, f"no answer within {limit:g} s{doing} (stopped)")
        if exc.closed:
            said = _last_line(self.output.take())
            why = f"policy sandbox died{doing} (exit code {self.proc.poll()})"
            return PolicyError(robot, step, f"{why}: {said}" if said else why)
        return PolicyError(robot, step, f"policy sandbox sent {exc}{doing} (stopped)")

    def begin(self, fields: dict[str, Any], timeout: float, robot: int) -> None:
        """Start the robot's episode: a fresh socket for its process, then its policy built."""
        self.ask_episode(None, timeout, robot, 0, deadline=self.start(fields, timeout, robot))

    def start(self, fields: dict[str, Any], timeout: float, robot: int) -> float:
        """Send the robot's episode its fresh socket and fields without waiting for its policy
        (:meth:`ask_episode` with no request reads that answer); the deadline of the answer."""
        deadline = time.monotonic() + timeout
        ours, theirs = socket.socketpair()
        try:
            channel.send(self.control, ("new", fields), deadline)
            socket.send_fds(self.control, [b"\0"], [theirs.fileno()])
        except (ChannelError, OSError) as exc:
            ours.close()
            error = exc if isinstance(exc, ChannelError) else ChannelError(str(exc), closed=True)
            raise self._broken(robot, 0, error, " building the policy", timeout) from None
        finally:
            theirs.close()
        ours.setblocking(False)
        self.episode = ours
        return deadline

    def post(self, request: tuple, timeout: float, robot: int, step: int) -> float:
        """Send ``request`` to the episode's process without waiting; the deadline of its
        answer, which :meth:`ask_episode` with no request and that deadline reads."""
        assert self.episode is not None
        deadline = time.monotonic() + timeout
        try:
            channel.send(self.episode, request, deadline)
        except ChannelError as exc:
            raise self._failed(exc, robot, step, "", timeout) from None
        return deadline

    def ask_episode(
        self,
        request: tuple | None,
        timeout: float,
        robot: int,
        step: int,
        deadline: float | None = None,
    ) -> dict:
        """Send ``request`` (:meth:`post`) to the episode's process and read its answer, due
        ``timeout`` seconds from now; or, with no request, read the answer to what was sent
        before, due by ``deadline`` (that of an earlier :meth:`post` or :meth:`start`)."""
        assert self.episode is not None
        if request is not None:
            deadline = self.post(request, timeout, robot, step)
        elif deadline is None:
            deadline = time.monotonic() + timeout
        doing = "" if step or request is not None else " building the policy"
        try:
            reply = channel.receive(self.episode, deadline)
        except ChannelError as exc:
            raise self._failed(exc, robot, step, doing, timeout) from None
        if "error" in reply:
            raise PolicyError(robot, step, str(reply["error"]))
        return reply

    def _failed(
        self, exc: ChannelError, robot: int, step: int, doing: str, timeout: float
    ) -> PolicyError:
        if exc.closed and not exc.late:
            return PolicyError(robot, step, self._ended_why(doing))
        return self._broken(robot, step, exc, doing, timeout)

    def _ended_why(self, doing: str) -> str:
        """Why the episode's process went away (it exited, or broke a limit): ends the episode
        here to learn it from the host."""
        ended = self.end()
        if ended is None:
            return f"policy process died{doing}; its sandbox did not clean up (stopped)"
        code, reason = ended
        return str(reason or f"policy process died{doing} (exit code {code})")

    def end(self, harvest: dict[str, bytes] | None = None) -> tuple[Any, Any] | None:
        """End the episode: its socket closed, every process of the sandbox killed and its
        writable places emptied by the host. The host's (exit code, reason), or None if it did
        not confirm in time, and then the whole sandbox is killed. With ``harvest``, the numba
        caches the episode compiled are put there first."""
        return self.confirm_end(self.ask_end(harvest is not None), harvest)

    def ask_end(self, harvest: bool = False) -> float | None:
        """Tell the host the episode is over without waiting (:meth:`confirm_end` reads its
        answer); the deadline of that answer, or None if no episode was being played."""
        if self.episode is None:
            return None
        self.episode.close()
        self.episode = None
        deadline = time.monotonic() + END_TIMEOUT_S
        try:
            channel.send(self.control, ("end", "harvest" if harvest else ""), deadline)
        except ChannelError:
            return -1.0  # already past: confirm_end kills the sandbox
        return deadline

    def confirm_end(
        self, deadline: float | None, harvest: dict[str, bytes] | None = None
    ) -> tuple[Any, Any] | None:
        """The host's answer to :meth:`ask_end` (see :meth:`end`)."""
        if deadline is None:
            return (None, None)
        try:
            cap = channel.MAX_FRAME if harvest is None else HARVEST_FRAME
            reply = channel.decode(channel.read_frame(self.control, deadline, cap))
        except ChannelError:
            reply = {}
        if reply.get("ended") is not True:
            self.kill()
            return None
        cache = reply.get("cache")
        if harvest is not None and isinstance(cache, dict):
            for name, text in cache.items():
                with contextlib.suppress(TypeError, ValueError):
                    harvest[str(name)] = base64.b64decode(text, validate=True)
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
