"""The process that serves one robot's policy inside its sandbox, episode after episode.

``python -m benchmark.harness.policy_host FD FOLDER ENTRY_POINT LIMITS_JSON`` runs as the
sandbox's first process. It never runs submission code itself: for each episode it forks a fresh
child that imports the submission, builds the robot's policy and answers observations over the
socket ``FD``; when the episode ends it kills everything the child left behind (the sandbox has
its own PID namespace) and empties ``/tmp``, so no state passes from one episode to the next.
Answers go back as JSON text, never as pickles.
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import select
import shutil
import signal
import sys
from multiprocessing.connection import Connection
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from benchmark.api.policy import Action, Observation, RobotContext, describe
from benchmark.harness.submission import load_factory

# Paths inside the sandbox, not the host's (bubblewrap mounts them): where the seed of the numba
# cache is mounted read-only, and the writable cache in the episode's private /tmp.
NUMBA_SEED = "/run/mre-numba"
NUMBA_CACHE = "/tmp/numba-cache"


def _plain(value: object) -> object:
    return int(value) if isinstance(value, np.integer) else value


def _answer(policy: Any, payload: tuple) -> dict[str, Any]:
    fields = list(payload)
    fields[3].flags.writeable = False
    fields[6] = MappingProxyType(fields[6])
    action = policy.act(Observation(*fields))
    if not isinstance(action, Action):
        return {"error": f"act() returned {type(action).__name__}, not an Action"}
    # Only numpy integers are made plain; anything else goes back as it is, so the simulator's
    # own check judges what the policy really returned.
    goal: object = action.goal
    if isinstance(goal, tuple | list):
        goal = [_plain(v) for v in goal]
    return {"move": _plain(action.move), "goal": goal, "message": action.message}


def _encode(reply: dict[str, Any]) -> bytes:
    try:
        return json.dumps(reply, allow_nan=False).encode()
    except (TypeError, ValueError, RecursionError) as exc:
        return json.dumps({"error": f"the answer is not JSON: {describe(exc)}"}).encode()


def _limit(limits: dict[str, int | None]) -> None:
    def cap(kind: int, value: int | None) -> None:
        if value is not None:
            resource.setrlimit(kind, (value, value))

    cap(resource.RLIMIT_AS, limits["memory_bytes"])
    cap(resource.RLIMIT_FSIZE, limits["file_bytes"])
    cap(resource.RLIMIT_CPU, limits["cpu_seconds"])
    # RLIMIT_NPROC counts every process of the user, so the cap is what runs now plus the allowance.
    running = sum(1 for p in Path("/proc").iterdir() if p.name.isdigit())
    cap(resource.RLIMIT_NPROC, running + int(limits["processes"] or 0))


def _serve_episode(conn: Connection, folder: str, entry_point: str, first: dict) -> None:
    """The child: one policy for one episode, until the host says it is over."""

    try:
        factory = load_factory(Path(folder), entry_point)
        seed = first.pop("seed")
        rng = np.random.Generator(np.random.PCG64(seed))
        policy = factory(RobotContext(**first, rng=rng))
        conn.send_bytes(b'{"ok":true}')
    except BaseException as exc:
        conn.send_bytes(_encode({"error": f"factory raised {describe(exc)}"}))
        return
    while True:
        request = conn.recv()
        if request is None or request[0] != "obs":
            return
        try:
            reply = _answer(policy, request[1])
        except BaseException as exc:
            reply = {"error": f"act() raised {describe(exc)}"}
        conn.send_bytes(_encode(reply))


def _fresh_tmp() -> None:
    for entry in Path("/tmp").iterdir():
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                entry.unlink()
    if Path(NUMBA_SEED).is_dir():
        shutil.copytree(NUMBA_SEED, NUMBA_CACHE, dirs_exist_ok=True)


def _kill_leftovers() -> None:
    # In its own PID namespace, kill(-1) reaches every process of the sandbox but this one and
    # bubblewrap's init: whatever the episode's policy started.
    with contextlib.suppress(ProcessLookupError):
        os.kill(-1, signal.SIGKILL)
    with contextlib.suppress(ChildProcessError):
        while os.waitpid(-1, 0)[0]:
            pass


def _watch(pid: int, processes: int) -> tuple[int, str | None]:
    """Wait for the episode's process to end: its exit code (minus the signal that killed it)
    and why it was stopped, if it was. Stops the episode if the sandbox ever holds more than
    ``processes`` processes. RLIMIT_NPROC does that for users other than root, whom the
    kernel exempts; this count holds for root too, checked every 10 ms."""
    pidfd = os.pidfd_open(pid)
    try:
        while not select.select([pidfd], [], [], 0.01)[0]:
            running = sum(1 for p in os.listdir("/proc") if p.isdigit())
            if running > processes + 3:  # + bubblewrap's init, this host, its child
                _kill_leftovers()
                return (
                    -signal.SIGKILL,
                    f"the policy started more than {processes} processes (stopped)",
                )
    finally:
        os.close(pidfd)
    return os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]), None


def _warm_up() -> None:
    # Load the public kernels once, here, so every forked child starts with them compiled.
    from benchmark.api import planning

    grid = np.array([[0, 0, -1], [0, 1, -1], [0, 0, -1]], dtype=np.int8)
    planning.nearest_frontier(grid, (0, 0))
    planning.path_distances(grid, (0, 0))
    planning.information_gain(grid, [(0, 0)])
    planning.is_frontier(grid, (0, 1))


def main(argv: list[str]) -> None:
    fd, folder, entry_point, limits_json = argv
    conn = Connection(int(fd))
    limits = json.loads(limits_json)
    _fresh_tmp()
    _warm_up()
    if limits.pop("preload_torch", False):
        import torch  # noqa: F401  (imported once here instead of in every episode's child)
    conn.send_bytes(b'{"ready":true}')
    while True:
        request = conn.recv()
        if request is None:
            return
        if request[0] != "new":
            continue  # a decision sent to an episode whose process has already gone
        pid = os.fork()
        if pid == 0:
            code = 0
            try:
                _limit(limits)
                _serve_episode(conn, folder, entry_point, request[1])
            except BaseException:
                code = 1
            finally:
                sys.stdout.flush()
                sys.stderr.flush()
                os._exit(code)
        code, reason = _watch(pid, int(limits["processes"]))
        _kill_leftovers()
        _fresh_tmp()
        sys.stdout.flush()
        sys.stderr.flush()
        conn.send_bytes(_encode({"ended": True, "exit_code": code, "reason": reason}))


if __name__ == "__main__":
    main(sys.argv[1:])
