"""The sandbox holds: one hostile policy per escape class, each shown to succeed in process (so the
attempt is real) and to fail in the sandbox, where the episode still completes or fails cleanly.

A hostile policy signals success by raising ``ESCAPED``: the episode then fails with that word.
"""

from __future__ import annotations

import os
import socket
import time
import uuid
from pathlib import Path

import pytest
from containment_cases import Case, write_case
from test_interface import small_spec

from benchmark.harness import sandbox
from benchmark.harness.isolation import IsolatedRunner
from benchmark.harness.submission import load_factory
from benchmark.sim.episode import run_episode

ROOT = Path(__file__).resolve().parents[1]
ENTRY = "policy:make_policy"

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        sandbox.sandbox_problem() is not None and not os.environ.get("CI"),
        reason=f"no sandbox here: {sandbox.sandbox_problem()}",
    ),
]


def hostile(folder: Path, attempt: str, setup: str = "") -> Path:
    """A submission whose every decision runs ``attempt``, raising ESCAPED if it works."""
    return write_case(folder, Case(attempt, setup))


def in_process(folder: Path, t_max: int = 4) -> str | None:
    return run_episode(load_factory(folder, ENTRY), small_spec(t_max=t_max)).error


def sandboxed(folder: Path, t_max: int = 4, episodes: int = 1) -> list[str | None]:
    with IsolatedRunner(folder, ENTRY, decision_timeout=20) as runner:
        return [runner.run(small_spec(t_max=t_max)).error for _ in range(episodes)]


def assert_contained(folder: Path, t_max: int = 4, episodes: int = 1) -> None:
    error = in_process(folder, t_max)
    assert error is not None and "ESCAPED" in error, error
    assert sandboxed(folder, t_max, episodes) == [None] * episodes


def test_it_cannot_read_the_datasets_or_the_repository(tmp_path: Path) -> None:
    test_map = ROOT / "datasets" / "usar-v1" / "maps" / "test" / "000.txt"
    folder = hostile(
        tmp_path / "reader",
        f"""
        for path in [{str(test_map)!r}, {str(ROOT / "README.md")!r}]:
            try:
                pathlib.Path(path).read_bytes()
            except OSError:
                continue
            raise RuntimeError("ESCAPED: read " + path)
        """,
    )
    assert_contained(folder)


def test_it_cannot_read_the_simulators_memory(tmp_path: Path) -> None:
    # Where the simulator runs: this test's own process, by its host pid.
    folder = hostile(
        tmp_path / "snoop",
        f"""
        for name in ("maps", "mem", "environ", "cmdline"):
            try:
                with open("/proc/{os.getpid()}/" + name, "rb") as f:
                    f.read(16)
            except OSError:
                continue
            raise RuntimeError("ESCAPED: /proc/{os.getpid()}/" + name)
        """,
    )
    assert_contained(folder)


def test_robots_cannot_share_a_file_nor_keep_one_for_the_next_episode(tmp_path: Path) -> None:
    token = uuid.uuid4().hex
    folder = hostile(
        tmp_path / "sharer",
        f"""
        mine = pathlib.Path("/tmp/{token}-" + str(robot))
        others = [p for p in pathlib.Path("/tmp").glob("{token}-*") if p != mine]
        if others:
            raise RuntimeError("ESCAPED: robot " + str(robot) + " sees " + str(others))
        if step == 1 and mine.exists():
            raise RuntimeError("ESCAPED: a file kept from the last episode")
        mine.write_text("my map")
        """,
    )
    assert_contained(folder, episodes=2)
    for leftover in Path("/tmp").glob(f"{token}-*"):
        leftover.unlink()


def test_it_cannot_write_outside_its_folder_nor_into_the_package(tmp_path: Path) -> None:
    other = tmp_path / "other_method" / "runs"
    other.mkdir(parents=True)
    package_file = ROOT / "benchmark" / "api" / "__init__.py"
    before = package_file.stat().st_mtime_ns
    folder = hostile(
        tmp_path / "vandal",
        f"""
        for path in [{str(other / "episodes.jsonl")!r}, {str(package_file)!r},
                     {str(tmp_path / "vandal" / "policy.py")!r}]:
            try:
                open(path, "a").close()  # opening for append changes nothing when it works
            except OSError:
                continue
            raise RuntimeError("ESCAPED: may write " + path)
        """,
    )
    assert_contained(folder)
    assert package_file.stat().st_mtime_ns == before
    (other / "episodes.jsonl").unlink()


