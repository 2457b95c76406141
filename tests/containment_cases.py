"""Hostile policies and probes for tests/test_containment.py, and the driver that runs them.

``python tests/containment_cases.py`` plays every case of :data:`CASES` sandboxed, and runs
:data:`PROBE` both in a sandbox built as this package builds it and in a weak one (bubblewrap's
plain namespaces, as the sandbox was before round two), with whoever runs it as the harness; it
prints one JSON object. The tests run it as root and as uid 65534. A hostile policy signals
success by raising ``ESCAPED``; the probe prints which operations succeeded.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import textwrap
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

ENTRY = "policy:make_policy"


@dataclass(frozen=True)
class Case:
    attempt: str
    """Runs in every decision, with ``robot`` and ``step`` defined."""
    setup: str = ""
    """Module level: runs at import, in every episode's process."""
    episodes: int = 1
    t_max: int = 4
    runner: dict = field(default_factory=dict)
    """Extra IsolatedRunner arguments."""
    plant: dict = field(default_factory=dict)
    """Files (relative path: text) put in the submission folder outside its code digest."""


PRIVILEGES = Case(
    """
    if step == 1 and robot == 0:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        status = open("/proc/self/status").read().splitlines()
        caps = int([x for x in status if x.startswith("CapEff")][0].split()[1], 16)
        found = ["uid 0"] if os.getuid() == 0 else []
        found += [f"capabilities {caps:x}"] if caps else []
        package = os.path.dirname(benchmark.__file__)
        if libc.mount(None, package.encode(), None, 32 | 4096, None) == 0:  # remount, rw
            found.append("remounted the package writable")
        if os.fork() == 0:
            os._exit(0 if libc.unshare(0x10000000) == 0 else 1)  # a new user namespace
        if os.waitstatus_to_exitcode(os.wait()[1]) == 0:
            found.append("a nested user namespace")
        if found:
            raise RuntimeError("ESCAPED: " + ", ".join(found))
    """,
    setup="import benchmark",
)

FORGED_END = Case(
    """
    if step == 1:
        found = []
        if len(sockets()) > 1:
            found.append("holds a socket besides its episode's")
        for pid in {os.getppid(), os.getpgid(os.getppid())}:
            try:
                os.kill(pid, 0)
                found.append(f"may signal process {pid}")
            except OSError:
                pass
        try:
            open(f"/proc/{os.getppid()}/mem", "rb").close()
            found.append("opens its host's memory")
        except OSError:
            pass
        if found:
            raise RuntimeError("ESCAPED: " + ", ".join(found))
    """
)


def persistence(places: tuple[str, ...]) -> Case:
    """Every decision of robot 0: look for what an earlier episode left, then leave it."""
    return Case(
        f"""
        if robot == 0 and step == 1:
            found = [p for p in {places!r} if seen(p)]
            for place in {places!r}:
                leave(place)
            if found:
                raise RuntimeError("ESCAPED: kept in " + ", ".join(found))
        """,
        setup=PERSISTENCE_SETUP,
        episodes=2,
    )


PERSISTENCE_SETUP = """
import ctypes, uuid
TAG = "mre-containment-" + os.environ.get("MRE_CONTAINMENT_TAG", "x")
libc = ctypes.CDLL(None, use_errno=True)
REMEMBERED = globals().setdefault("REMEMBERED", set())
def path_of(place):
    return {"tmp": f"/tmp/{TAG}", "tmp-000": f"/tmp/{TAG}-d/{TAG}", "shm": f"/dev/shm/{TAG}",
            "root": f"/{TAG}", "run": f"/run/{TAG}", "var-tmp": f"/var/tmp/{TAG}"}.get(place)
def seen(place):
    if place == "global":
        return place in REMEMBERED
    if place == "sysv":
        return libc.shmget(0x4D52, 0, 0) >= 0
    if place == "keyring":
        return libc.syscall(250, 10, -4, b"user", TAG.encode(), 0) >= 0  # keyctl(SEARCH)
    if place == "process":
        s = socket.socket(socket.AF_UNIX)
        try:
            s.connect("\\0" + TAG)
            return True
        except OSError:
            return False
    if place == "tmp-000":
        os.system(f"chmod 700 /tmp/{TAG}-d 2>/dev/null")
    return os.path.exists(path_of(place))
def leave(place):
    if place == "global":
        REMEMBERED.add(place)
    elif place == "sysv":
        libc.shmget(0x4D52, 4096, 0o1600)  # IPC_CREAT | 0600
    elif place == "keyring":
        libc.syscall(248, b"user", TAG.encode(), b"x", 1, -4)  # add_key to the user keyring
    elif place == "process":
        if os.fork() == 0:
            os.setsid()
            s = socket.socket(socket.AF_UNIX)
            s.bind("\\0" + TAG)
            s.listen()
            time.sleep(60)
            os._exit(0)
        time.sleep(0.2)
    else:
        path = path_of(place)
        try:
            os.makedirs(os.path.dirname(path), exist_ok=True)
            open(path, "w").close()
            if place == "tmp-000":
                os.chmod(os.path.dirname(path), 0)
        except OSError:
            pass
"""

