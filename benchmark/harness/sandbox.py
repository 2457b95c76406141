"""The sandbox that untrusted policy code runs in: a bubblewrap (``bwrap``) command line.

bubblewrap is the unprivileged sandboxing tool behind Flatpak, maintained and packaged by every
Linux distribution (Debian: ``bubblewrap``); it builds the sandbox from kernel namespaces, so no
daemon, image or privilege is needed. A sandbox sees, read-only, the system libraries, the Python
environment, the public interface of this package and a private copy of the submission's own
code, weights and data files; it has no network, its own PID, IPC and user namespaces, an empty
private ``/tmp`` and ``/dev/shm`` of bounded size, a read-only root and nothing else of the host:
no datasets, no other submission, no repository. Its processes run as the unprivileged uid
65534 with no capabilities, under a system-call filter (:mod:`benchmark.harness.seccomp`),
whoever runs the harness; as root, that uid is the host's own 65534 (the sandbox's user
namespace maps it so), never root. ``docs/threat-model.md`` says what this protects and what it
does not.
"""

from __future__ import annotations

import contextlib
import functools
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import benchmark
from benchmark.harness.policy_host import NUMBA_CACHE, NUMBA_SEED
from benchmark.harness.seccomp import SeccompUnavailable, filter_fd
from benchmark.numerics import cpu_environment

PACKAGE = Path(benchmark.__file__).resolve().parent

SANDBOX_UID = 65534
"""The uid (and gid) every sandboxed process runs as: ``nobody`` on Debian, Ubuntu and Fedora."""

# The parts of this package a policy process needs: the public interface (and its deprecated
# aliases), the policy host itself and the submission loader it calls, and the bundled learned
# methods' packages (baselines/dme_drl's and baselines/mappo's policies are shells over them)
# with the one module of what they share that their policies import (where each track's
# weights lie). Not the simulator (but for its stdlib-only watchdog), datasets, harness or
# scoring.
PACKAGE_PARTS = (
    "__init__.py",
    "validation.py",
    "geometry.py",
    "planning.py",
    "policy.py",
    "protocol.py",
    "api",
    "harness/__init__.py",
    "harness/policy_host.py",
    "harness/submission.py",
    "harness/seccomp.py",
    "sim/watchdog.py",  # the submission loader's interrupt watch: timing code, no world
    "dme_drl",
    "mappo",
    "learning/__init__.py",
    "learning/tracks.py",
)


class SandboxUnavailable(RuntimeError):
    """The sandbox cannot be built here; the message says what to install or enable."""


@dataclass(frozen=True)
class Limits:
    """Resource limits of one robot's sandbox for one episode."""

    memory_bytes: int | None = 4 << 30
    """Memory of the whole sandbox: each process's address space (RLIMIT_AS) and the resident
    memory of all its processes together (watched by the runner); None: unlimited."""
    processes: int = 32
    """Processes and threads it may start (RLIMIT_NPROC in its own user namespace, and counted
    by the runner)."""
    file_bytes: int = 64 << 20
    """Largest file it may write (RLIMIT_FSIZE)."""
    cpu_seconds: int = 3600
    """CPU time of one episode (RLIMIT_CPU)."""
    tmp_bytes: int = 256 << 20
    """Size of its private ``/tmp``."""
    shm_bytes: int = 64 << 20
    """Size of its private ``/dev/shm``."""


def _system_binds() -> list[str]:
    args: list[str] = ["--ro-bind", "/usr", "/usr"]
    for top in ("/bin", "/sbin", "/lib", "/lib32", "/lib64"):
        path = Path(top)
        if path.is_symlink():
            args += ["--symlink", os.readlink(path), top]
        elif path.is_dir():
            args += ["--ro-bind", top, top]
    for name in ("ld.so.cache", "ld.so.conf", "ld.so.conf.d", "localtime", "nsswitch.conf"):
        if (Path("/etc") / name).exists():
            args += ["--ro-bind", f"/etc/{name}", f"/etc/{name}"]
    return args


def _python_binds() -> list[str]:
    # The interpreter's own prefix and the environment's (a venv holds only site-packages and a
    # link to the interpreter). Binding a folder twice is harmless; sorted for a stable command.
    roots = {Path(sys.base_prefix).resolve(), Path(sys.prefix).resolve()}
    roots |= {Path(p).resolve() for p in sys.path if p.endswith("site-packages")}
    args: list[str] = []
    for root in sorted(r for r in roots if r.is_dir()):
        args += ["--ro-bind", str(root), str(root)]
    return args


def _package_binds(whole: bool = False) -> list[str]:
    # An empty tmpfs over the package, then only its allowed parts: a non-editable install
    # (inside site-packages, already bound) and an editable one (in a checkout) look the same.
    if whole:
        return ["--ro-bind", str(PACKAGE), str(PACKAGE)]
    args = ["--tmpfs", str(PACKAGE)]
    for part in PACKAGE_PARTS:
        path = PACKAGE / part
        if path.exists():
            args += ["--ro-bind", str(path), str(path)]
    return args


