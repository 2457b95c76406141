"""What `mre-bench run` does with bad input, each case with a submission written for it.

A submission or dataset that cannot be used is refused before anything is written: a clear
error naming the file and the field, exit code 2, no run folder. A policy that breaks the
interface, hangs or crashes fails its own episode only: the episode is recorded with an error
naming the robot, the step and the reason, the run goes on, and the command exits 1.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import time
from pathlib import Path

import pytest
from submission_folders import BAD_ROBOT, BAD_STEP, DROP, misbehaving_policy, write_submission
from typer.testing import CliRunner

from benchmark.cli.app import app
from benchmark.dataset import DatasetError, load_dataset
from benchmark.dataset.store import ENV_ROOT
from benchmark.harness.records import EPISODES_FILE, RunOptions, read_episodes
from benchmark.harness.runner import default_options, run_submission

ROOT = Path(__file__).resolve().parents[1]
DS = load_dataset("usar-v1")
cli = CliRunner()

THREE = ["--maps", "0", "--conditions", "comm-100", "--replicates", "0"]
THREE += ["--starts", "top-left,top-right,bottom-left"]
"""Three episodes: the misbehaving policies break the first (top-left) and play the others."""


def three_options(**changes: object) -> RunOptions:
    three = {"maps": [0], "conditions": ["comm-100"], "replicates": [0],
             "starts": ["top-left", "top-right", "bottom-left"]}  # fmt: skip
    return default_options(DS, **{**three, **changes})


def invoke(*args: object) -> tuple[int, str]:
    """Run ``mre-bench ARGS`` in this process; its exit code and its output (stdout and stderr)
    with runs of whitespace made single spaces, so wrapped lines read as one."""
    result = cli.invoke(app, [str(a) for a in args], env={"COLUMNS": "400"})
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception  # a crash, not an exit code the command chose
    return result.exit_code, " ".join(result.output.split())


def errors(run: Path) -> list[str | None]:
    lines, _ = read_episodes(run)
    return [line.error for line in lines]


def failed_at_step_5(reason: str) -> str:
    return f"robot {BAD_ROBOT} at step {BAD_STEP}: {reason}"


# ------------------------------------------------------------------------------ submissions

WEIGHTS_SHA = hashlib.sha256(b"weights").hexdigest()

BAD_SUBMISSIONS: dict[str, tuple[dict, list[str]]] = {
    "malformed TOML": (
        {"manifest": 'name = "unterminated\nversion = "1"\n'},
        ["submission.toml: not valid TOML"],
    ),
    "unknown field": (
        {"nmae": "typo"},
        ["submission.toml: field 'nmae': Extra inputs are not permitted"],
    ),
    "missing field": (
        {"description": DROP},
        ["submission.toml: field 'description': Field required"],
    ),
    "bad name": ({"name": "My Method"}, ["submission.toml: field 'name': String should match"]),
    "bad entry point": (
        {"entry_point": "policy.make_policy"},
        ["submission.toml: field 'entry_point': String should match"],
    ),
    "no module file": (
        {"policy": None},
        ["submission.toml: field 'entry_point' ('policy:make_policy'): no file policy.py"],
    ),
    "no factory": (
        {"entry_point": "policy:build_team"},
        ["submission.toml: field 'entry_point'", "policy has no callable 'build_team'"],
    ),
    "import error": (
        {"policy": "import a_module_nobody_wrote\n"},
        [
            "submission.toml: field 'entry_point' ('policy:make_policy'): importing it raised",
            "ModuleNotFoundError(\"No module named 'a_module_nobody_wrote'\")",
        ],
    ),
    "raises on import": (
        {"policy": "raise RuntimeError('broken at import')\n"},
        ["field 'entry_point'", "importing it raised RuntimeError('broken at import')"],
    ),
    "trained on a test split": (
        {"trained": True, "trained_on": "usar-v1/test"},
        ["submission.toml: field 'trained_on'", "'usar-v1/test' is a test split"],
    ),
    "a table trained on a test split": (
        {"trained": True, "trained_on": {"usar-v1": "usar-v1/train", "large-v1": "large-v1/test"}},
        ["submission.toml: field 'trained_on'", "'large-v1/test' is a test split"],
    ),
    "trained_on not a split": (
        {"trained": True, "trained_on": "usar-v1"},
        ["field 'trained_on'", "'usar-v1' is not DATASET/SPLIT"],
    ),
    "no weights for the dataset": (
        {"trained": True, "trained_on": {"floorplan-v1": "floorplan-v1/train"}},
        [
            "submission.toml: field 'trained_on' has weights for floorplan-v1; none for dataset "
            "'usar-v1'"
        ],
    ),
    "weights missing": (
        {"files": {"weights.bin": WEIGHTS_SHA}},
        ["submission.toml: field 'files.weights.bin': file is missing"],
    ),
    "weights changed": (
        {"files": {"weights.bin": WEIGHTS_SHA}, "extra_files": {"weights.bin": "retrained"}},
        ["weights.bin: sha256", f"does not match field 'files.weights.bin' ({WEIGHTS_SHA})"],
    ),
}


@pytest.mark.parametrize("case", list(BAD_SUBMISSIONS))
def test_a_broken_submission_is_refused_naming_file_and_field(tmp_path: Path, case: str) -> None:
    kwargs, fragments = BAD_SUBMISSIONS[case]
    sub = write_submission(tmp_path / "sub", **kwargs)
    out = tmp_path / "out"
    code, text = invoke("run", sub, "--out", out, "--limit", "2", "--workers", "1")
    assert code == 2, text
    assert f"error: {sub}" in text, text
    for fragment in fragments:
        assert fragment in text
    assert "Traceback" not in text
    assert not out.exists()


def test_a_folder_that_is_not_there_is_refused(tmp_path: Path) -> None:
    code, text = invoke("run", tmp_path / "nowhere", "--out", tmp_path / "out")
    assert code == 2 and f"error: {tmp_path / 'nowhere'}: not a folder" in text
    assert not (tmp_path / "out").exists()


def test_an_unknown_executor_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    sub = write_submission(tmp_path / "sub")
    out = tmp_path / "out"
    code, text = invoke("run", sub, "--out", out, "--limit", "1", "--executor", "rey")
    assert code == 2 and "--executor must be local or ray, not 'rey'" in text
    assert not out.exists()


# ------------------------------------------------------------------------------ policies

MISBEHAVIOURS = {
    "raises": ("raise RuntimeError('boom')", "act() raised RuntimeError('boom')"),
    "move out of range": ("return Action(move=9)", "move 9 is not in 0..8"),
    "move not an int": ("return Action(move=1.5)", "move 1.5 is not an int"),
    "not an action": ("return 'north'", "act() returned str, not an Action"),
    "goal off the map": ("return Action.to((20, 3))", "goal (20, 3) is outside the 20x20 map"),
    "move and goal": (
        "return Action(move=2, goal=(0, 0))",
        "an action has a move or a goal, not both",
    ),
    "message over 1 KiB": (
        "return Action(message='x' * 1100)",
        "message is 1102 bytes, over the 1024-byte limit",
    ),
    "message not JSON": (
        "return Action(message={1, 2})",
        "message is not JSON-serialisable: Object of type set is not JSON serializable",
    ),
}


@pytest.mark.parametrize("case", list(MISBEHAVIOURS))
def test_a_policy_that_breaks_the_interface_fails_its_episode_only(
    tmp_path: Path, case: str
) -> None:
    snippet, reason = MISBEHAVIOURS[case]
    sub = write_submission(tmp_path / "sub", policy=misbehaving_policy(snippet))
    out = tmp_path / "out"
    code, text = invoke("run", sub, "--out", out, *THREE, "--workers", "1")
    assert code == 1, text
    assert "1 episode(s) failed (see the error field)" in text
    assert re.search(r"comm-100\W+3\W+1\W", text)  # the summary table: 3 episodes, 1 failed
    lines, _ = read_episodes(out)
    assert [line.error for line in lines] == [failed_at_step_5(reason), None, None]
    assert [line.metrics.steps for line in lines] == [BAD_STEP - 1, 300, 300]
    if case == "raises":  # a failed episode replays as failed: the record verifies
        code, text = invoke("verify", out, "--all")
        assert code == 0, text


@pytest.mark.parametrize("workers", [1, 2])
def test_a_busy_loop_in_process_is_stopped_by_the_decision_timeout(
    tmp_path: Path, workers: int
) -> None:
    sub = write_submission(tmp_path / "sub", policy=misbehaving_policy("while True:\n    pass"))
    out = tmp_path / "out"
    began = time.monotonic()
    code, text = invoke(
        "run", sub, "--out", out, *THREE, "--decision-timeout", "0.5", "--workers", workers
    )
    assert time.monotonic() - began < 20
    assert code == 1, text
    assert "1 episode(s) failed" in text
    assert errors(out) == [failed_at_step_5("no answer within 0.5 s (stopped)"), None, None]


ISOLATED_FAILURES = {
    "hangs": ("time.sleep(60)", "no answer within 0.5 s (stopped)", "0.5"),
    # A death is seen at once; the longer limit keeps a loaded machine from reporting it as a
    # timeout first (seen in CI with 0.5 s).
    "exits": ("os._exit(3)", "policy process died (exit code 3)", "5"),
    "segfaults": (
        "import ctypes, resource\n"
        "resource.setrlimit(resource.RLIMIT_CORE, (0, 0))\n"
        "ctypes.string_at(0)",
        "policy process died (exit code -11)",
        "5",
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(ISOLATED_FAILURES))
def test_an_isolated_policy_that_hangs_or_dies_fails_its_episode_only(
    tmp_path: Path, case: str
) -> None:
    snippet, reason, limit = ISOLATED_FAILURES[case]
    sub = write_submission(tmp_path / "sub", policy=misbehaving_policy(snippet))
    out = tmp_path / "out"
    began = time.monotonic()
    code, text = invoke(
        "run", sub, "--out", out, *THREE[:-1], "top-left,top-right", "--isolated",
        "--decision-timeout", limit, "--workers", "1",
    )  # fmt: skip
    assert time.monotonic() - began < 30
    assert code == 1, text
    assert "1 episode(s) failed" in text
    assert errors(out) == [failed_at_step_5(reason), None]


@pytest.mark.slow
def test_isolated_policies_that_break_the_interface_fail_their_episodes_only(
    tmp_path: Path,
) -> None:
    """Each start corner's episode breaks differently; the last one plays to its end."""
    snippet = (
        "if self.corner == 'top-left':\n"
        "    raise RuntimeError('boom')\n"
        "if self.corner == 'top-right':\n"
        "    return Action(message='x' * 1100)\n"
        "return Action.to((3, -1))"
    )
    corners = ("top-left", "top-right", "bottom-left")
    sub = write_submission(tmp_path / "sub", policy=misbehaving_policy(snippet, corners))
    options = three_options(starts=[*corners, "bottom-right"], isolated=True)
    summary = run_submission(sub, options, tmp_path / "out")
    assert (summary.ran, summary.failed) == (4, 3)
    assert errors(tmp_path / "out") == [
        failed_at_step_5("act() raised RuntimeError('boom')"),
        failed_at_step_5("message is 1102 bytes, over the 1024-byte limit"),
        failed_at_step_5("goal (3, -1) is outside the 20x20 map"),
        None,
    ]
    timings = (tmp_path / "out" / "timings.jsonl").read_text().splitlines()
    assert all("cpu_s" not in json.loads(t) for t in timings)  # spent in sandboxes: not counted


