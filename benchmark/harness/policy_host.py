"""The process that serves one robot's policy inside its sandbox, episode after episode.

``python -m benchmark.harness.policy_host FD FOLDER ENTRY_POINT LIMITS_JSON`` runs as the
sandbox's first process, and never runs submission code itself. For each episode the runner
hands it a fresh socket (over the control socket ``FD``); it forks a child that closes the
control socket, enters a session of its own, installs a filter that forbids signalling this
process, and only then imports the submission, builds the robot's policy and answers
observations over the episode's socket. Whatever the child does, when the runner says the
episode is over this process kills every process of the sandbox but itself, empties ``/tmp``
and ``/dev/shm`` (the only writable places) and only then confirms; after the runner's warm-up
episode it first hands back the numba caches that episode compiled, and nothing else. This
process is not dumpable, so a child can neither read nor write its memory. Answers go back as
JSON text, never as pickles.
"""

from __future__ import annotations

import base64
import contextlib
import ctypes
import json
import os
import resource
import select
import shutil
import signal
import socket
import stat
import sys
from multiprocessing.connection import Connection
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from benchmark.api.policy import Action, Observation, RobotContext, describe
from benchmark.harness import seccomp
from benchmark.harness.submission import load_factory

# Paths inside the sandbox, not the host's (bubblewrap mounts them): where the seed of the numba
# cache is mounted read-only, and the writable cache in the episode's private /tmp.
NUMBA_SEED = "/run/mre-numba"
NUMBA_CACHE = "/tmp/numba-cache"
WRITABLE = ("/tmp", "/dev/shm")
"""Everything a sandboxed process can write to (the rest of its root is read-only)."""

HARVEST_BYTES = 32 << 20
"""Most compiled-cache bytes a warm-up episode hands back."""

END_GRACE_S = 0.5
"""How long the end of an episode waits for a child that is exiting anyway (its socket closed)."""

WATCH_EVERY_S = 0.01
MEMORY_EVERY = 5
"""The process count is checked every WATCH_EVERY_S, the memory every MEMORY_EVERY-th time."""

_PR_SET_DUMPABLE = 4


def _plain(value: object) -> object:
    return int(value) if isinstance(value, np.integer) else value


def _answer(policy: Any, payload: tuple) -> dict[str, Any]:
    fields = list(payload)
    fields[3].flags.writeable = False
    fields[6] = MappingProxyType(fields[6])
    action = policy.act(Observation(*fields))
    if not isinstance(action, Action):
        return {"error": f"act() returned {type(action).__name__}, not an Action"}
    # Only numpy integers are made plain; anything else goes back as it is, a tuple marked as
    # one, so the simulator's own check judges what the policy really returned.
    goal: object = action.goal
    reply: dict[str, Any] = {"move": _plain(action.move), "message": action.message}
    if isinstance(goal, tuple | list):
        reply["goal_tuple"] = isinstance(goal, tuple)
        goal = [_plain(v) for v in goal]
    reply["goal"] = goal
    return reply


def _encode(reply: dict[str, Any]) -> bytes:
    try:
        return json.dumps(reply, allow_nan=False).encode()
    except (TypeError, ValueError, RecursionError) as exc:
        return json.dumps({"error": f"the answer is not JSON: {describe(exc)}"}).encode()


def _threads() -> int:
    return sum(len(os.listdir(f"/proc/{p}/task")) for p in _pids(include_self=True))


def _limit(limits: dict[str, int | None]) -> None:
    def cap(kind: int, value: int | None) -> None:
        if value is not None:
            resource.setrlimit(kind, (value, value))

    cap(resource.RLIMIT_AS, limits["memory_bytes"])
    cap(resource.RLIMIT_FSIZE, limits["file_bytes"])
    cap(resource.RLIMIT_CPU, limits["cpu_seconds"])
    # RLIMIT_NPROC counts the threads of the sandbox's uid in its own user namespace (the
    # sandbox never runs as root): what runs now plus the allowance.
    cap(resource.RLIMIT_NPROC, _threads() + int(limits["processes"] or 0))


def _serve_episode(conn: Connection, folder: str, entry_point: str, first: dict) -> None:
    """The child: one policy for one episode, until its socket closes."""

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