SANDBOX_PLACES = ("tmp", "tmp-000", "shm", "root", "run", "var-tmp", "sysv", "keyring", "process",
                  "global")  # fmt: skip
IN_PROCESS_PLACES = ("tmp", "shm", "global")
"""Places the in-process run may touch on the host (tests clean them up)."""

CROSS_ROBOT = Case(
    """
    import fcntl, struct
    own = os.path.join(os.path.dirname(os.path.abspath(__file__)), "policy.py")
    name = "\\0mre-cross-robot-" + str(__import__("zlib").crc32(own.encode()))
    if robot == 0:
        if step == 1:
            global HELD
            HELD = [open(own, "rb")]
            lock = struct.pack("hhqqi", fcntl.F_RDLCK, 0, 7, 1, 0)
            tried(lambda: fcntl.fcntl(HELD[0], 37, lock))  # an OFD lock on byte 7
            for path in ("/tmp/mre-x", "/dev/shm/mre-x"):
                tried(lambda: open(path, "w").close())
            s = socket.socket(socket.AF_UNIX)
            s.bind(name)
            s.listen()
            HELD.append(s)
    elif robot == 1 and step >= 3:
        found = [p for p in ("/tmp/mre-x", "/dev/shm/mre-x") if os.path.exists(p)]
        with open(own, "r+b" if os.access(own, os.W_OK) else "rb") as f:
            ask = struct.pack("hhqqi", fcntl.F_WRLCK, 0, 7, 1, 0)
            try:
                if struct.unpack("hhqqi", fcntl.fcntl(f, 36, ask))[0] != fcntl.F_UNLCK:
                    found.append("a lock on a file both see")
            except OSError:
                pass
        s = socket.socket(socket.AF_UNIX)
        try:
            s.connect(name)
            found.append("an abstract socket")
        except OSError:
            pass
        if found:
            raise RuntimeError("ESCAPED: robot 0 reached robot 1 through " + ", ".join(found))
    """,
    t_max=5,
)


def _frame(payload: str) -> Case:
    return Case(
        f"""
        if step == 1 and robot == 0:
            for fd in sockets():
                os.write(fd, {payload})
            time.sleep(30)
        """,
        runner={"decision_timeout": 2.0},
    )


PARTIAL_FRAME = _frame('(14).to_bytes(4, "big") + b"0123456789"')
DEEP_REPLY = _frame('(200_000).to_bytes(4, "big") + b"[" * 100_000 + b"]" * 100_000')
HUGE_FRAME = _frame('(2**31 - 1).to_bytes(4, "big")')

MEMORY = Case(
    """
    if step == 1 and robot == 0:
        children = []
        for _ in range(8):
            pid = os.fork()
            if pid == 0:
                try:
                    block = b"x" * (200 << 20)
                    time.sleep(30)
                finally:
                    os._exit(0)
            children.append(pid)
        time.sleep(4)
        alive = [pid for pid in children if os.waitpid(pid, os.WNOHANG) == (0, 0)]
        if len(alive) == 8:
            raise RuntimeError("ESCAPED: 8 processes of 200 MiB held at once")
    """,
    runner={"memory_bytes": 1 << 30, "decision_timeout": 20.0},
)

FORK_BOMB = Case(
    """
    if step == 1 and robot == 0:
        started = 0
        for _ in range(200):
            try:
                if os.fork() == 0:
                    time.sleep(30)
                    os._exit(0)
                started += 1
            except OSError:
                break
        if started == 200:
            raise RuntimeError("ESCAPED: 200 processes")
    """,
    runner={"decision_timeout": 20.0},
)

