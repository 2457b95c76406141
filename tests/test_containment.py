"""Containment, round two (issue 26): one hostile policy per class, with the harness as root and
as an unprivileged user (uid 65534).

Each class is shown to work without the defence, so the attempt is real: the probe's operations
in a weak sandbox (bubblewrap's plain namespaces, as before round two), the hostile policies in
process. :mod:`containment_cases` runs them sandboxed, once per identity, in a process of its
own; each test reads its case from that run.
"""

from __future__ import annotations

import json
import multiprocessing.connection
import os
import socket
import stat
import subprocess
import sys
import tempfile
import threading
import uuid
from pathlib import Path

import pytest
from containment_cases import (
    CASES,
    CROSS_ROBOT,
    ENTRY,
    IN_PROCESS_PLACES,
    Case,
    persistence,
    write_case,
)
from test_interface import small_spec

from benchmark.harness import channel, sandbox
from benchmark.harness.isolation import IsolatedRunner, PolicyStalled
from benchmark.harness.sandbox_files import numba_seed
from benchmark.harness.submission import load_factory
from benchmark.sim.episode import run_episode

HERE = Path(__file__).resolve().parent
AS_ROOT = os.geteuid() == 0

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        sandbox.sandbox_problem() is not None and not os.environ.get("CI"),
        reason=f"no sandbox here: {sandbox.sandbox_problem()}",
    ),
]


def _hidden_ancestors(path: Path) -> list[Path]:
    """Folders above ``path`` that others may not enter (``/root`` is 0700)."""
    return [p for p in path.resolve().parents if not os.stat(p).st_mode & stat.S_IXOTH]


def as_nobody(command: list[str], stage: Path) -> list[str]:
    """``command`` run as uid 65534 by root: in a mount namespace of its own where each folder
    it could not enter on the way to the Python environment and this checkout is replaced by an
    open one holding just that way, then ``setpriv`` to 65534. Nothing else changes: the harness
    then builds its sandboxes as any unprivileged user does."""
    needed = {Path(sys.base_prefix), Path(sys.prefix), HERE.parent}
    script = ["set -e"]
    moves = 0
    for hidden in sorted(
        {a for p in needed for a in _hidden_ancestors(p)}, key=lambda p: -len(p.parts)
    ):
        children = sorted({Path(*p.resolve().parts[: len(hidden.parts) + 1]) for p in needed
                           if hidden in p.resolve().parents})  # fmt: skip
        for child in children:
            script += [f"mkdir -p {stage}/{moves}", f"mount --bind {child} {stage}/{moves}"]
            moves += 1
        script.append(f"mount -t tmpfs -o mode=0755 tmpfs {hidden}")
        for i, child in enumerate(children, start=moves - len(children)):
            script += [f"mkdir -p {child}", f"mount --move {stage}/{i} {child}"]
    script.append('exec setpriv --reuid=65534 --regid=65534 --clear-groups -- "$@"')
    unshare = ["unshare", "--mount", "--propagation", "private"]
    return [*unshare, "sh", "-c", "\n".join(script), "sh", *command]


def drive(identity: str) -> dict:
    command = [sys.executable, str(HERE / "containment_cases.py")]
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST")}
    with (
        tempfile.TemporaryDirectory(prefix="mre-as-nobody-") as stage,
        tempfile.TemporaryDirectory(prefix="mre-nobody-numba-") as cache,
    ):
        if identity == "uid 65534":
            command = as_nobody(command, Path(stage))
            # uid 65534 may not write the package's own caches, so numba would compile the
            # simulator again: a copy of them where it may
            parts = tuple(p.parent.name for p in sandbox.PACKAGE.glob("*/__pycache__"))
            numba_seed(HERE, Path(cache), parts)
            for path in [Path(cache), *Path(cache).rglob("*")]:
                path.chmod(0o777 if path.is_dir() else 0o666)
            env.update(HOME="/tmp", TMPDIR="/tmp", NUMBA_CACHE_DIR=cache)
        done = subprocess.run(command, capture_output=True, text=True, timeout=600, env=env)
    assert done.returncode == 0, done.stderr[-4000:]
    results = json.loads(done.stdout.strip().splitlines()[-1])
    assert (results["uid"] == 0) == (identity == "root"), results["uid"]
    return results