def _child(
    control: socket.socket,
    episode: socket.socket,
    guard: Any,
    folder: str,
    entry_point: str,
    fields: dict,
    limits: dict,
) -> None:
    """Cut the episode's process off from the host before any submission code runs."""
    control.close()
    os.setsid()  # its own process group: kill(0) reaches only the episode's processes
    keep = episode.fileno()
    os.closerange(3, keep)
    os.closerange(keep + 1, 1 << 16)
    guard.load()
    _limit(limits)
    _serve_episode(Connection(episode.detach()), folder, entry_point, fields)


def _pids(include_self: bool = False) -> list[int]:
    """The sandbox's processes but bubblewrap's init (and this one, unless asked)."""
    me = os.getpid()
    return [
        int(p)
        for p in os.listdir("/proc")
        if p.isdigit() and int(p) != 1 and (include_self or int(p) != me)
    ]


def _resident(pids: list[int]) -> int:
    """Resident anonymous and shared memory of ``pids``, plus the files in the writable places:
    every byte the episode can hold (pages shared between its processes count in each)."""
    total = 0
    for pid in pids:
        with contextlib.suppress(OSError):
            for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                if line.startswith(("RssAnon:", "RssShmem:")):
                    total += int(line.split()[1]) << 10
    for place in WRITABLE:
        with contextlib.suppress(OSError):
            fs = os.statvfs(place)
            total += (fs.f_blocks - fs.f_bfree) * fs.f_frsize
    return total


def _kill_leftovers() -> None:
    # kill(-1) reaches every process of the sandbox this one may signal: all but itself and
    # bubblewrap's init. The episode's processes cannot stop it: their filter forbids them to
    # signal this process, and none can trace it.
    with contextlib.suppress(ProcessLookupError):
        os.kill(-1, signal.SIGKILL)
    with contextlib.suppress(ChildProcessError):
        while os.waitpid(-1, 0)[0]:
            pass


def _fresh_places() -> None:
    """Empty every writable place, folders a policy made unreadable (chmod 000) too: walking
    top-down, each folder is opened up before the walk goes into it."""
    for place in WRITABLE:
        with contextlib.suppress(OSError):
            for root, dirs, _ in os.walk(place):
                for name in dirs:
                    with contextlib.suppress(OSError):
                        os.chmod(os.path.join(root, name), stat.S_IRWXU)
            for entry in Path(place).iterdir():
                with contextlib.suppress(OSError):
                    if entry.is_dir() and not entry.is_symlink():
                        shutil.rmtree(entry, ignore_errors=True)
                    else:
                        entry.unlink()


def seed_cache() -> None:
    """The compiled kernels the runner seeds, copied where numba writes (read at each episode's
    start: the runner adds the submission's own after its warm-up episode). Outside a sandbox
    there is no seed, and nothing is copied."""
    if Path(NUMBA_SEED).is_dir():
        shutil.copytree(NUMBA_SEED, NUMBA_CACHE, dirs_exist_ok=True)


def _harvest() -> dict[str, str]:
    """The numba caches the episode compiled (``<folder>/<file>.nbi|.nbc``, at most
    HARVEST_BYTES in all), base64-encoded: what the runner seeds later episodes with after its
    warm-up episode. Nothing else the episode wrote leaves the sandbox."""
    found: dict[str, str] = {}
    total = 0
    for path in sorted(Path(NUMBA_CACHE).glob("*/*")):
        if path.suffix not in (".nbi", ".nbc") or not path.is_file() or path.is_symlink():
            continue
        data = path.read_bytes()
        total += len(data)
        if total > HARVEST_BYTES:
            break
        found[f"{path.parent.name}/{path.name}"] = base64.b64encode(data).decode()
    return found