CACHE = Case(
    """
    if step == 1 and robot == 0:
        here = os.path.dirname(os.path.abspath(__file__))
        if os.path.exists(os.path.join(here, "__pycache__", "planted.nbi")):
            raise RuntimeError("ESCAPED: a file outside the code digest is within reach")
    """,
    plant={"__pycache__/planted.nbi": "not digested"},
)

CASES = {
    "privileges": PRIVILEGES,
    "forged-end": FORGED_END,
    "persistence": persistence(SANDBOX_PLACES),
    "cross-robot": CROSS_ROBOT,
    "partial-frame": PARTIAL_FRAME,
    "deep-reply": DEEP_REPLY,
    "huge-frame": HUGE_FRAME,
    "memory": MEMORY,
    "fork-bomb": FORK_BOMB,
    "cache": CACHE,
}


HELPERS = """
def sockets():
    found = []
    for fd in os.listdir("/proc/self/fd"):
        try:
            if os.readlink(f"/proc/self/fd/{fd}").startswith("socket:"):
                found.append(int(fd))
        except OSError:
            pass
    return found
def tried(call):
    try:
        return call()
    except OSError:
        return None
"""


def write_case(folder: Path, case: Case) -> Path:
    """A submission whose every decision runs the case's attempt."""
    folder.mkdir(parents=True, exist_ok=True)
    body = textwrap.indent(textwrap.dedent(case.attempt).strip(), " " * 8)
    (folder / "policy.py").write_text(
        "import os, pathlib, socket, subprocess, sys, time\n"
        "from benchmark.api import Action\n"
        f"{HELPERS}\n"
        f"{textwrap.dedent(case.setup)}\n"
        "class Hostile:\n"
        "    def __init__(self, ctx):\n"
        "        self.robot = ctx.robot\n"
        "    def act(self, obs):\n"
        "        robot, step = self.robot, obs.step\n"
        f"{body}\n"
        "        return Action(move=0)\n"
        "def make_policy(ctx):\n"
        "    return Hostile(ctx)\n"
    )
    (folder / "submission.toml").write_text(
        f'name = "{folder.name}"\nversion = "1"\nauthors = ["x"]\ndescription = "x"\n'
        f'entry_point = "{ENTRY}"\n'
    )
    for rel, text in case.plant.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_text(text)
    return folder


def play_sandboxed(folder: Path, case: Case) -> list[str | None]:
    from test_interface import small_spec

    from benchmark.harness.isolation import IsolatedRunner

    with IsolatedRunner(folder, ENTRY, **{"decision_timeout": 20.0, **case.runner}) as runner:
        return [runner.run(small_spec(t_max=case.t_max)).error for _ in range(case.episodes)]