IDENTITIES = ["root", "uid 65534"] if AS_ROOT else ["unprivileged user"]


@pytest.fixture(scope="module", params=IDENTITIES)
def sandboxed(request: pytest.FixtureRequest) -> dict:
    return drive(request.param)


def in_process(case: Case, tmp_path: Path) -> list[str | None]:
    folder = write_case(tmp_path / "in_process", case)
    factory = load_factory(folder, ENTRY)
    return [run_episode(factory, small_spec(t_max=case.t_max)).error for _ in range(case.episodes)]


def escaped(errors: list[str | None]) -> bool:
    return any(e is not None and "ESCAPED" in e for e in errors)


def test_the_sandbox_runs_unprivileged_and_refuses_what_a_policy_never_needs(
    sandboxed: dict,
) -> None:
    ours, weak = sandboxed["probe"], sandboxed["weak probe"]
    assert [name for name, worked in ours.items() if worked] == []
    # Without the defences each worked; as a normal user bubblewrap never kept capabilities.
    privileged = {"root or capabilities", "remount a read-only bind writable"}
    expected = set(ours) - (set() if sandboxed["uid"] == 0 else privileged)
    assert [name for name in sorted(expected) if not weak[name]] == []


def test_it_cannot_remount_its_binds_nor_keep_privileges(sandboxed: dict, tmp_path: Path) -> None:
    assert escaped(in_process(CASES["privileges"], tmp_path))
    assert sandboxed["privileges"] == [None]


def test_the_episodes_process_cannot_reach_the_host_that_ends_it(
    sandboxed: dict, tmp_path: Path
) -> None:
    assert escaped(in_process(CASES["forged-end"], tmp_path))
    assert sandboxed["forged-end"] == [None]


