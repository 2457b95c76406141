"""Text from a policy (its errors and reprs) or from a file people wrote (manifests, folder names,
records) never reaches the terminal with its control characters: an error once cleared the
screen and printed a fake green verdict (issue 26). Records hold the escaped text too."""

from __future__ import annotations

import io
import re
from pathlib import Path

import pytest
from rich.table import Table
from rich.text import Text
from submission_folders import misbehaving_policy, write_submission
from typer.testing import CliRunner

from benchmark.api.policy import PolicyError, describe
from benchmark.api.text import printable
from benchmark.cli.app import app
from benchmark.cli.console import SafeConsole, styled

FAKE_VERDICT = "\x1b[2J\x1b[H\x1b[1;32mall checks passed\x1b[0m"
HOSTILE = FAKE_VERDICT + "\r\x07\x9b31m\u202etxt.exe\x00"
"""Clears the screen, paints a green verdict, returns the carriage, rings, an 8-bit CSI, a
right-to-left override and a NUL."""
ESCAPED = r"\x1b[2J\x1b[H\x1b[1;32mall checks passed\x1b[0m\r\x07\x9b31m\u202etxt.exe\x00"

STYLE = re.compile(r"\x1b\[[0-9;]*m|\x1b\]8;[^\x1b]*\x1b\\")
"""The only escapes a console may write: its own colours and links (``log``'s to its caller)."""


def unsafe(output: str) -> list[str]:
    """What a terminal would act on in ``output``, beyond colours, newlines and tabs."""
    return re.findall(
        r"[\x00-\x08\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]", STYLE.sub("", output)
    )


def test_printable_escapes_control_characters_as_python_writes_them() -> None:
    assert printable(HOSTILE) == ESCAPED
    assert printable("two\nlines\tand a tab\n", keep="\n\t") == "two\nlines\tand a tab\n"
    assert printable("two\nlines") == r"two\nlines"
    assert printable("plain text, é and 漢字 stay") == "plain text, é and 漢字 stay"


def test_policy_errors_and_reprs_hold_the_escaped_text() -> None:
    class Loud(Exception):
        def __repr__(self) -> str:
            return HOSTILE

    assert describe(Loud()) == ESCAPED
    nameless = type(FAKE_VERDICT, (), {"__repr__": lambda self: 1 / 0})()
    assert describe(nameless) == f"<{printable(FAKE_VERDICT)} whose repr raised>"
    assert printable(FAKE_VERDICT) == r"\x1b[2J\x1b[H\x1b[1;32mall checks passed\x1b[0m"
    error = PolicyError(1, 5, f"act() raised {HOSTILE}\nsecond line")
    assert str(error) == rf"robot 1 at step 5: act() raised {ESCAPED}\nsecond line"
    assert error.reason == rf"act() raised {ESCAPED}\nsecond line"


@pytest.mark.parametrize("colour", [False, True], ids=["plain", "terminal"])
@pytest.mark.parametrize("markup", [False, True], ids=["markup off", "markup on"])
def test_the_consoles_print_no_control_character_whatever_the_renderable(
    colour: bool, markup: bool
) -> None:
    out = io.StringIO()
    console = SafeConsole(file=out, force_terminal=colour, markup=markup, width=300)
    console.print(f"error: {HOSTILE}")
    console.print(styled("bold red", f"FAIL {HOSTILE}", f" {HOSTILE}"))
    console.print(Text.assemble(("green part ", "green"), (HOSTILE, "bold"), " plain"))
    table = Table("item", "detail")
    table.add_row(HOSTILE, Text(HOSTILE, style="red"))
    console.print(table)
    console.log(HOSTILE)
    console.print("kept:\ttab\nnewline")
    printed = out.getvalue()
    assert unsafe(printed) == []
    assert STYLE.sub("", printed).count(r"\x1b[2J\x1b[H") == 7
    assert "kept:   tab\nnewline" in STYLE.sub("", printed)  # rich expands the tab
    if colour:  # styles still work: the red label is red
        assert "\x1b[1;31mFAIL" in printed


def test_styles_survive_escaping_on_the_right_characters() -> None:
    out = io.StringIO()
    console = SafeConsole(file=out, force_terminal=True, markup=False, width=300)
    console.print(Text.assemble(("\x1b[2Jred", "red"), " plain ", ("blue\x07", "blue")))
    assert out.getvalue() == "\x1b[31m\\x1b[2Jred\x1b[0m plain \x1b[34mblue\x1b[0m\n"


def test_an_error_naming_a_hostile_folder_prints_it_escaped(tmp_path: Path) -> None:
    folder = tmp_path / f"sub{FAKE_VERDICT}"
    folder.mkdir()
    args = ["run", str(folder), "--out", str(tmp_path / "out")]
    result = CliRunner().invoke(app, args, env={"COLUMNS": "300"})
    assert result.exit_code == 2, result.output
    assert unsafe(result.output) == []
    assert r"sub\x1b[2J\x1b[H\x1b[1;32mall checks passed\x1b[0m" in result.output


def test_an_episode_whose_policy_raises_escapes_prints_them_escaped(tmp_path: Path) -> None:
    loud = (
        "class Loud(Exception):\n"
        "    def __repr__(self):\n"
        f"        return {FAKE_VERDICT!r}\n"
        "raise Loud()"
    )
    sub = write_submission(tmp_path / "sub", policy=misbehaving_policy(loud))
    args = ["episode", str(sub), "--map", "0", "--condition", "comm-100", "--start", "top-left"]
    result = CliRunner().invoke(app, args, env={"COLUMNS": "300"})
    assert result.exception is None or isinstance(result.exception, SystemExit), result.output
    assert unsafe(result.output) == []
    assert r"act() raised \x1b[2J\x1b[H\x1b[1;32mall checks passed" in result.output


@pytest.mark.slow
def test_check_prints_a_hostile_manifest_and_policy_escaped(tmp_path: Path) -> None:
    loud = f"raise ValueError({FAKE_VERDICT!r})"
    sub = write_submission(
        tmp_path / "test_submission", policy=misbehaving_policy(loud), version=FAKE_VERDICT
    )
    result = CliRunner().invoke(app, ["check", str(sub)], env={"COLUMNS": "300"})
    assert result.exit_code == 1, result.output
    assert unsafe(result.output) == []
    assert r"\x1b[2J\x1b[H\x1b[1;32mall checks passed" in result.output