def _watch(pid: int, control: socket.socket, limits: dict) -> tuple[int | None, str | None]:
    """Watch the episode until the runner says it is over (control readable): the child's exit
    code if it has ended (minus the signal that killed it) and why it was stopped, if it was.
    Stops the episode if the sandbox ever holds more than ``processes`` processes or more than
    ``memory_bytes`` of memory."""
    processes = int(limits["processes"])
    memory = limits["memory_bytes"]
    pidfd = os.pidfd_open(pid)
    code: int | None = None
    reason: str | None = None
    ticks = 0
    try:
        while True:
            watched = [control.fileno()] + ([pidfd] if pidfd >= 0 else [])
            ready = select.select(watched, [], [], WATCH_EVERY_S)[0]
            if pidfd >= 0 and pidfd in ready and code is None:
                code = os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
                os.close(pidfd)
                pidfd = -1
            if control.fileno() in ready:
                if code is None and pidfd >= 0 and select.select([pidfd], [], [], END_GRACE_S)[0]:
                    # the runner saw the episode's socket close as the child died: its status
                    code = os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
                return code, reason
            if reason is not None:
                continue
            ticks += 1
            pids = _pids()
            if len(pids) > processes:
                reason = f"the policy started more than {processes} processes (stopped)"
            elif memory is not None and ticks % MEMORY_EVERY == 0 and _resident(pids) > memory:
                reason = f"the policy used more than {memory >> 20} MiB of memory (stopped)"
            if reason is not None:
                _kill_leftovers()
                code = -signal.SIGKILL if code is None else code
                if pidfd >= 0:
                    os.close(pidfd)
                    pidfd = -1
            if pidfd < 0 and code is not None and reason is None:
                # the child is gone; block until the runner ends the episode
                select.select([control], [], [])
                return code, reason
    finally:
        if pidfd >= 0:
            os.close(pidfd)


def _warm_up() -> None:
    # Load the public kernels once, here, so every forked child starts with them loaded.
    from benchmark.api import planning

    grid = np.array([[0, 0, -1], [0, 1, -1], [0, 0, -1]], dtype=np.int8)
    grid.flags.writeable = False  # as an observation's map is: the types the cache holds
    planning.nearest_frontier(grid, (0, 0))
    planning.path_distances(grid, (0, 0))
    planning.information_gain(grid, [(0, 0)])
    planning.is_frontier(grid, (0, 1))


def _shared_writable() -> list[str]:
    """Writable shared mappings of this process: a forked child could change them for the next
    episode's child, so the host refuses to serve while it has any."""
    return [
        line
        for line in Path("/proc/self/maps").read_text().splitlines()
        if line.split()[1].startswith("rw") and line.split()[1].endswith("s")
    ]


def main(argv: list[str]) -> None:
    fd, folder, entry_point, limits_json = argv
    control = socket.socket(fileno=int(fd))  # select() and the episodes' descriptors
    conn = Connection(os.dup(control.fileno()))  # requests and replies, framed
    limits = json.loads(limits_json)
    ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_DUMPABLE, 0, 0, 0, 0)
    guard = seccomp.Guard(os.getpid())
    _fresh_places()
    seed_cache()
    if limits.pop("warm_kernels", True):
        _warm_up()
    if limits.pop("preload_torch", False):
        import torch  # noqa: F401  (imported once here instead of in every episode's child)
    shared = _shared_writable()
    if shared:
        conn.send_bytes(
            _encode({"error": f"the policy host holds writable shared memory: {shared[0]}"})
        )
        return
    conn.send_bytes(_encode({"ready": True}))
    while True:
        request = conn.recv()
        if request is None or request[0] != "new":
            return
        _, fds, _, _ = socket.recv_fds(control, 1, 1)
        if len(fds) != 1:
            return
        episode = socket.socket(fileno=fds[0])
        with contextlib.suppress(OSError):
            seed_cache()
        pid = os.fork()
        if pid == 0:
            code = 0
            try:
                _child(control, episode, guard, folder, entry_point, request[1], limits)
            except BaseException:
                code = 1
            finally:
                sys.stdout.flush()
                sys.stderr.flush()
                os._exit(code)
        episode.close()
        exit_code, reason = _watch(pid, control, limits)
        ending = conn.recv()
        if ending is None:
            return
        _kill_leftovers()
        reply: dict[str, Any] = {"ended": True, "exit_code": exit_code, "reason": reason}
        if len(ending) > 1 and ending[1] == "harvest":
            reply["cache"] = _harvest()
        _fresh_places()
        sys.stdout.flush()
        sys.stderr.flush()
        conn.send_bytes(_encode(reply))


if __name__ == "__main__":
    main(sys.argv[1:])
