"""A policy error of any kind fails its episode only, in process and in the sandbox: the run
records it, plays the other episodes, and exits 1; nothing escapes into the runner."""

from __future__ import annotations

from pathlib import Path

import pytest
from submission_folders import BAD_ROBOT, BAD_STEP, misbehaving_policy, write_submission
from typer.testing import CliRunner

from benchmark.cli.app import app
from benchmark.harness.records import read_episodes

THREE = ["--maps", "0", "--conditions", "comm-100", "--replicates", "0"]
THREE += ["--starts", "top-left,top-right,bottom-left"]

FAULTS = {
    "exits": ("raise SystemExit(0)", "act() raised SystemExit(0)", "SystemExit(0)"),
    "repr raises": (
        "class Sly(Exception):\n"
        "    def __repr__(self):\n"
        "        raise ValueError('no repr for you')\n"
        "raise Sly()",
        "act() raised <Sly whose repr raised>",
        "Sly whose repr raised",
    ),
    "deep message": (
        "deep = []\nfor _ in range(100_000):\n    deep = [deep]\n"
        "return Action(move=0, message=deep)",
        "message is nested too deeply to encode",
        "not JSON",
    ),
    "markup in an error": (
        "raise ValueError('[/] [bold]not markup[/bold]')",
        "act() raised ValueError('[/] [bold]not markup[/bold]')",
        "[/] [bold]not markup[/bold]",
    ),
}


def run(tmp_path: Path, snippet: str, *extra: str) -> tuple[int, str, list[str | None]]:
    sub = write_submission(tmp_path / "sub", policy=misbehaving_policy(snippet))
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(sub), "--out", str(out), *THREE, *extra])
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    lines, _ = read_episodes(out)
    return result.exit_code, " ".join(result.output.split()), [line.error for line in lines]


@pytest.mark.parametrize("case", list(FAULTS))
def test_in_process_faults_fail_their_episode_only(tmp_path: Path, case: str) -> None:
    snippet, reason, _ = FAULTS[case]
    code, text, errors = run(tmp_path, snippet, "--workers", "1")
    assert code == 1, text
    assert "1 episode(s) failed" in text
    assert errors == [f"robot {BAD_ROBOT} at step {BAD_STEP}: {reason}", None, None]


@pytest.mark.slow
@pytest.mark.parametrize("case", list(FAULTS))
def test_sandboxed_faults_fail_their_episode_only(tmp_path: Path, case: str) -> None:
    snippet, _, fragment = FAULTS[case]
    code, text, errors = run(tmp_path, snippet, "--isolated", "--workers", "1")
    assert code == 1, text
    assert errors[1:] == [None, None]
    assert errors[0] is not None and fragment in errors[0]
    assert errors[0].startswith(f"robot {BAD_ROBOT} at step {BAD_STEP}: ")


def test_an_answer_after_a_swallowed_timeout_is_refused(tmp_path: Path) -> None:
    swallow = (
        "import time\n"
        "try:\n"
        "    time.sleep(3)\n"
        "except BaseException:\n"
        "    pass\n"
        "return Action(move=0)"
    )
    code, text, errors = run(tmp_path, swallow, "--workers", "1", "--decision-timeout", "0.5")
    assert code == 1, text
    assert errors == [
        f"robot {BAD_ROBOT} at step {BAD_STEP}: no answer within 0.5 s (it came late: stopped)",
        None,
        None,
    ]


@pytest.mark.slow
def test_check_fails_a_policy_that_exits(tmp_path: Path) -> None:
    exits = misbehaving_policy("raise SystemExit(0)")
    sub = write_submission(tmp_path / "test_submission", policy=exits)
    result = CliRunner().invoke(app, ["check", str(sub)], env={"COLUMNS": "300"})
    assert result.exit_code == 1, result.output
    assert "SystemExit" in result.output