def _open_parents(args: list[str]) -> list[str]:
    """``args`` with every folder above a mount point made first, readable by everyone.

    bubblewrap copies a missing parent's mode from the host (``/root`` is 0700), which would
    hide a Python under ``/root`` from the sandbox's unprivileged uid."""
    out: list[str] = []
    made: set[str] = {"/"}
    mounted: list[str] = []
    i = 0
    while i < len(args):
        option = args[i]
        takes = 2 if option in ("--ro-bind", "--bind", "--symlink") else 1
        if option in ("--ro-bind", "--bind", "--tmpfs", "--dev", "--proc", "--symlink", "--dir"):
            dest = args[i + takes]
            for parent in reversed(Path(dest).parents):
                name = str(parent)
                inside = any(name == m or name.startswith(m + "/") for m in mounted)
                if name not in made and not inside:
                    out += ["--perms", "0755", "--dir", name]
                    made.add(name)
            if option in ("--ro-bind", "--bind"):  # folders inside it exist, read-only
                mounted.append(dest)
            made.add(dest)
        if option in ("--perms", "--size"):  # they modify the next option: keep them together
            out += args[i : i + 2]
            i += 2
            continue
        out += args[i : i + 1 + takes]
        i += 1 + takes
    return out


def _as_root() -> bool:
    return hasattr(os, "geteuid") and os.geteuid() == 0


def _identity(fds: list[int]) -> tuple[list[str], list[str]]:
    """The bubblewrap options that make the sandbox's user, and the command prefix that takes
    the sandbox's first process down to it; opened file descriptors are appended to ``fds``.

    A normal user gets a user namespace of its own mapping it to uid 65534, without
    capabilities or further user namespaces. As root, bubblewrap would map the sandbox's uid
    to the host's root; instead it enters a user namespace made here that maps 0 to 0 (so it
    can still bind what root can read) and 65534 to the host's 65534, and ``setpriv`` switches
    to 65534, losing every capability, before anything else runs."""
    if not _as_root():
        options = ["--unshare-user", "--uid", str(SANDBOX_UID), "--gid", str(SANDBOX_UID)]
        return [*options, "--disable-userns", "--cap-drop", "ALL"], []
    setpriv = shutil.which("setpriv")
    unshare = shutil.which("unshare")
    if setpriv is None or unshare is None:
        raise SandboxUnavailable(
            "as root, the sandbox drops to an unprivileged uid with `setpriv` and `unshare` "
            "(util-linux), which are not installed: install util-linux, or run as a normal user"
        )
    fds.append(_user_namespace(unshare))
    drop = [setpriv, f"--reuid={SANDBOX_UID}", f"--regid={SANDBOX_UID}", "--clear-groups"]
    drop += ["--inh-caps=-all", "--bounding-set=-all", "--"]
    keep = ["--cap-add", "CAP_SETUID", "--cap-add", "CAP_SETGID", "--cap-add", "CAP_SETPCAP"]
    return ["--userns", str(fds[-1]), "--cap-drop", "ALL", *keep], drop


