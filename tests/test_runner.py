"""`mre-bench run` and `mre-bench verify`: what a run record holds; that its episodes file is the
same bytes however it was produced (twice, with more workers, in pieces after a resume, a kill -9
or a Ctrl-C); and that a record cut short, edited by hand, missing episodes or asked to continue
with other options or code is refused and reported, with nothing changed."""

from __future__ import annotations

import json
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

import pytest
from submission_folders import (
    RANDOM_MOVER,
    SLOW_ENV,
    descendants,
    still_alive,
    write_submission,
)
from typer.testing import CliRunner

from benchmark.api.protocol import PROTOCOL_VERSION
from benchmark.cli.app import app
from benchmark.dataset import load_dataset
from benchmark.harness.records import (
    EPISODES_FILE,
    PROVENANCE_FILE,
    RECORD_VERSION,
    TIMINGS_FILE,
    RecordError,
    RunOptions,
    code_digest,
    parse_line,
    read_episodes,
)
from benchmark.harness.runner import RunError, RunSummary, default_options, line_key, run_submission
from benchmark.harness.submission import load_factory, read_manifest
from benchmark.harness.verify import verify_run
from benchmark.numerics import cpu_environment, cpu_model
from benchmark.sim.episode import run_episode
from benchmark.sim.metrics import episode_metrics
from benchmark.sim.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[1]
DS = load_dataset("usar-v1")
cli = CliRunner()

SIX = ["--maps", "0", "--limit", "6"]
SIXTEEN = ["--maps", "0", "--limit", "16"]
"""The command-line forms of :func:`six_options` and :func:`sixteen_options`."""

STAY = (
    "from benchmark.api.policy import Action\n\n\n"
    "class Stay:\n"
    "    def act(self, obs):\n"
    "        return Action.stay()\n\n\n"
    "def make_policy(ctx):\n"
    "    return Stay()\n"
)


def six_options(**changes: object) -> RunOptions:
    return default_options(DS, **{"maps": [0], "limit": 6, **changes})


def sixteen_options() -> RunOptions:
    return default_options(DS, maps=[0], limit=16)


def invoke(*args: object) -> tuple[int, str]:
    """Run ``mre-bench ARGS`` in this process; its exit code and its output (stdout and stderr)
    with runs of whitespace made single spaces, so wrapped lines read as one."""
    result = cli.invoke(app, [str(a) for a in args], env={"COLUMNS": "400"})
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception  # a crash, not an exit code the command chose
    return result.exit_code, " ".join(result.output.split())


def episodes(run: Path) -> bytes:
    return (run / EPISODES_FILE).read_bytes()