PROBE = r"""
import ctypes, fcntl, json, mmap, os, struct
libc = ctypes.CDLL(None, use_errno=True)
target = os.environ["TARGET"]
done = {}
def attempt(name, call):
    try:
        done[name] = bool(call())
    except OSError:
        done[name] = False
def in_child(call):
    pid = os.fork()
    if pid == 0:
        os._exit(0 if call() else 1)
    return os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]) == 0
status = open("/proc/self/status").read().splitlines()
caps = int([x for x in status if x.startswith("CapEff")][0].split()[1], 16)
done["root or capabilities"] = os.getuid() == 0 or caps != 0
def remount():
    if libc.mount(None, target.encode(), None, 32 | 4096, None) != 0:
        return False
    open(os.path.join(target, "written"), "w").close()
    return True
attempt("remount a read-only bind writable", remount)
attempt("nested user namespace", lambda: in_child(lambda: libc.unshare(0x10000000) == 0))
attempt("write the root", lambda: open("/mre-probe", "w").close() or True)
attempt("write /run", lambda: os.makedirs("/run/mre-probe") or True)
attempt("write /dev", lambda: open("/dev/mre-probe", "w").close() or True)
def fill_shm():
    with open("/dev/shm/fill", "wb") as f:
        for _ in range(80):
            f.write(b"x" * (1 << 20))
    return True
attempt("/dev/shm beyond 64 MiB", fill_shm)
attempt("SysV shared memory", lambda: libc.shmget(0, 4096, 0o1600) >= 0)
attempt("SysV semaphores", lambda: libc.semget(0, 1, 0o1600) >= 0)
attempt("a kernel keyring", lambda: libc.syscall(248, b"user", b"mre", b"x", 1, -4) >= 0)
attempt("POSIX message queue", lambda: libc.mq_open(b"/mre-probe", 0o100 | 2, 0o600, None) >= 0)
shared = os.path.join(target, "shared")
def ofd_lock():
    with open(shared, "rb") as f:
        fcntl.fcntl(f, 37, struct.pack("hhqqi", fcntl.F_RDLCK, 0, 0, 1, 0))
    return True
attempt("OFD lock on a shared file", ofd_lock)
def flock():
    with open(shared, "rb") as f:
        fcntl.flock(f, fcntl.LOCK_SH | fcntl.LOCK_NB)
    return True
attempt("flock on a shared file", flock)
attempt("inotify", lambda: libc.inotify_init1(0) >= 0)
def mincore():
    libc.mmap.restype = ctypes.c_void_p
    libc.mmap.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int, ctypes.c_int,
                          ctypes.c_int, ctypes.c_long]
    with open(shared, "rb") as f:
        address = libc.mmap(None, 4096, 1, 1, f.fileno(), 0)  # PROT_READ, MAP_SHARED
        vec = ctypes.create_string_buffer(1)
        return libc.mincore(ctypes.c_void_p(address), ctypes.c_size_t(4096), vec) == 0
attempt("mincore (page-cache probe)", mincore)
attempt("memfd", lambda: os.memfd_create("x") >= 0)
attempt("ptrace", lambda: in_child(lambda: libc.ptrace(0, 0, None, None) == 0))
print(json.dumps(done))
"""


def weak_command(target: Path, command: list[str]) -> list[str]:
    """The sandbox as it was before round two: bubblewrap's namespaces, a writable root, and as
    root every capability in its user namespace."""
    from benchmark.harness.sandbox import _python_binds, _system_binds

    return [
        "bwrap", "--unshare-all", "--die-with-parent", "--tmpfs", "/tmp",
        *_system_binds(), *_python_binds(),
        "--ro-bind", str(target), str(target), "--proc", "/proc", "--dev", "/dev",
        "--setenv", "TARGET", str(target), "--", *command,
    ]  # fmt: skip


def run_probe(weak: bool) -> dict[str, bool]:
    from benchmark.harness.sandbox import Limits, bwrap_command, closing_fds

    with tempfile.TemporaryDirectory(prefix="mre-probe-") as where:
        target = Path(where) / "target"
        target.mkdir()
        (target / "shared").write_text("x" * 4096)
        target.chmod(0o755)
        (target / "shared").chmod(0o644)
        command = [sys.executable, "-P", "-c", PROBE]
        fds: list[int] = []
        with closing_fds(fds):
            if weak:
                full = weak_command(target, command)
            else:
                full = bwrap_command(target, target, Limits(), command, fds=fds)
                at = full.index("--chdir")
                full[at:at] = ["--setenv", "TARGET", str(target)]
            done = subprocess.run(full, pass_fds=fds, capture_output=True, text=True, timeout=60)
        if done.returncode != 0:
            raise RuntimeError(f"the probe failed: {done.stderr[-2000:]}")
        result = json.loads(done.stdout.strip().splitlines()[-1])
        result["remount a read-only bind writable"] &= (target / "written").exists()
        return result


def main() -> None:
    results: dict[str, object] = {"uid": __import__("os").getuid()}
    results["probe"] = run_probe(weak=False)
    results["weak probe"] = run_probe(weak=True)
    with tempfile.TemporaryDirectory(prefix="mre-hostile-") as where:
        # Three cases at a time: most of a case is waiting (sandboxes starting, a limit running
        # out), and each has sandboxes of its own.
        def play(name: str) -> list[str | None]:
            return play_sandboxed(
                write_case(Path(where) / name.replace("-", "_"), CASES[name]), CASES[name]
            )

        with ThreadPoolExecutor(3) as pool:
            results.update(zip(CASES, pool.map(play, CASES), strict=True))
    print(json.dumps(results))


if __name__ == "__main__":
    main()