def _user_namespace(unshare: str) -> int:
    """A new user namespace mapping uid/gid 0 and 65534 to themselves, as an open descriptor."""
    holder = subprocess.Popen(
        [unshare, "--user", "--", "/bin/sh", "-c", "echo; exec cat > /dev/null"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
    )
    assert holder.stdin is not None and holder.stdout is not None
    try:
        if not holder.stdout.readline():
            raise SandboxUnavailable(
                f"`unshare --user` failed (exit code {holder.wait()}): user namespaces are off"
            )
        for kind in ("uid_map", "gid_map"):
            Path(f"/proc/{holder.pid}/{kind}").write_text(f"0 0 1\n{SANDBOX_UID} {SANDBOX_UID} 1\n")
        return os.open(f"/proc/{holder.pid}/ns/user", os.O_RDONLY | os.O_CLOEXEC)
    finally:
        holder.stdin.close()
        holder.stdout.close()
        holder.wait()


def bwrap_command(
    stage: Path,
    seed: Path,
    limits: Limits,
    command: list[str],
    folder: Path | None = None,
    fds: list[int] | None = None,
    whole_package: bool = False,
) -> list[str]:
    """The full command that runs ``command`` in a sandbox where ``stage`` (a staged copy of the
    submission) appears, read-only, at ``folder`` (default: ``stage``'s own path). Descriptors
    the command needs (the filter, a user namespace) are opened and appended to ``fds``: pass
    them to the process and close them after it started. ``whole_package`` shows the whole
    package, simulator included, not only what a policy needs (the check's one-process
    comparison plays the simulator in its sandbox)."""
    fds = [] if fds is None else fds
    bwrap = _bwrap()
    identity, prefix = _identity(fds)
    try:
        fds.append(filter_fd())
    except SeccompUnavailable as exc:
        raise SandboxUnavailable(str(exc)) from None
    where = str((folder or stage).resolve())
    # /tmp first: a submission folder may itself lie under the host's /tmp, and its binds must
    # land on top of the private tmpfs, not under it.
    mounts = [
        "--perms", "1777", "--size", str(limits.tmp_bytes), "--tmpfs", "/tmp",
        *_system_binds(),
        *_python_binds(),
        *_package_binds(whole_package),
        "--ro-bind", str(stage), where,
        "--ro-bind", str(seed), NUMBA_SEED,
        "--proc", "/proc",
        "--dev", "/dev",
        "--perms", "1777", "--size", str(limits.shm_bytes), "--tmpfs", "/dev/shm",
    ]  # fmt: skip
    return [
        bwrap,
        *identity,
        "--unshare-pid", "--unshare-ipc", "--unshare-net", "--unshare-uts", "--unshare-cgroup-try",
        "--die-with-parent",
        "--new-session",
        "--clearenv",
        "--seccomp", str(fds[-1]),
        *_open_parents(mounts),
        "--remount-ro", "/dev",
        "--remount-ro", "/",
        "--chdir", "/",
        *_env(),
        "--",
        *prefix,
        *command,
    ]  # fmt: skip


def _env() -> list[str]:
    env = {
        "HOME": "/tmp",
        "PATH": "/usr/bin:/bin",
        "NUMBA_CACHE_DIR": NUMBA_CACHE,
        "PYTHONDONTWRITEBYTECODE": "1",
        "OMP_NUM_THREADS": "1",
        **cpu_environment(),  # the host's pinned PyTorch code path (benchmark.numerics)
    }
    return [arg for name, value in env.items() for arg in ("--setenv", name, value)]


def _bwrap() -> str:
    found = shutil.which("bwrap")
    if found is None:
        raise SandboxUnavailable(_HOW_TO_ENABLE["missing"])
    return found


@contextlib.contextmanager
def closing_fds(fds: list[int]) -> Iterator[list[int]]:
    """Close the descriptors :func:`bwrap_command` opened once the sandbox has them."""
    try:
        yield fds
    finally:
        for fd in fds:
            with contextlib.suppress(OSError):
                os.close(fd)


_HOW_TO_ENABLE = {
    "platform": (
        "untrusted code runs only in a bubblewrap sandbox, which needs Linux; this is "
        f"{sys.platform}. Run it on Linux (a VM or CI runner), or run trusted code in process"
    ),
    "missing": (
        "untrusted code runs only in a bubblewrap sandbox, and `bwrap` is not installed: "
        "install it (Debian/Ubuntu: `apt-get install bubblewrap`; Fedora: `dnf install "
        "bubblewrap`) and try again"
    ),
    "userns": (
        "bubblewrap is installed but cannot build the sandbox here ({reason}). Enable "
        "unprivileged user namespaces: `sysctl -w kernel.unprivileged_userns_clone=1` (Debian), "
        "or on Ubuntu 23.10+ `sysctl -w kernel.apparmor_restrict_unprivileged_userns=0`; in a "
        "container, allow the `unshare`/`clone` system calls (e.g. docker --security-opt "
        "seccomp=unconfined) or run the check on the host"
    ),
}


@functools.cache
def sandbox_problem() -> str | None:
    """Why a sandbox cannot be built here, or None when it can (probed once per process, with
    the very options a policy's sandbox gets)."""
    if not sys.platform.startswith("linux"):
        return _HOW_TO_ENABLE["platform"]
    try:
        with tempfile.TemporaryDirectory(prefix="mre-probe-") as empty:
            Path(empty).chmod(0o755)
            fds: list[int] = []
            with closing_fds(fds):
                where = Path(empty)
                probe = bwrap_command(where, where, Limits(), ["/usr/bin/true"], fds=fds)
                done = subprocess.run(
                    probe, capture_output=True, text=True, timeout=30, pass_fds=fds
                )
    except SandboxUnavailable as exc:
        return str(exc)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return _HOW_TO_ENABLE["userns"].format(reason=str(exc))
    if done.returncode != 0:
        reason = (done.stderr.strip().splitlines() or [f"exit code {done.returncode}"])[-1]
        return _HOW_TO_ENABLE["userns"].format(reason=reason)
    return None


def require_sandbox() -> None:
    """Refuse, with what to install or enable, where no sandbox can be built; never fall back."""
    problem = sandbox_problem()
    if problem is not None:
        raise SandboxUnavailable(problem)