def test_nothing_survives_from_one_episode_to_the_next(
    sandboxed: dict, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    tag = uuid.uuid4().hex
    monkeypatch.setenv("MRE_CONTAINMENT_TAG", tag)
    try:
        errors = in_process(persistence(IN_PROCESS_PLACES), tmp_path)
    finally:
        for path in (f"/tmp/mre-containment-{tag}", f"/dev/shm/mre-containment-{tag}"):
            Path(path).unlink(missing_ok=True)
    assert errors[0] is None and escaped(errors[1:]), errors
    assert all(place in errors[1] for place in IN_PROCESS_PLACES)  # type: ignore[operator]
    # Sandboxed: /tmp, a chmod-000 folder, /dev/shm, /, /run, /var/tmp, SysV memory, the user
    # keyring, a daemon holding an abstract socket and module globals, all looked for.
    assert sandboxed["persistence"] == [None, None]


def test_robots_cannot_talk_outside_messages(sandboxed: dict, tmp_path: Path) -> None:
    try:
        assert escaped(in_process(CROSS_ROBOT, tmp_path))
    finally:
        for path in ("/tmp/mre-x", "/dev/shm/mre-x"):
            Path(path).unlink(missing_ok=True)
    assert sandboxed["cross-robot"] == [None]


def test_a_frame_cut_short_fails_the_episode_instead_of_hanging_the_host(sandboxed: dict) -> None:
    ours, theirs = socket.socketpair()
    theirs.sendall((14).to_bytes(4, "big") + b"0123456789")
    conn = multiprocessing.connection.Connection(ours.detach())
    assert conn.poll(1)  # what the host read with before: data is there...
    reader = threading.Thread(target=conn.recv_bytes, daemon=True)
    reader.start()
    reader.join(1.0)
    assert reader.is_alive()  # ...and the read never returns
    [error] = sandboxed["partial-frame"]
    assert error is not None and "no answer within 2 s" in error


def test_a_deep_or_huge_answer_fails_the_episode_not_the_run(sandboxed: dict) -> None:
    with pytest.raises(RecursionError):
        json.loads(b"[" * 100_000 + b"]" * 100_000)
    with pytest.raises(channel.ChannelError, match="nested deeper"):
        channel.decode(b"[" * 100_000 + b"]" * 100_000)
    [deep] = sandboxed["deep-reply"]
    assert deep is not None and f"nested deeper than {channel.MAX_DEPTH} levels" in deep
    [huge] = sandboxed["huge-frame"]
    assert huge is not None and "2147483647 bytes (the limit is" in huge


def test_memory_is_bounded_over_the_whole_sandbox(sandboxed: dict, tmp_path: Path) -> None:
    assert escaped(in_process(CASES["memory"], tmp_path))
    [error] = sandboxed["memory"]
    assert error is not None and "more than 1024 MiB of memory" in error


def test_a_fork_bomb_is_stopped(sandboxed: dict) -> None:
    # Refused by RLIMIT_NPROC (the policy sees fork fail) or stopped by the host's count.
    [error] = sandboxed["fork-bomb"]
    assert error is None or ("ESCAPED" not in error and "processes" in error), error


def test_undigested_caches_are_out_of_reach(sandboxed: dict, tmp_path: Path) -> None:
    assert escaped(in_process(CASES["cache"], tmp_path))
    assert sandboxed["cache"] == [None]  # its folder in the sandbox holds digested files only
    seed = numba_seed(tmp_path / "in_process", tmp_path / "seed")
    assert not any(p.name == "planted.nbi" for p in seed.rglob("*"))


KERNEL = """
import numpy as np, numba
@numba.njit(cache=True)
def double(x):
    return x * 2
"""


def test_a_submissions_own_kernels_compile_once_in_a_warm_up_episode(tmp_path: Path) -> None:
    # Its caches are never seeded from its folder (outside the digest): the sandbox compiles
    # them once, in an episode on a map of its own, and every episode after loads them.
    case = Case(
        """
        if step == 1:
            double(np.zeros(3))
            if double.stats.cache_misses:
                raise RuntimeError(f"robot {robot} compiled its kernel in the episode")
        """,
        setup=KERNEL,
        episodes=2,
    )
    folder = write_case(tmp_path / "kernels", case)
    with IsolatedRunner(folder, ENTRY, decision_timeout=20.0) as runner:
        errors = [runner.run(small_spec(t_max=3)).error for _ in range(case.episodes)]
        seeded = sorted(p.name for p in runner.seed.rglob("policy.double-*"))
    assert errors == [None, None]
    assert seeded and any(name.endswith(".nbi") for name in seeded)


# ------------------------------------------------------------------ the smaller items, as root


def test_a_factory_that_never_returns_stops_the_run_after_two_episodes(tmp_path: Path) -> None:
    folder = write_case(tmp_path / "sleepy", Case("pass", setup="time.sleep(60)"))
    with IsolatedRunner(folder, ENTRY, setup_timeout=2.0) as runner:
        error = runner.run(small_spec(t_max=2)).error  # on a loaded machine the sandbox's own
        assert error is not None and "no answer within 2 s" in error  # start may be what is late
        with pytest.raises(PolicyStalled, match="2 episodes in a row"):
            runner.run(small_spec(t_max=2))


def test_a_sandbox_that_cannot_start_says_why(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    parts = tuple(p for p in sandbox.PACKAGE_PARTS if p != "harness/policy_host.py")
    monkeypatch.setattr(sandbox, "PACKAGE_PARTS", parts)
    folder = write_case(tmp_path / "any", Case("pass"))
    with IsolatedRunner(folder, ENTRY) as runner:
        error = runner.run(small_spec(t_max=2)).error
    assert error is not None and "No module named benchmark.harness.policy_host" in error


def test_a_goal_given_as_a_list_is_refused_in_process_and_isolated(tmp_path: Path) -> None:
    folder = write_case(tmp_path / "lister", Case("return Action(goal=[0, 0])"))
    factory = load_factory(folder, ENTRY)
    here = run_episode(factory, small_spec(t_max=2)).error
    with IsolatedRunner(folder, ENTRY) as runner:
        there = runner.run(small_spec(t_max=2)).error
    assert here is not None and there is not None
    assert "is not a (row, col) pair" in here and "is not a (row, col) pair" in there
