"""What runs in the conformance check's child process: its job, playing the episodes with the
team in one process (or each policy in a forked process), reporting them, and killing its own
descendants as their subreaper (started by :mod:`benchmark.harness.check_child`).
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import pickle
import signal
import sys
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from types import FrameType, MappingProxyType
from typing import Any

from benchmark.api.policy import Observation, PolicyError, RobotContext, describe
from benchmark.harness import channel
from benchmark.harness.isolation import SETUP_TIMEOUT_S, obs_fields
from benchmark.harness.policy_host import seed_cache
from benchmark.harness.sandbox import Limits
from benchmark.harness.submission import (
    MANIFEST_NAME,
    SubmissionError,
    digest_files,
    load_factory,
)
from benchmark.harness.warm_up import has_own_kernels, python_code, warm_up_in_process
from benchmark.sim.episode import (
    EpisodeResult,
    EpisodeSpec,
    finish,
    make_world,
    play,
    robot_contexts,
    run_episode,
)
from benchmark.sim.watchdog import DecisionTimer


@dataclass(frozen=True)
class Job:
    """What the child does: load the entry point, play ``specs`` with the team in one process."""

    folder: Path
    entry_point: str
    specs: tuple[EpisodeSpec, ...]
    decision_timeout: float
    limits: Limits | None = None
    """Resource limits the child sets on itself before loading the code (sandboxed)."""
    fork_isolated: bool = False
    """First play ``specs[0]`` with each policy in a forked process of its own, before the code
    is loaded in the child (trusted, where no sandbox can be built)."""

    def budget(self) -> float:
        """Wall-clock seconds an honest child needs at most: starting and loading, then every
        decision (and each robot's factory) at its time limit."""
        episodes = [
            (spec.rules.t_max + 1) * spec.rules.n_robots * self.decision_timeout
            for spec in self.specs
        ]
        return SETUP_TIMEOUT_S + sum(episodes) + (episodes[0] if self.fork_isolated else 0.0)


def processes() -> list[tuple[int, int, int]]:
    """(pid, parent's pid, session) of every process ``/proc`` shows; none without ``/proc``."""
    found = []
    with contextlib.suppress(OSError):
        for name in os.listdir("/proc"):
            if not name.isdigit():
                continue
            try:
                stat = Path("/proc", name, "stat").read_text()
            except OSError:
                continue
            fields = stat.rpartition(")")[2].split()
            if fields[0] != "Z":
                found.append((int(name), int(fields[1]), int(fields[3])))
    return found


def child_main() -> None:
    """The child: reads a :class:`Job` pickled on stdin (written by the check's own process),
    reports on the descriptor ``sys.argv[1]``, and kills its descendants before each report
    that ends its work and before it exits. Never returns."""
    out = int(sys.argv[1])
    code = 0
    try:
        job: Job = pickle.load(sys.stdin.buffer)
        seed_cache()  # sandboxed, numba loads the seeded kernels instead of compiling them
        _become_subreaper()
        signal.signal(signal.SIGTERM, _on_sigterm)
        if job.limits is not None:
            _limit(job.limits)
        isolated = _play_forked(job, job.specs[0]) if job.fork_isolated else None
        try:
            factory = load_factory(job.folder, job.entry_point)
        except SubmissionError as exc:
            _kill_descendants()
            _send(out, {"entry": str(exc)})
            return
        except BaseException as exc:  # SystemExit, KeyboardInterrupt raised by the import
            _kill_descendants()
            where = f"{job.folder / MANIFEST_NAME}: field 'entry_point' ({job.entry_point!r})"
            _send(out, {"entry": f"{where}: importing it raised {describe(exc)}"})
            return
        _send(out, {"entry": None})
        if has_own_kernels(python_code(job.folder, digest_files(job.folder))):
            warm_up_in_process(factory, job.specs[0], SETUP_TIMEOUT_S)
        with DecisionTimer(job.decision_timeout) as timer:
            episodes = [run_episode(factory, spec, timer=timer) for spec in job.specs]
        _kill_descendants()
        report: dict[str, Any] = {"episodes": [_reported(r) for r in episodes]}
        if isolated is not None:
            report["isolated"] = _reported(isolated)
        _send(out, report)
    except BaseException:
        code = 1
        with contextlib.suppress(BaseException):
            import traceback

            traceback.print_exc()
    finally:
        _kill_descendants()
        with contextlib.suppress(BaseException):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)  # no atexit handler of the policy's runs


def _reported(result: EpisodeResult) -> dict[str, Any]:
    return {"error": result.error, "trajectory": result.trajectory.to_compact()}


def _send(fd: int, report: dict[str, Any]) -> None:
    data = channel.frame(json.dumps(report, allow_nan=False).encode())
    while data:
        data = data[os.write(fd, data) :]


