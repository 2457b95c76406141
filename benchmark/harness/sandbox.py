"""The sandbox that untrusted policy code runs in: a bubblewrap (``bwrap``) command line.

bubblewrap is the unprivileged sandboxing tool behind Flatpak, maintained and packaged by every
Linux distribution (Debian: ``bubblewrap``); it builds the sandbox from kernel namespaces, so no
daemon, image or privilege is needed. A sandbox sees, read-only, the system libraries, the Python
environment, the public interface of this package and the submission's own code, weights and
data files; it has no network, its own PID namespace (its ``/proc`` shows only itself), an empty
private ``/tmp`` and nothing else of the host: no datasets, no other submission, no repository.
``docs/threat-model.md`` says what this protects and what it does not.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import benchmark
from benchmark.harness.policy_host import NUMBA_CACHE, NUMBA_SEED
from benchmark.numerics import cpu_environment

PACKAGE = Path(benchmark.__file__).resolve().parent

# The parts of this package a policy process needs: the public interface (and its deprecated
# aliases), the policy host itself and the submission loader it calls, and the bundled learned
# methods' packages (baselines/dme_drl's and baselines/mappo's policies are shells over them).
# Not the simulator, datasets, harness or scoring.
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
    "dme_drl",
    "mappo",
)


class SandboxUnavailable(RuntimeError):
    """The sandbox cannot be built here; the message says what to install or enable."""


@dataclass(frozen=True)
class Limits:
    """Resource limits of one policy process (per robot and episode)."""

    memory_bytes: int | None = 4 << 30
    """Address space (RLIMIT_AS); None: unlimited."""
    processes: int = 32
    """Processes it may start (RLIMIT_NPROC, above those its user already runs)."""
    file_bytes: int = 64 << 20
    """Largest file it may write (RLIMIT_FSIZE)."""
    cpu_seconds: int = 3600
    """CPU time of one episode (RLIMIT_CPU)."""
    tmp_bytes: int = 256 << 20
    """Size of its private ``/tmp``."""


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


def _package_binds() -> list[str]:
    # An empty tmpfs over the package, then only its allowed parts: a non-editable install
    # (inside site-packages, already bound) and an editable one (in a checkout) look the same.
    args = ["--tmpfs", str(PACKAGE)]
    for part in PACKAGE_PARTS:
        path = PACKAGE / part
        if path.exists():
            args += ["--ro-bind", str(path), str(path)]
    return args


def submission_binds(folder: Path, files: Iterable[Path]) -> list[str]:
    """Bind exactly ``files`` of the submission folder, read-only, at their own paths."""
    root = folder.resolve()
    args: list[str] = []
    for path in sorted(files):
        full = (root / path).resolve()
        if root not in full.parents:
            raise SandboxUnavailable(f"{root / path}: leaves the submission folder")
        args += ["--ro-bind", str(full), str(full)]
    return args


def numba_seed(folder: Path, stage: Path) -> Path:
    """Copy the compiled-code caches of this package's public kernels and of the submission
    into ``stage``, laid out as numba's cache directory, so a sandbox loads instead of
    compiling them. They are copies: what a policy writes into its cache stays in its /tmp."""
    stage.mkdir(parents=True, exist_ok=True)
    for source_dir in [
        PACKAGE / "api",
        *sorted({p.parent for p in folder.resolve().rglob("*.py")}),
    ]:
        cache = source_dir / "__pycache__"
        if not cache.is_dir():
            continue
        # numba's user-provided locator: CACHE_DIR / "<parent>_<sha1(absolute source dir)>".
        sub = f"{source_dir.name}_{hashlib.sha1(str(source_dir).encode()).hexdigest()}"
        for entry in cache.iterdir():
            if entry.suffix in (".nbi", ".nbc") and entry.is_file():
                (stage / sub).mkdir(exist_ok=True)
                shutil.copyfile(entry, stage / sub / entry.name)
    return stage


def bwrap_command(
    folder: Path, files: Iterable[Path], seed: Path, limits: Limits, command: list[str]
) -> list[str]:
    """The full command that runs ``command`` in a sandbox over the submission ``folder``."""
    # /tmp first: a submission folder may itself lie under the host's /tmp, and its binds must
    # land on top of the private tmpfs, not under it.
    return [
        _bwrap(),
        "--unshare-all",
        "--die-with-parent",
        "--new-session",
        "--clearenv",
        "--size",
        str(limits.tmp_bytes),
        "--tmpfs",
        "/tmp",
        *_system_binds(),
        *_python_binds(),
        *_package_binds(),
        *submission_binds(folder, files),
        "--ro-bind",
        str(seed),
        NUMBA_SEED,
        "--proc",
        "/proc",
        "--dev",
        "/dev",
        "--chdir",
        "/",
        *_env(),
        "--",
        *command,
    ]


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
        "bubblewrap is installed but cannot create namespaces here ({reason}). Enable "
        "unprivileged user namespaces: `sysctl -w kernel.unprivileged_userns_clone=1` (Debian), "
        "or on Ubuntu 23.10+ `sysctl -w kernel.apparmor_restrict_unprivileged_userns=0`; in a "
        "container, allow the `unshare`/`clone` system calls (e.g. docker --security-opt "
        "seccomp=unconfined) or run the check on the host"
    ),
}


@functools.cache
def sandbox_problem() -> str | None:
    """Why a sandbox cannot be built here, or None when it can (probed once per process)."""
    if not sys.platform.startswith("linux"):
        return _HOW_TO_ENABLE["platform"]
    try:
        bwrap = _bwrap()
    except SandboxUnavailable as exc:
        return str(exc)
    probe = [bwrap, "--unshare-all", "--die-with-parent", *_system_binds(), "--proc", "/proc"]
    try:
        done = subprocess.run(
            [*probe, "--", "/usr/bin/true"], capture_output=True, text=True, timeout=30
        )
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
