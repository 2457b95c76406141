"""The conformance check's side of its child process: starting it (sandboxed or trusted),
handing it its job, reading its report under a size cap and a time limit, and killing the child
and whatever it left behind (:mod:`benchmark.harness.check_child_main` is what runs in it).
"""

from __future__ import annotations

import base64
import contextlib
import os
import pickle
import signal
import subprocess
import sys
import tempfile
import threading
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from benchmark.api.policy import describe, printable
from benchmark.harness import channel
from benchmark.harness.channel import ChannelError
from benchmark.harness.check_child_main import Job, processes
from benchmark.harness.isolation import SETUP_TIMEOUT_S
from benchmark.harness.sandbox import (
    PACKAGE,
    Limits,
    bwrap_command,
    closing_fds,
)
from benchmark.harness.sandbox_files import numba_seed, seed_caches, stage_submission
from benchmark.harness.submission import digest_files
from benchmark.sim.episode import EpisodeResult, EpisodeSpec
from benchmark.sim.trajectory import Trajectory, TrajectoryFormatError

_CHILD = "from benchmark.harness.check_child_main import child_main; child_main()"
"""What the child runs, with ``python -P -c``; its one argument is the descriptor it reports on."""

_REPORT_BYTES = 16 << 20
"""Largest report read from a child (a short episode's trajectory takes a few kilobytes)."""
_TAIL_BYTES = 4096
"""How much of what a sandboxed child prints is kept, for the message if it dies."""


@dataclass
class _Played:
    """What a child reported."""

    loaded: bool = False
    """It reported on the entry point."""
    entry: str | None = None
    """Why the entry point does not load, if it does not."""
    episodes: list[EpisodeResult] = field(default_factory=list)
    isolated: EpisodeResult | None = None
    """With :attr:`Job.fork_isolated`: ``specs[0]`` with a process per robot."""
    failure: str | None = None
    """Why its report is missing or unreadable: the child died, hung or sent something else."""


class _NoReport(Exception):
    """A child's report did not come: ``ended`` (end of file), else timed out or unreadable."""

    def __init__(self, why: str, ended: bool = False) -> None:
        super().__init__(why)
        self.ended = ended


def play_in_child(job: Job, sandboxed: bool, seed: Path | None = None) -> _Played:
    """Run ``job`` in a child process, in a sandbox or (trusted) not, and read its report; the
    child and everything it started are dead when this returns. ``seed``: compiled caches a
    runner's warm-up made of the submission's own kernels, for the sandbox."""
    played = _Played()
    read_fd, write_fd = os.pipe()
    with contextlib.ExitStack() as stack:
        stack.callback(os.close, read_fd)
        command = [sys.executable, "-P", "-c", _CHILD, str(write_fd)]
        fds: list[int] = []  # what the sandbox needs open (see bwrap_command)
        try:
            with closing_fds(fds):
                if sandboxed:
                    stage = stack.enter_context(tempfile.TemporaryDirectory(prefix="mre-check-"))
                    command = _sandbox_command(job.folder, Path(stage), command, fds, seed)
                # Trusted, what the code prints reaches the terminal, as in process.
                output = subprocess.PIPE if sandboxed else None
                proc = subprocess.Popen(
                    command,
                    stdin=subprocess.PIPE,
                    stdout=output,
                    stderr=subprocess.STDOUT if sandboxed else None,
                    pass_fds=(write_fd, *fds),
                    start_new_session=True,
                )
        finally:
            os.close(write_fd)
        tail = _Tail(proc.stdout) if proc.stdout is not None else None
        stack.callback(_end_child, proc, tail, graceful=not sandboxed)
        assert proc.stdin is not None
        _feed(proc.stdin, pickle.dumps(job))
        start, budget = time.monotonic(), job.budget()
        deadline = start + SETUP_TIMEOUT_S
        try:
            report = _read_report(read_fd, deadline)
            played.entry = _text_or_none(report, "entry")
            played.loaded = True
            if played.entry is not None:
                return played
            deadline = start + budget
            report = _read_report(read_fd, deadline)
            episodes = report.get("episodes")
            if not isinstance(episodes, list) or len(episodes) != len(job.specs):
                raise _NoReport(f"reported {describe(episodes, 200)} instead of the episodes")
            played.episodes = [_result(e, s) for e, s in zip(episodes, job.specs, strict=True)]
            if job.fork_isolated:
                played.isolated = _result(report.get("isolated"), job.specs[0])
        except _NoReport as exc:
            played.failure = _failure(exc, proc, tail, deadline - start)
    return played


def _sandbox_command(
    folder: Path, stage: Path, command: list[str], fds: list[int], warmed: Path | None
) -> list[str]:
    """The sandbox of :mod:`benchmark.harness.sandbox` over a staged copy of the submission,
    with the whole package bound read-only over the public parts it shows a policy: this
    sandbox runs the simulator too, so numba's seed holds the package's compiled kernels (this
    machine's own) beside ``warmed``. The code sees the check's short episode, nothing else of
    the host."""
    stage.chmod(0o755)
    code = stage_submission(folder, digest_files(folder), stage / "code")
    parts = tuple(p.parent.name for p in PACKAGE.glob("*/__pycache__"))
    seed = numba_seed(folder, stage / "numba", parts)
    if warmed is not None:
        seed_caches(seed, {str(p.relative_to(warmed)): p.read_bytes()
                           for p in warmed.glob("*/*") if p.is_file()})  # fmt: skip
    return bwrap_command(code, seed, Limits(), command, folder=folder, fds=fds, whole_package=True)


def _feed(pipe: IO[bytes], data: bytes) -> None:
    """Write ``data`` to the child's stdin from a thread: a child that never reads it cannot
    block the check."""

    def write() -> None:
        with contextlib.suppress(OSError):
            pipe.write(data)
        with contextlib.suppress(OSError):
            pipe.close()

    threading.Thread(target=write, daemon=True, name="check-feed").start()


