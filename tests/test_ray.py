"""`mre-bench run --executor ray`: the same episodes file as the local process pool, the decision
timeout still holding inside Ray's workers, and no process left once Ray is shut down."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from pathlib import Path

import pytest
from submission_folders import descendants, misbehaving_policy, still_alive, write_submission

from benchmark.dataset import load_dataset
from benchmark.harness.records import EPISODES_FILE, read_episodes, read_provenance
from benchmark.harness.runner import default_options, run_submission

ray = pytest.importorskip("ray")
pytestmark = pytest.mark.slow  # a local Ray cluster starts for each test

ROOT = Path(__file__).resolve().parents[1]
DS = load_dataset("usar-v1")


def _stop_ray(before: set[int]) -> None:
    """Shut Ray down and fail if any process it started outlives it (those are killed)."""
    ours = descendants(os.getpid()) - before
    ray.shutdown()
    left = still_alive(ours, wait_s=20)
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert not left, f"Ray left processes {sorted(left)} behind"


@pytest.fixture
def local_ray() -> Iterator[None]:
    """A Ray of its own with 2 CPUs, shut down after the test."""
    assert not ray.is_initialized()
    before = descendants(os.getpid())
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield
    finally:
        _stop_ray(before)


def test_ray_gives_the_same_bytes_as_the_local_executor(local_ray: None, tmp_path: Path) -> None:
    walk = ROOT / "baselines" / "random_walk"
    options = default_options(DS, maps=[1, 6], conditions=["comm-80"], replicates=[0, 1], limit=12)
    local = run_submission(walk, options, tmp_path / "local", workers=2)
    on_ray = run_submission(walk, options, tmp_path / "ray", workers=2, executor="ray")
    assert (on_ray.ran, on_ray.failed) == (local.ran, local.failed) == (12, 0)
    assert (tmp_path / "ray" / EPISODES_FILE).read_bytes() == (
        tmp_path / "local" / EPISODES_FILE
    ).read_bytes()
    [session] = read_provenance(tmp_path / "ray").sessions
    assert (session.executor, session.workers) == ("ray", 2)
    assert ray.is_initialized()  # a Ray the runner did not start, it leaves running


def test_the_decision_timeout_holds_in_ray_workers(local_ray: None, tmp_path: Path) -> None:
    # Busy for 5 s, so a timeout that does not fire fails the test instead of hanging it.
    spin = "t0 = time.monotonic()\nwhile time.monotonic() < t0 + 5:\n    pass"
    sub = write_submission(tmp_path / "sub", policy=misbehaving_policy(spin))
    options = default_options(
        DS, maps=[0], conditions=["comm-100"], replicates=[0],
        starts=["top-left", "top-right", "bottom-left"], decision_timeout=0.5,
    )  # fmt: skip
    summary = run_submission(sub, options, tmp_path / "ray", workers=2, executor="ray")
    assert (summary.ran, summary.failed) == (3, 1)
    lines, _ = read_episodes(tmp_path / "ray")
    assert [line.error for line in lines] == [
        "robot 1 at step 5: no answer within 0.5 s (stopped)",
        None,
        None,
    ]
    run_submission(sub, options, tmp_path / "local", workers=2)
    assert (tmp_path / "ray" / EPISODES_FILE).read_bytes() == (
        tmp_path / "local" / EPISODES_FILE
    ).read_bytes()


def test_the_runner_shuts_down_the_ray_it_started(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert not ray.is_initialized()
    before = descendants(os.getpid())
    seen: set[int] = set()

    def progress(done: int, total: int, failed: int) -> None:
        seen.update(descendants(os.getpid()) - before)  # Ray's processes, while they run

    walk = ROOT / "baselines" / "random_walk"
    options = default_options(DS, maps=[8], conditions=["comm-0"], replicates=[2])
    try:
        summary = run_submission(
            walk, options, tmp_path / "ray", workers=2, executor="ray", progress=progress
        )
    finally:
        if ray.is_initialized():
            _stop_ray(before)
            pytest.fail("the runner left its Ray running")
    assert summary.ran == 4
    assert seen, "no Ray process was seen during the run"
    left = still_alive(seen, wait_s=20)
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert not left, f"Ray left processes {sorted(left)} behind"
    run_submission(walk, options, tmp_path / "local")
    assert (tmp_path / "ray" / EPISODES_FILE).read_bytes() == (
        tmp_path / "local" / EPISODES_FILE
    ).read_bytes()