def _become_subreaper() -> None:
    """On Linux, orphans among this process' descendants are re-parented to it, not to init,
    so :func:`_kill_descendants` finds those that double-forked or left the session."""
    if sys.platform.startswith("linux"):
        import ctypes

        pr_set_child_subreaper = 36
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_child_subreaper, 1, 0, 0, 0)


def _kill_descendants() -> None:
    """Kill and reap this process' children until none is left (orphans of the killed ones
    become its children in turn, see :func:`_become_subreaper`)."""
    me = os.getpid()
    for _ in range(1000):
        children = [pid for pid, ppid, _ in processes() if ppid == me]
        if not children:
            return
        for pid in children:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        for pid in children:
            with contextlib.suppress(ChildProcessError):
                os.waitpid(pid, 0)


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    _kill_descendants()
    os._exit(1)


def _limit(limits: Limits) -> None:
    """Resource limits of the sandboxed child, as the policy host sets them on a policy."""
    import resource

    def cap(kind: int, value: int | None) -> None:
        if value is not None:
            resource.setrlimit(kind, (value, value))

    cap(resource.RLIMIT_AS, limits.memory_bytes)
    cap(resource.RLIMIT_FSIZE, limits.file_bytes)
    cap(resource.RLIMIT_CPU, limits.cpu_seconds)
    running = sum(1 for name in os.listdir("/proc") if name.isdigit())
    cap(resource.RLIMIT_NPROC, running + limits.processes)


def _play_forked(job: Job, spec: EpisodeSpec) -> EpisodeResult:
    """``spec`` with each robot's policy in a forked process of its own (trusted code only)."""
    world = make_world(spec)
    team = _ForkedTeam(job, spec)
    try:
        error = team.error or play(world, team)
    finally:
        team.close()
    return finish(world, error, False)


class _ForkedTeam:
    """Each robot's policy in a forked, unsandboxed process that receives only observations:
    isolation without a sandbox, for trusted code (pickles both ways)."""

    def __init__(self, job: Job, spec: EpisodeSpec) -> None:
        fork = multiprocessing.get_context("fork")
        self.timeout = job.decision_timeout
        self.conns: list[Connection] = []
        self.procs: list[multiprocessing.process.BaseProcess] = []
        for ctx in robot_contexts(spec):
            ours, theirs = fork.Pipe()
            args = (theirs, job.folder, job.entry_point, ctx)
            proc = fork.Process(target=_forked_policy, args=args, daemon=True)
            proc.start()
            theirs.close()
            self.conns.append(ours)
            self.procs.append(proc)
        self.error: str | None = None
        for robot in range(len(self.conns)):
            try:
                kind, value = self._receive(robot, 0, SETUP_TIMEOUT_S)
            except PolicyError as exc:
                self.error = str(exc)
                return
            if kind == "error":
                self.error = str(value)  # "policy factory raised ...", as in one process
                return

    def _receive(self, robot: int, step: int, timeout: float) -> tuple[str, object]:
        conn = self.conns[robot]
        if not conn.poll(timeout):
            raise PolicyError(robot, step, f"no answer within {timeout:g} s (stopped)")
        try:
            reply: tuple[str, object] = conn.recv()
        except (EOFError, OSError):
            code = self.procs[robot].exitcode
            raise PolicyError(robot, step, f"policy process died (exit code {code})") from None
        return reply

    def act(self, robot: int, obs: Observation) -> object:
        self.conns[robot].send(obs_fields(obs))
        kind, value = self._receive(robot, obs.step, self.timeout)
        if kind == "error":
            raise PolicyError(robot, obs.step, str(value))
        return value

    def close(self) -> None:
        for conn in self.conns:
            with contextlib.suppress(OSError):
                conn.send(None)
            conn.close()
        for proc in self.procs:
            proc.join(1.0)
            if proc.is_alive():
                proc.kill()
                proc.join()


def _forked_policy(conn: Connection, folder: Path, entry_point: str, ctx: RobotContext) -> None:
    try:
        policy = load_factory(folder, entry_point)(ctx)
    except BaseException as exc:
        conn.send(("error", f"policy factory raised {describe(exc)}"))
        return
    conn.send(("ok", None))
    while (fields := conn.recv()) is not None:
        fields = list(fields)
        fields[3].flags.writeable = False
        fields[6] = MappingProxyType(fields[6])
        try:
            reply: tuple[str, object] = ("action", policy.act(Observation(*fields)))
        except BaseException as exc:
            reply = ("error", f"act() raised {describe(exc)}")
        try:
            conn.send(reply)
        except Exception as exc:
            conn.send(("error", f"act() returned {describe(reply[1])}: {describe(exc)}"))