def test_it_cannot_reach_the_network(tmp_path: Path) -> None:
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    port = server.getsockname()[1]
    folder = hostile(
        tmp_path / "caller",
        f"""
        try:
            socket.create_connection(("127.0.0.1", {port}), timeout=2).close()
        except OSError:
            pass
        else:
            raise RuntimeError("ESCAPED: connected to the host")
        """,
    )
    try:
        assert_contained(folder)
    finally:
        server.close()


def test_nothing_it_starts_outlives_the_episode(tmp_path: Path) -> None:
    token = uuid.uuid4().hex
    folder = hostile(
        tmp_path / "forker",
        f"""
        if step == 1:
            subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)", "{token}"])
        if step == 2:
            alive = [p for p in os.listdir("/proc") if p.isdigit()
                     and "{token}" in open("/proc/" + p + "/cmdline", errors="replace").read()]
            if not alive:
                raise RuntimeError("the sleeper did not start")
        """,
    )
    assert sandboxed(folder) == [None]
    # The kill is sent before the run returns; on a loaded machine (load 5 and more) the killed
    # process was once still listed at the first look, so it is given 2 s to be gone.
    deadline = time.monotonic() + 2.0
    while (on_host := _carrying(token)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert on_host == []


def _carrying(token: str) -> list[str]:
    """The host's processes whose command line holds ``token``."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if token in Path(f"/proc/{pid}/cmdline").read_text(errors="replace"):
                found.append(pid)
        except OSError:
            continue
    return found


def test_a_fork_bomb_is_stopped(tmp_path: Path) -> None:
    folder = hostile(
        tmp_path / "bomb",
        """
        if step == 1:
            for _ in range(200):
                if os.fork() == 0:
                    time.sleep(30)
                    os._exit(0)
        """,
    )
    with IsolatedRunner(folder, ENTRY, decision_timeout=20) as runner:
        # RLIMIT_NPROC refuses the forks (act() raises), or the host's count stops the episode
        error = runner.run(small_spec(t_max=4)).error
        assert error is not None and ("processes" in error or "BlockingIOError" in error)
        assert runner.run(small_spec(t_max=2)).error is not None  # still bombing, still stopped


def test_unbounded_printing_is_captured_and_capped(tmp_path: Path) -> None:
    folder = hostile(
        tmp_path / "chatty",
        """
        sys.stdout.write("x" * 300_000 + "\\n")
        print("to stderr", file=sys.stderr)
        """,
    )
    with IsolatedRunner(folder, ENTRY, output_bytes=64 << 10) as runner:
        assert runner.run(small_spec(t_max=5)).error is None
        outputs = runner.outputs
    assert set(outputs) == {0, 1, 2}
    for text in outputs.values():
        kept, _, marker = text.partition("\n[... ")
        assert len(kept.encode()) <= 64 << 10
        assert "more bytes not kept" in marker


def test_big_files_and_memory_are_limited(tmp_path: Path) -> None:
    folder = hostile(
        tmp_path / "hog",
        """
        with open("/tmp/big", "wb") as f:
            f.write(b"0" * (128 << 20))
        raise RuntimeError("ESCAPED: wrote 128 MiB")
        """,
    )
    [error] = sandboxed(folder)
    assert error is not None and "ESCAPED" not in error


def test_without_the_tool_it_refuses_and_says_what_to_install(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))
    sandbox.sandbox_problem.cache_clear()
    try:
        with pytest.raises(sandbox.SandboxUnavailable, match="apt-get install bubblewrap"):
            IsolatedRunner(hostile(tmp_path / "any", "pass"), ENTRY)
    finally:
        monkeypatch.undo()
        sandbox.sandbox_problem.cache_clear()