class _Tail:
    """Drains what a sandboxed child prints, keeping the last :data:`_TAIL_BYTES`."""

    def __init__(self, pipe: IO[bytes]) -> None:
        self.pipe, self.kept = pipe, b""
        self.thread = threading.Thread(target=self._drain, daemon=True, name="check-tail")
        self.thread.start()

    def _drain(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            while chunk := os.read(self.pipe.fileno(), 1 << 16):
                self.kept = (self.kept + chunk)[-_TAIL_BYTES:]

    def text(self) -> str:
        self.thread.join(1.0)
        lines = self.kept.decode(errors="replace").strip().splitlines()
        return printable(" | ".join(line.strip() for line in lines[-3:] if line.strip()))

    def close(self) -> None:
        self.thread.join(1.0)
        self.pipe.close()


def _read_report(fd: int, deadline: float) -> dict[str, Any]:
    """One framed JSON object from ``fd`` (:mod:`benchmark.harness.channel`), whole before
    ``deadline``, at most :data:`_REPORT_BYTES`; anything else is a :class:`_NoReport`."""
    try:
        return channel.decode(channel.read_frame(fd, deadline, _REPORT_BYTES))
    except ChannelError as exc:
        if exc.late:
            raise _NoReport("timeout") from None
        if exc.closed:
            raise _NoReport("ended", ended=True) from None
        raise _NoReport(f"sent {exc}") from None


def _failure(
    exc: _NoReport, proc: subprocess.Popen[bytes], tail: _Tail | None, budget: float
) -> str:
    if str(exc) == "timeout":
        return f"no report within {budget:g} s (stopped)"
    if not exc.ended:
        return str(exc)
    code = _exit_code(proc, 5.0)
    said = tail.text() if tail is not None else ""
    why = f"its process ended (exit code {code}) before it reported"
    return f"{why}: {said}" if said else why


def _text_or_none(report: dict[str, Any], key: str) -> str | None:
    value = report.get(key)
    if value is not None and not isinstance(value, str):
        raise _NoReport(f"reported {key} {describe(value, 200)}, not a text")
    return None if value is None else printable(value[:10_000])


def _result(value: object, spec: EpisodeSpec) -> EpisodeResult:
    """A reported episode, checked to be one of ``spec`` (its robots, at most its steps) and
    bounded in size before it is decompressed."""
    if not isinstance(value, dict) or set(value) != {"error", "trajectory"}:
        raise _NoReport(f"reported {describe(value, 200)} instead of an episode")
    error = _text_or_none(value, "error")
    compact = value["trajectory"]
    if not isinstance(compact, dict) or not isinstance(compact.get("data"), str):
        raise _NoReport(f"reported {describe(compact, 200)} instead of a trajectory")
    steps, n = compact.get("steps"), compact.get("n_robots")
    if type(steps) is not int or not 0 <= steps <= spec.rules.t_max or n != spec.rules.n_robots:
        raise _NoReport(f"reported a trajectory of {steps!r} steps and {n!r} robots")
    room = (steps + 1) * (64 * n + 64)  # more than a step's arrays take
    try:
        data = base64.b64decode(compact["data"], validate=True)
        raw = zlib.decompressobj().decompress(data, room + 1)
    except (ValueError, zlib.error) as exc:
        raise _NoReport(f"reported a trajectory that does not decode ({exc})") from None
    if len(raw) > room:
        raise _NoReport("reported a trajectory larger than its episode")
    try:
        return EpisodeResult(Trajectory.from_compact(compact), error)
    except TrajectoryFormatError as exc:
        raise _NoReport(f"reported a trajectory that does not decode ({exc})") from None


def _end_child(proc: subprocess.Popen[bytes], tail: _Tail | None, graceful: bool) -> None:
    """Kill the child and whatever it left: asked first (``graceful``: the trusted child then
    kills its descendants itself), then every process of its session or below it. The child
    is reaped last, so its pid, which names the session and the group, is never reused while
    they are swept."""
    if graceful and _exit_code(proc, 0.0) is None:
        with contextlib.suppress(ProcessLookupError):
            os.kill(proc.pid, signal.SIGTERM)
        _exit_code(proc, 5.0)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)
    for _ in range(100):
        left = _leftovers(proc.pid)
        if not left:
            break
        for pid in left:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
    proc.kill()
    proc.wait()
    if tail is not None:
        tail.close()  # at its end of file now: every process that held the pipe is gone


def _exit_code(proc: subprocess.Popen[bytes], wait_s: float) -> int | None:
    """The child's exit code (minus a signal that killed it) once it has ended, waiting up to
    ``wait_s``; None while it runs. It stays unreaped (``WNOWAIT``)."""
    deadline = time.monotonic() + wait_s
    while True:
        try:
            info = os.waitid(os.P_PID, proc.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT)
        except ChildProcessError:
            return proc.returncode
        if info is not None and info.si_pid:
            if info.si_code == os.CLD_EXITED:
                return info.si_status
            return -info.si_status
        if time.monotonic() >= deadline:
            return None
        time.sleep(0.02)


def _leftovers(root: int) -> list[int]:
    """Live processes in ``root``'s session or descended from it, ``root`` aside."""
    parent = {pid: ppid for pid, ppid, _ in processes()}
    session = {pid: sid for pid, _, sid in processes()}

    def below(pid: int) -> bool:
        for _ in range(len(parent)):
            pid = parent.get(pid, 0)
            if pid in (0, 1) or pid == root:
                return pid == root
        return False

    return [pid for pid in parent if pid != root and (session.get(pid) == root or below(pid))]