def provenance(run: Path) -> dict:
    return json.loads((run / PROVENANCE_FILE).read_text())


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` and its bytes."""
    return {
        p.relative_to(folder).as_posix(): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def copy_run(run: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(run, tmp_path / "run"))


def edit_lines(run: Path, edit: Callable[[list[bytes]], list[bytes]]) -> None:
    path = run / EPISODES_FILE
    path.write_bytes(b"".join(edit(path.read_bytes().splitlines(keepends=True))))


@pytest.fixture(scope="module")
def mover(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A random mover; with ``$MRE_BENCH_TEST_PAUSE_S`` set, a slow one with the same record."""
    return write_submission(tmp_path_factory.mktemp("mover") / "mover")


@pytest.fixture(scope="module")
def six(mover: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished run of 6 episodes; tests copy it before changing anything."""
    out = tmp_path_factory.mktemp("six") / "run"
    run_submission(mover, six_options(), out)
    return out


@pytest.fixture(scope="module")
def sixteen(mover: Path, tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """The episodes file of an uninterrupted run of 16 episodes."""
    out = tmp_path_factory.mktemp("sixteen") / "run"
    run_submission(mover, sixteen_options(), out)
    return episodes(out)


# ------------------------------------------------------------------------------ the record


def test_a_run_records_provenance_episodes_and_timings(mover: Path, tmp_path: Path) -> None:
    options = default_options(
        DS, maps=[1, 4], conditions=["comm-80", "comm-0"], starts=["top-right", "bottom-left"],
        replicates=[0, 2], limit=6,
    )  # fmt: skip
    out = tmp_path / "run"
    began = datetime.now(UTC).replace(microsecond=0)
    summary = run_submission(mover, options, out)
    ended = datetime.now(UTC)
    assert summary == RunSummary(out, total=6, already_done=0, ran=6, failed=0, interrupted=False)

    prov = provenance(out)
    assert prov["record_version"] == RECORD_VERSION
    assert prov["package_version"] == metadata.version("mre-bench")
    assert prov["protocol_version"] == PROTOCOL_VERSION
    sub = prov["submission"]
    assert (sub["name"], sub["version"]) == ("test_submission", "0.1.0")
    assert sub["manifest"] == read_manifest(mover).model_dump(mode="json")
    assert sub["folder"] == mover.resolve().as_posix()
    assert sub["code_sha256"] == code_digest(mover)
    assert prov["dataset"] == {
        "id": "usar-v1",
        "version": DS.manifest.version,
        "manifest_sha256": DS.manifest_sha256(),
    }
    assert prov["options"] == options.model_dump(mode="json")
    assert prov["episodes"] == 6
    [session] = prov["sessions"]
    assert "git_commit" in session and "git_dirty" in session
    if (ROOT / ".git").exists() and shutil.which("git"):
        assert re.fullmatch(r"[0-9a-f]{40}", session["git_commit"])
        assert isinstance(session["git_dirty"], bool)
    assert session["machine"]["python"] == platform.python_version()
    assert session["machine"]["cpus"] == os.cpu_count()
    assert session["machine"]["platform"] == platform.platform()
    assert session["machine"]["cpu_numerics"] == cpu_environment()
    assert session["machine"]["cpu"] == cpu_model()
    for name in ("mre-bench", "numpy", "numba", "pydantic", "typer"):
        assert session["libraries"][name] == metadata.version(name)
    started = datetime.fromisoformat(session["started"])
    finished = datetime.fromisoformat(session["finished"])
    assert began <= started <= finished <= ended
    assert (session["executor"], session["workers"]) == ("local", 1)
    assert (session["interrupted"], session["episodes_run"]) == (False, 6)

    expected = [
        ("test", 1, "comm-80", "top-right", 0),
        ("test", 1, "comm-80", "top-right", 2),
        ("test", 1, "comm-80", "bottom-left", 0),
        ("test", 1, "comm-80", "bottom-left", 2),
        ("test", 1, "comm-0", "top-right", 0),
        ("test", 1, "comm-0", "top-right", 2),
    ]
    data = episodes(out)
    assert data.endswith(b"\n")
    texts = data.decode().splitlines(keepends=True)
    assert len(texts) == 6
    factory = load_factory(mover, "policy:make_policy")
    keys = {line_key(DS, k): k for k in DS.episode_keys("test")}
    for number, (text, key) in enumerate(zip(texts, expected, strict=True), start=1):
        line = parse_line(text, f"line {number}")
        assert line.key == key
        assert line.error is None
        assert line.to_line() == text
        trajectory = Trajectory.from_compact(line.trajectory.model_dump())
        assert trajectory.digest() == line.trajectory_sha256
        assert line.metrics == episode_metrics(trajectory, DS.rules)
        alone = run_episode(factory, DS.episode(keys[key]))  # the episode, played on its own
        assert alone.trajectory.digest() == line.trajectory_sha256

    timings = [json.loads(t) for t in (out / TIMINGS_FILE).read_text().splitlines()]
    assert [tuple(t["episode"]) for t in timings] == expected
    assert all(t["wall_s"] > 0 for t in timings)
    assert all(t["cpu_s"] > 0 for t in timings)  # in process: the worker's CPU is counted


def test_the_same_run_gives_the_same_bytes_twice_and_with_two_workers(tmp_path: Path) -> None:
    walk = ROOT / "baselines" / "random_walk"
    options = default_options(
        DS, maps=[2, 7], conditions=["comm-50", "comm-0"], replicates=[1], limit=12
    )
    run_submission(walk, options, tmp_path / "one")
    run_submission(walk, options, tmp_path / "again")
    run_submission(walk, options, tmp_path / "two", workers=2)
    first = episodes(tmp_path / "one")
    assert len(set(first.splitlines())) == 12
    assert episodes(tmp_path / "again") == first
    assert episodes(tmp_path / "two") == first


# ------------------------------------------------------------------------------ resuming


def test_a_resume_plays_only_the_missing_episodes(mover: Path, six: Path, tmp_path: Path) -> None:
    run = copy_run(six, tmp_path)
    edit_lines(run, lambda lines: lines[:3])
    summary = run_submission(mover, six_options(), run)
    assert (summary.total, summary.already_done, summary.ran, summary.failed) == (6, 3, 3, 0)
    assert not summary.interrupted
    assert episodes(run) == episodes(six)
    assert [s["episodes_run"] for s in provenance(run)["sessions"]] == [6, 3]

    again = run_submission(mover, six_options(), run)  # complete: nothing left to play
    assert (again.already_done, again.ran) == (6, 0)
    assert episodes(run) == episodes(six)


def test_a_torn_last_line_is_dropped_and_played_again(
    mover: Path, six: Path, tmp_path: Path
) -> None:
    run = copy_run(six, tmp_path)
    whole = episodes(six)
    last = whole.splitlines(keepends=True)[-1]
    (run / EPISODES_FILE).write_bytes(whole[: len(whole) - len(last) // 2])
    code, out = invoke("run", mover, "--out", run, *SIX, "--workers", "1")
    assert code == 0, out
    assert f"resuming {run}: 5 of 6 episodes already recorded" in out
    assert episodes(run) == whole


def slow_run(mover: Path, out: Path, log: Path) -> subprocess.Popen:
    """``python -m benchmark run`` of 16 episodes on 2 workers, slowed to about 1 s an episode."""
    env = {**os.environ, SLOW_ENV: "0.001", "COLUMNS": "200"}
    env.pop("MRE_BENCH_DATASETS", None)
    command = [sys.executable, "-m", "benchmark", "run", str(mover), "--out", str(out)]
    with log.open("wb") as sink:
        # A shell's background job inherits an ignored SIGINT, and Python then installs no
        # KeyboardInterrupt for it: give the run the default, as a terminal would.
        return subprocess.Popen(
            [*command, *SIXTEEN, "--workers", "2"],
            stdout=sink, stderr=subprocess.STDOUT, env=env, cwd=log.parent,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )  # fmt: skip


def wait_for_lines(proc: subprocess.Popen, run: Path, n: int, timeout: float = 60) -> None:
    path = run / EPISODES_FILE
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.is_file() and path.read_bytes().count(b"\n") >= n:
            return
        if proc.poll() is not None:
            raise AssertionError(f"the run ended (exit code {proc.returncode}) before {n} lines")
        time.sleep(0.01)
    raise AssertionError(f"{path} did not reach {n} lines in {timeout} s")


@dataclass
class Killed:
    run: Path
    workers: set[int]
    """The run's worker processes, seen just before the kill."""


@pytest.fixture(scope="module")
def killed(mover: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Killed]:
    """A run killed with SIGKILL once it had recorded 2 episodes."""
    tmp = tmp_path_factory.mktemp("killed")
    run = tmp / "run"
    proc = slow_run(mover, run, tmp / "log")
    try:
        wait_for_lines(proc, run, 2)
        workers = descendants(proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    yield Killed(run, workers)
    for pid in still_alive(workers, wait_s=0):  # what the run left behind, if anything
        os.kill(pid, signal.SIGKILL)


def test_a_run_killed_with_sigkill_resumes_to_the_same_bytes(
    mover: Path, killed: Killed, sixteen: bytes
) -> None:
    run = killed.run
    left = episodes(run)
    lines, _ = read_episodes(run, allow_torn_tail=True)
    assert 2 <= len(lines) < 16
    assert sixteen.startswith(left)  # a prefix (perhaps torn) of the whole run, byte for byte
    assert provenance(run)["sessions"][0]["finished"] is None

    code, out = invoke("run", mover, "--out", run, *SIXTEEN, "--workers", "2")
    assert code == 0, out
    assert f"{len(lines)} of 16 episodes already recorded" in out
    assert episodes(run) == sixteen
    final, _ = read_episodes(run)  # a duplicated episode would be an error here
    assert len({line.key for line in final}) == 16
    assert provenance(run)["sessions"][1]["episodes_run"] == 16 - len(lines)


def test_a_run_killed_with_sigkill_leaves_no_worker_behind(killed: Killed) -> None:
    assert killed.workers
    survivors = still_alive(killed.workers, wait_s=3)
    for pid in survivors:
        os.kill(pid, signal.SIGKILL)
    assert not survivors, f"worker processes {sorted(survivors)} outlived the killed run"


@pytest.mark.slow
def test_ctrl_c_exits_130_with_a_hint_and_leaves_a_valid_prefix(
    mover: Path, sixteen: bytes, tmp_path: Path
) -> None:
    run = tmp_path / "run"
    proc = slow_run(mover, run, tmp_path / "log")
    try:
        wait_for_lines(proc, run, 1)
        workers = descendants(proc.pid)
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    out = " ".join((tmp_path / "log").read_text().split())
    assert code == 130, out
    lines, _ = read_episodes(run)  # no torn line: the prefix is valid as it is
    assert 1 <= len(lines) < 16
    assert sixteen.startswith(episodes(run))
    assert f"interrupted: {len(lines)} of 16 episodes are recorded" in out
    assert "run the same command again to finish" in out
    [session] = provenance(run)["sessions"]
    assert session["interrupted"] is True and session["finished"] is not None
    assert session["episodes_run"] == len(lines)
    assert workers and not still_alive(workers, wait_s=5)  # the pool was shut down

    summary = run_submission(mover, sixteen_options(), run, workers=2)
    assert (summary.already_done, summary.ran) == (len(lines), 16 - len(lines))
    assert episodes(run) == sixteen


def _bump_a_number(lines: list[bytes]) -> list[bytes]:
    def bump(m: re.Match[bytes]) -> bytes:
        return b'"local_interactions":%d' % (int(m[1]) + 1)

    edited, n = re.subn(rb'"local_interactions":(\d+)', bump, lines[2], count=1)
    assert n == 1
    return [*lines[:2], edited, *lines[3:]]


HAND_EDITS = {
    "a number changed": (_bump_a_number, "line 3: field 'checksum' does not match the line"),
    "not JSON": (
        lambda lines: [*lines[:2], b"{oops\n", *lines[3:]],
        "line 3: not valid JSON",
    ),
    "an episode twice": (
        lambda lines: [*lines[:2], lines[1], *lines[3:]],
        "line 3: episode ('test', 0, 'comm-100', 'top-left', 1) already recorded on line 2",
    ),
}


@pytest.mark.parametrize("name", list(HAND_EDITS))
def test_a_hand_edited_line_is_refused_by_resume_and_verify(
    mover: Path, six: Path, tmp_path: Path, name: str
) -> None:
    edit, message = HAND_EDITS[name]
    run = copy_run(six, tmp_path)
    edit_lines(run, edit)
    before = snapshot(run)
    with pytest.raises(RecordError, match=re.escape(f"{run / EPISODES_FILE}: {message}")):
        run_submission(mover, six_options(), run)
    assert snapshot(run) == before

    code, out = invoke("run", mover, "--out", run, *SIX, "--workers", "1")
    assert code == 2 and message in out, out
    assert snapshot(run) == before
    code, out = invoke("verify", run)
    assert code == 1 and f"FAIL {run}" in out and message in out, out


@pytest.mark.parametrize(
    ("args", "now"),
    [
        (
            ["--conditions", "comm-0"],
            "options.conditions: recorded ['comm-100', 'comm-80', 'comm-50', 'comm-0'], "
            "now ['comm-0']",
        ),
        (["--limit", "5"], "options.limit: recorded 6, now 5"),
        (["--isolated"], "options.isolated: recorded False, now True"),
        (["--decision-timeout", "3"], "options.decision_timeout: recorded 10.0, now 3.0"),
    ],
)
def test_a_resume_with_other_options_is_refused_and_writes_nothing(
    mover: Path, six: Path, tmp_path: Path, args: list[str], now: str
) -> None:
    run = copy_run(six, tmp_path)
    before = snapshot(run)
    code, out = invoke("run", mover, "--out", run, *SIX, *args, "--workers", "1")
    assert code == 2, out
    assert f"{run} holds a run with other options or code" in out
    # Each differing option is named on its own, with both values.
    assert now in " ".join(out.split())
    assert snapshot(run) == before


def test_a_resume_with_other_code_is_refused_and_verify_reports_it(tmp_path: Path) -> None:
    sub = write_submission(tmp_path / "sub")
    run = tmp_path / "run"
    run_submission(sub, six_options(limit=2), run)
    digest = code_digest(sub)
    (sub / "policy.py").write_text(RANDOM_MOVER + "# tuned\n")
    before = snapshot(run)
    changed = f"submission.code_sha256: recorded '{digest}', now"
    with pytest.raises(RunError, match=re.escape(changed)):
        run_submission(sub, six_options(limit=2), run)
    assert snapshot(run) == before
    code, out = invoke("verify", run)
    assert code == 1, out
    assert f"code digest {code_digest(sub)} differs from the recorded {digest}" in out

    write_submission(sub, policy=None, version="0.2.0")  # only the manifest is rewritten
    changed = "submission.version: recorded '0.1.0', now '0.2.0'"
    with pytest.raises(RunError, match=re.escape(changed)):
        run_submission(sub, six_options(limit=2), run)
    assert snapshot(run) == before


def test_a_submission_edited_between_runs_in_one_process_runs_its_new_code(
    tmp_path: Path,
) -> None:
    sub = write_submission(tmp_path / "sub", policy=STAY)
    options = six_options(limit=1)
    run_submission(sub, options, tmp_path / "before")
    (sub / "policy.py").write_text(RANDOM_MOVER)
    run_submission(sub, options, tmp_path / "after")
    assert provenance(tmp_path / "after")["submission"]["code_sha256"] == code_digest(sub)
    fresh = shutil.copytree(sub, tmp_path / "copy", ignore=shutil.ignore_patterns("__pycache__"))
    run_submission(Path(fresh), options, tmp_path / "fresh")  # another folder: imported afresh
    assert episodes(tmp_path / "fresh") != episodes(tmp_path / "before")
    assert episodes(tmp_path / "after") == episodes(tmp_path / "fresh")


# ------------------------------------------------------------------------------ verify


def test_a_complete_run_verifies_on_a_sample_and_in_full(six: Path) -> None:
    code, out = invoke("verify", six, "--sample", "3")
    assert code == 0, out
    assert f"OK {six}: record complete, 3 episodes replayed identically" in out
    code, out = invoke("verify", six, "--all")
    assert code == 0, out
    assert f"OK {six}: record complete, 6 episodes replayed identically" in out
    verdict = verify_run(six, sample=2, nonce=bytes(16))
    assert verdict.ok and verdict.checked == 2


def test_verify_of_a_submission_folder_checks_every_run_under_runs(tmp_path: Path) -> None:
    sub = write_submission(tmp_path / "sub")
    for name, maps in (("a", [0]), ("b", [9])):
        run_submission(sub, default_options(DS, maps=maps, limit=2), sub / "runs" / name)
    code, out = invoke("verify", sub, "--all")
    assert code == 0, out
    for name in ("a", "b"):
        assert f"OK {sub / 'runs' / name}: record complete, 2 episodes" in out


def test_verify_names_a_torn_last_line(six: Path, tmp_path: Path) -> None:
    run = copy_run(six, tmp_path)
    (run / EPISODES_FILE).write_bytes(episodes(six)[:-100])
    code, out = invoke("verify", run)
    assert code == 1
    assert f"FAIL {run}: {run / EPISODES_FILE}: line 6: cut short (no newline)" in out


@pytest.mark.parametrize(("dropped", "missing"), [([3], 1), ([4, 5], 2)])
def test_verify_says_how_many_episodes_are_missing(
    six: Path, tmp_path: Path, dropped: list[int], missing: int
) -> None:
    run = copy_run(six, tmp_path)
    edit_lines(run, lambda lines: [x for i, x in enumerate(lines) if i not in dropped])
    code, out = invoke("verify", run, "--all")
    assert code == 1
    first = line_key(DS, DS.episode_keys("test")[dropped[0]])
    assert f"{missing} of 6 episodes missing (first: {first})" in out
    assert "resume the run to complete it" in out


def test_verify_replays_and_names_what_differs(six: Path, tmp_path: Path) -> None:
    """A line sealed with a valid checksum, but of another episode's play: only the replay
    shows it."""
    run = copy_run(six, tmp_path)
    lines = episodes(six).decode().splitlines(keepends=True)
    first, second = parse_line(lines[0], "line 1"), parse_line(lines[1], "line 2")
    keyed = {k: getattr(first, k) for k in ("split", "map", "condition", "start", "replicate")}
    forged = second.model_copy(update=keyed).to_line()
    (run / EPISODES_FILE).write_text(forged + "".join(lines[1:]))
    code, out = invoke("verify", run, "--all")
    assert code == 1
    assert f"FAIL {run}: 1 problem(s)" in out
    assert f"episode {json.dumps(list(first.key))}: trajectory differs" in out


@pytest.mark.slow
def test_an_in_process_baseline_run_replays_identically_isolated(tmp_path: Path) -> None:
    nf = ROOT / "baselines" / "nearest_frontier"
    options = default_options(DS, maps=[3], conditions=["comm-50"], replicates=[2])
    run_submission(nf, options, tmp_path / "run")
    assert not provenance(tmp_path / "run")["options"]["isolated"]
    code, out = invoke("verify", tmp_path / "run", "--all", "--isolated")
    assert code == 0, out
    assert "record complete, 4 episodes replayed identically" in out