@pytest.mark.slow
def test_an_isolated_policy_over_its_memory_limit_fails_its_episode(tmp_path: Path) -> None:
    sub = write_submission(tmp_path / "sub", policy=misbehaving_policy("bytearray(4 << 30)"))
    options = three_options(starts=["top-left", "top-right"], isolated=True, memory_mb=3072)
    run_submission(sub, options, tmp_path / "out")
    assert errors(tmp_path / "out") == [failed_at_step_5("act() raised MemoryError()"), None]


@pytest.mark.slow
def test_an_isolated_run_limits_policy_memory_by_default(tmp_path: Path) -> None:
    check = (
        "import resource\n"
        "if resource.getrlimit(resource.RLIMIT_AS)[0] == resource.RLIM_INFINITY:\n"
        "    raise RuntimeError('no memory limit')"
    )
    sub = write_submission(tmp_path / "sub", policy=misbehaving_policy(check))
    code, text = invoke("run", sub, "--out", tmp_path / "out", *THREE[:-1], "top-left",
                        "--isolated", "--workers", "1")  # fmt: skip
    assert errors(tmp_path / "out") == [None]
    assert code == 0, text


# ------------------------------------------------------------------------------ datasets


@pytest.fixture
def datasets(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A copy of usar-v1 that ``load_dataset("usar-v1")`` finds instead of the real one."""
    root = tmp_path / "datasets"
    shutil.copytree(ROOT / "datasets" / "usar-v1", root / "usar-v1")
    monkeypatch.setenv(ENV_ROOT, str(root))
    return root / "usar-v1"


def _flip_a_cell(ds: Path) -> str:
    path = ds / "maps" / "test" / "004.txt"
    data = bytearray(path.read_bytes())
    i = data.index(b".", 30)
    data[i : i + 1] = b"#"
    path.write_bytes(bytes(data))
    return f"{path}: sha256 does not match the manifest's files entry"


def _drop_a_map(ds: Path) -> str:
    path = ds / "maps" / "test" / "007.txt"
    path.unlink()
    return f"{path}: listed in files, but missing"


def _add_a_file(ds: Path) -> str:
    path = ds / "maps" / "test" / "010.txt"
    shutil.copy(ds / "maps" / "test" / "000.txt", path)
    return f"{path}: not listed in the manifest's files"


TAMPERINGS = {"a cell flipped": _flip_a_cell, "a map gone": _drop_a_map, "a map added": _add_a_file}


@pytest.mark.parametrize("case", list(TAMPERINGS))
def test_a_dataset_that_does_not_match_its_manifest_is_refused_before_any_episode(
    datasets: Path, tmp_path: Path, case: str
) -> None:
    problem = TAMPERINGS[case](datasets)
    sub = write_submission(tmp_path / "sub")
    out = tmp_path / "out"
    options = default_options(load_dataset("usar-v1"), maps=[0], limit=2)
    with pytest.raises(DatasetError, match=re.escape(problem)):
        run_submission(sub, options, out)
    assert not out.exists()
    code, text = invoke("run", sub, "--out", out, "--maps", "0", "--limit", "2")
    assert code == 2, text
    assert f"error: {datasets}: " in text and "problem(s) against manifest.json" in text
    assert problem in text
    assert not out.exists()


def test_a_dataset_whose_schedules_drifted_is_refused_before_any_episode(
    datasets: Path, tmp_path: Path
) -> None:
    manifest = json.loads((datasets / "manifest.json").read_text())
    manifest["schedules"]["test/000/comm-100/top-left/0"] = "0" * 64
    (datasets / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    sub = write_submission(tmp_path / "sub")
    out = tmp_path / "out"
    result = cli.invoke(app, ["run", str(sub), "--out", str(out), "--limit", "2"])
    text = " ".join(result.output.split())
    assert result.exit_code == 2, text
    assert "test/000/comm-100/top-left/0" in text and "failure schedule" in text
    assert not (out / EPISODES_FILE).exists()
