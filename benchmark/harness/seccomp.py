"""The system calls a sandboxed policy may not make: a seccomp filter, built with libseccomp.

bubblewrap loads the filter (``--seccomp FD``) just before it starts the sandbox's first
process, so everything in the sandbox runs under it and nothing can lift it. A denied call fails
with ``EPERM`` (``clone3`` with ``ENOSYS``, so the C library falls back to ``clone``, whose flags
the filter can read); nothing is killed, so a library that merely probes a call still works.
The filter is compiled by libseccomp (the library behind systemd's, Docker's and Flatpak's
filters, present wherever systemd is), which knows each architecture's call numbers; where it is
missing the sandbox refuses to start rather than run without the filter. ``docs/threat-model.md``
lists the calls and why.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import functools
import os
import tempfile

DENIED: dict[str, tuple[str, ...]] = {
    "changing what the sandbox sees (mounts, namespaces, its root)": (
        "mount", "umount2", "pivot_root", "chroot", "move_mount", "open_tree", "fsopen",
        "fsconfig", "fsmount", "fspick", "mount_setattr", "unshare", "setns",
    ),
    "reaching into another process": (
        "ptrace", "process_vm_readv", "process_vm_writev", "pidfd_getfd", "kcmp",
    ),
    "kernel-held state that outlives a process: keyrings, SysV and POSIX IPC": (
        "keyctl", "add_key", "request_key",
        "shmget", "shmat", "shmdt", "shmctl", "semget", "semop", "semtimedop", "semctl",
        "msgget", "msgsnd", "msgrcv", "msgctl",
        "mq_open", "mq_unlink", "mq_timedsend", "mq_timedreceive", "mq_notify", "mq_getsetattr",
    ),
    "signals through files every sandbox shares read-only (locks, watches, the page cache)": (
        "flock", "inotify_init", "inotify_init1", "fanotify_init", "mincore", "cachestat",
        "name_to_handle_at", "open_by_handle_at",
    ),
    "memory that no process's size counts": ("memfd_create", "memfd_secret"),
    "kernel interfaces a policy never needs": (
        "bpf", "perf_event_open", "userfaultfd", "io_uring_setup", "io_uring_enter",
        "io_uring_register", "kexec_load", "kexec_file_load", "init_module", "finit_module",
        "delete_module", "reboot", "swapon", "swapoff", "acct", "quotactl", "syslog",
        "settimeofday", "clock_settime", "clock_adjtime", "adjtimex", "sethostname",
        "setdomainname", "vhangup", "lookup_dcookie", "iopl", "ioperm",
    ),
}  # fmt: skip
"""Calls refused outright, grouped by why."""

# fcntl commands refused: record locks and open-file-description locks (a lock on a file two
# sandboxes both see is a message between them), leases and directory notifications.
_FCNTL_DENIED = (5, 6, 7, 36, 37, 38, 1024, 1025, 1026)
# clone flags refused: every new namespace (a nested user namespace above all).
_CLONE_NEW = (0x00020000, 0x04000000, 0x08000000, 0x10000000, 0x20000000, 0x40000000, 0x02000000)
_RWF_NOWAIT = 0x8  # preadv2's "only if cached": a page-cache probe

_SCMP_ACT_ALLOW = 0x7FFF0000
_SCMP_CMP_MASKED_EQ = 7


class _ArgCmp(ctypes.Structure):
    _fields_ = [
        ("arg", ctypes.c_uint),
        ("op", ctypes.c_int),
        ("datum_a", ctypes.c_uint64),
        ("datum_b", ctypes.c_uint64),
    ]


class SeccompUnavailable(RuntimeError):
    """The filter cannot be built here; the message says what to install."""


def _errno_action(code: int) -> int:
    return 0x00050000 | (code & 0xFFFF)


@functools.cache
def _libseccomp() -> ctypes.CDLL:
    try:
        lib = ctypes.CDLL("libseccomp.so.2", use_errno=True)
    except OSError:
        lib = None
    name = None if lib is not None else ctypes.util.find_library("seccomp")
    try:
        lib = lib or ctypes.CDLL(name or "libseccomp.so.2", use_errno=True)
    except OSError:
        raise SeccompUnavailable(
            "the sandbox's system-call filter needs libseccomp, which is not installed: install "
            "it (Debian/Ubuntu: `apt-get install libseccomp2`; Fedora: `dnf install libseccomp`)"
        ) from None
    lib.seccomp_init.restype = ctypes.c_void_p
    lib.seccomp_init.argtypes = [ctypes.c_uint32]
    lib.seccomp_release.argtypes = [ctypes.c_void_p]
    lib.seccomp_syscall_resolve_name.restype = ctypes.c_int
    lib.seccomp_syscall_resolve_name.argtypes = [ctypes.c_char_p]
    lib.seccomp_rule_add_array.restype = ctypes.c_int
    lib.seccomp_rule_add_array.argtypes = [
        ctypes.c_void_p, ctypes.c_uint32, ctypes.c_int, ctypes.c_uint, ctypes.POINTER(_ArgCmp),
    ]  # fmt: skip
    lib.seccomp_export_bpf.restype = ctypes.c_int
    lib.seccomp_export_bpf.argtypes = [ctypes.c_void_p, ctypes.c_int]
    lib.seccomp_load.restype = ctypes.c_int
    lib.seccomp_load.argtypes = [ctypes.c_void_p]
    return lib


def _add(lib: ctypes.CDLL, ctx: int, action: int, name: str, *conditions: _ArgCmp) -> bool:
    """Add one rule; False where this architecture or libseccomp has no such call."""
    number = lib.seccomp_syscall_resolve_name(name.encode())
    if number < 0:  # unknown here (__NR_SCMP_ERROR) or a call this architecture lacks
        return False
    array = (_ArgCmp * len(conditions))(*conditions) if conditions else None
    code = lib.seccomp_rule_add_array(ctx, action, number, len(conditions), array)
    if code < 0:
        raise SeccompUnavailable(f"libseccomp refused the rule for {name}: {os.strerror(-code)}")
    return True


@functools.cache
def filter_program() -> bytes:
    """The compiled filter (classic BPF, for the machine's own architecture), built once."""
    lib = _libseccomp()
    ctx = lib.seccomp_init(_SCMP_ACT_ALLOW)
    if not ctx:
        raise SeccompUnavailable("libseccomp could not start a filter (seccomp_init failed)")
    try:
        eperm = _errno_action(errno.EPERM)
        for names in DENIED.values():
            for name in names:
                _add(lib, ctx, eperm, name)
        _add(lib, ctx, _errno_action(errno.ENOSYS), "clone3")
        for flag in _CLONE_NEW:
            _add(lib, ctx, eperm, "clone", _ArgCmp(0, _SCMP_CMP_MASKED_EQ, flag, flag))
        for command in _FCNTL_DENIED:
            _add(lib, ctx, eperm, "fcntl", _int_is(1, command))
        for call in ("preadv2", "pwritev2"):
            _add(lib, ctx, eperm, call, _ArgCmp(5, _SCMP_CMP_MASKED_EQ, _RWF_NOWAIT, _RWF_NOWAIT))
        with tempfile.TemporaryFile() as out:
            code = lib.seccomp_export_bpf(ctx, out.fileno())
            if code < 0:
                raise SeccompUnavailable(f"libseccomp could not export the filter: {code}")
            out.seek(0)
            return out.read()
    finally:
        lib.seccomp_release(ctx)


def filter_fd() -> int:
    """A fresh file descriptor to read the filter from (bubblewrap reads it to its end); the
    caller passes it to the sandbox and closes it."""
    program = filter_program()
    read, write = os.pipe()
    try:
        os.write(write, program)  # a few KiB: far below a pipe's buffer
    finally:
        os.close(write)
    return read


def _int_is(arg: int, value: int) -> _ArgCmp:
    # pid_t and ioctl/fcntl commands are 32-bit ints to the kernel: compare only those bits
    return _ArgCmp(arg, _SCMP_CMP_MASKED_EQ, 0xFFFFFFFF, value & 0xFFFFFFFF)


class Guard:
    """A second filter, which an episode's process loads (on top of the sandbox's) before any
    submission code runs: it may not signal the policy host ``host`` (its pid), its process
    group, bubblewrap's init or every process at once (``kill(-1)``), open or signal through
    a pidfd, or make the kernel signal for it (``F_SETOWN`` and its ioctls). So nothing in an
    episode can stop, kill or pause the process that ends the episode."""

    def __init__(self, host: int) -> None:
        self._lib = _libseccomp()
        self._ctx = self._lib.seccomp_init(_SCMP_ACT_ALLOW)
        if not self._ctx:
            raise SeccompUnavailable("libseccomp could not start a filter (seccomp_init failed)")
        lib, ctx, eperm = self._lib, self._ctx, _errno_action(errno.EPERM)
        for target in (host, -host, -1, 1):  # 1: bubblewrap's init, whose death ends the sandbox
            _add(lib, ctx, eperm, "kill", _int_is(0, target))
        for call in ("tkill", "tgkill", "rt_sigqueueinfo", "rt_tgsigqueueinfo"):
            _add(lib, ctx, eperm, call, _int_is(0, host))
        for call in ("pidfd_open", "pidfd_send_signal"):
            _add(lib, ctx, eperm, call)
        for command in (8, 15):  # F_SETOWN, F_SETOWN_EX
            _add(lib, ctx, eperm, "fcntl", _int_is(1, command))
        for command in (0x8901, 0x8902):  # FIOSETOWN, SIOCSPGRP
            _add(lib, ctx, eperm, "ioctl", _int_is(1, command))

    def load(self) -> None:
        """Install the filter on the calling process (for good: it is inherited and stays)."""
        code = self._lib.seccomp_load(self._ctx)
        if code < 0:
            raise SeccompUnavailable(f"could not load the episode's filter: {os.strerror(-code)}")
