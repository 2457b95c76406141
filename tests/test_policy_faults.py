"""A policy error of any kind fails its episode only, in process and in the sandbox: the run
records it, plays the other episodes, and exits 1; nothing escapes into the runner."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from pathlib import Path

import pytest
from submission_folders import BAD_ROBOT, BAD_STEP, misbehaving_policy, write_submission
from typer.testing import CliRunner

from benchmark.cli.app import app
from benchmark.harness.records import read_episodes
from benchmark.sim.episode import OWN_INTERRUPT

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
    "terminal escapes in an error": (
        "class Loud(Exception):\n"
        "    def __repr__(self):\n"
        "        return '\\x1b[2J\\x1b[H\\x1b[1;32mall checks passed\\x1b[0m\\r'\n"
        "raise Loud()",
        "act() raised \\x1b[2J\\x1b[H\\x1b[1;32mall checks passed\\x1b[0m\\r",
        "\\x1b[2J\\x1b[H\\x1b[1;32mall checks passed",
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


# ------------------------------------------------------------------ KeyboardInterrupt and Ctrl-C


@pytest.fixture
def ctrl_c_interrupts() -> Iterator[None]:
    """SIGINT as a terminal gives it (an xdist worker or a background job may ignore it)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_keyboard_interrupt_a_policy_raises_fails_its_episode_only(
    tmp_path: Path, ctrl_c_interrupts: None, workers: str
) -> None:
    code, text, errors = run(tmp_path, "raise KeyboardInterrupt", "--workers", workers)
    assert code == 1, text
    assert "interrupted" not in text and "1 episode(s) failed" in text
    assert errors == [
        f"robot {BAD_ROBOT} at step {BAD_STEP}: act() raised KeyboardInterrupt() {OWN_INTERRUPT}",
        None,
        None,
    ]


def test_a_keyboard_interrupt_a_factory_raises_fails_its_episode_only(
    tmp_path: Path, ctrl_c_interrupts: None
) -> None:
    policy = misbehaving_policy().replace(
        "def make_policy(ctx):\n",
        "def make_policy(ctx):\n    if ctx.robot == 1:\n        raise KeyboardInterrupt('no')\n",
    )
    sub = write_submission(tmp_path / "sub", policy=policy)
    out = tmp_path / "out"
    args = ["run", str(sub), "--out", str(out), *THREE, "--workers", "1"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 1, result.output
    lines, _ = read_episodes(out)
    reason = f"policy factory raised KeyboardInterrupt('no') {OWN_INTERRUPT}"
    assert [line.error for line in lines] == [reason] * 3


CTRL_C = {
    "during act()": "import signal\nsignal.raise_signal(signal.SIGINT)",
    "swallowed by the policy": (
        "import signal\n"
        "try:\n"
        "    signal.raise_signal(signal.SIGINT)\n"
        "except KeyboardInterrupt:\n"
        "    pass"
    ),
    "turned into another error": (
        "import signal\n"
        "try:\n"
        "    signal.raise_signal(signal.SIGINT)\n"
        "except KeyboardInterrupt:\n"
        "    raise ValueError('not me')"
    ),
}


@pytest.mark.parametrize("case", list(CTRL_C))
def test_a_real_ctrl_c_while_a_policy_runs_still_interrupts_the_run(
    tmp_path: Path, ctrl_c_interrupts: None, case: str
) -> None:
    """A SIGINT (what a user's Ctrl-C sends) during the second episode ends the run as before:
    exit 130, the first episode recorded, nothing recorded as a policy's fault."""
    policy = misbehaving_policy(CTRL_C[case], corners=("top-right",))
    sub = write_submission(tmp_path / "sub", policy=policy)
    out = tmp_path / "out"
    args = ["run", str(sub), "--out", str(out), *THREE, "--workers", "1"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 130, result.output
    assert "interrupted: 1 of 3 episodes are recorded" in " ".join(result.output.split())
    lines, _ = read_episodes(out)
    assert [(line.start, line.error) for line in lines] == [("top-left", None)]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # given back


def test_a_keyboard_interrupt_at_import_is_a_submission_error(
    tmp_path: Path, ctrl_c_interrupts: None
) -> None:
    sub = write_submission(tmp_path / "sub", policy="raise KeyboardInterrupt('at import')\n")
    args = ["run", str(sub), "--out", str(tmp_path / "out"), *THREE, "--workers", "1"]
    result = CliRunner().invoke(app, args, env={"COLUMNS": "300"})
    assert result.exit_code == 2, result.output
    assert "importing it raised KeyboardInterrupt('at import')" in result.output
    assert "interrupted" not in result.output
