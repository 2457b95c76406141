"""What a run refuses before or while it writes: bad option values, an --out it cannot use, a
second run into a held folder, a record without provenance; and an untrusted run never imports
the submission into the simulator's process."""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

import pytest
from submission_folders import RANDOM_MOVER, write_submission
from typer.testing import CliRunner

from benchmark.cli.app import app
from benchmark.harness import sandbox
from benchmark.harness.records import EPISODES_FILE
from benchmark.harness.run_folder import LOCK_FILE

TWO = ["--maps", "0", "--conditions", "comm-100", "--replicates", "0", "--limit", "2"]


def invoke(*args: object) -> tuple[int, str]:
    result = CliRunner().invoke(app, [str(a) for a in args], env={"COLUMNS": "300"})
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result.exit_code, result.output


@pytest.mark.parametrize(
    ("option", "value", "says"),
    [
        ("--limit", "0", "--limit"),
        ("--workers", "-1", "--workers"),
        ("--memory-mb", "0", "--memory-mb"),
        ("--decision-timeout", "0", "not a finite number of seconds above 0"),
        ("--decision-timeout", "nan", "not a finite number of seconds above 0"),
        ("--decision-timeout", "inf", "not a finite number of seconds above 0"),
        ("--setup-timeout", "-5", "not a finite number of seconds above 0"),
    ],
)
def test_bad_option_values_exit_2_naming_the_option(
    tmp_path: Path, option: str, value: str, says: str
) -> None:
    sub = write_submission(tmp_path / "test_submission")
    code, text = invoke("run", sub, "--out", tmp_path / "out", *TWO, option, value)
    assert code == 2, text
    assert says in " ".join(text.split())
    assert not (tmp_path / "out").exists()


def test_an_out_that_is_a_file_is_a_one_line_error(tmp_path: Path) -> None:
    sub = write_submission(tmp_path / "test_submission")
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    code, text = invoke("run", sub, "--out", blocker / "run", *TWO)
    assert code == 2, text
    assert "Traceback" not in text and str(blocker) in text
    assert len(text.strip().splitlines()) == 1


def test_a_second_run_into_a_held_folder_is_refused(tmp_path: Path) -> None:
    sub = write_submission(tmp_path / "test_submission")
    out = tmp_path / "out"
    out.mkdir()
    with (out / LOCK_FILE).open("a") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as a first run holds it
        code, text = invoke("run", sub, "--out", out, *TWO)
    assert code == 2, text
    assert "another run is writing into this folder" in text
    assert not (out / EPISODES_FILE).exists()
    code, text = invoke("run", sub, "--out", out, *TWO)  # once it is released, it runs
    assert code == 0, text
    assert not (out / LOCK_FILE).exists()


def test_episodes_without_provenance_are_refused_not_appended_to(tmp_path: Path) -> None:
    sub = write_submission(tmp_path / "test_submission")
    out = tmp_path / "out"
    out.mkdir()
    (out / EPISODES_FILE).write_text('{"some": "episode"}\n')
    code, text = invoke("run", sub, "--out", out, *TWO)
    assert code == 2, text
    assert "without its provenance.json" in " ".join(text.split())
    assert (out / EPISODES_FILE).read_text() == '{"some": "episode"}\n'


def test_a_complete_record_is_left_exactly_as_it_is(tmp_path: Path) -> None:
    sub = write_submission(tmp_path / "test_submission")
    out = tmp_path / "out"
    assert invoke("run", sub, "--out", out, *TWO)[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    code, text = invoke("run", sub, "--out", out, *TWO)
    assert code == 0, text
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.slow
@pytest.mark.skipif(
    sandbox.sandbox_problem() is not None and not os.environ.get("CI"),
    reason="no sandbox here",
)
def test_an_isolated_run_never_imports_the_submission_here(tmp_path: Path) -> None:
    marker = tmp_path / "imported_in_the_host"
    policy = f"import pathlib\ntry:\n    pathlib.Path({str(marker)!r}).touch()\nexcept OSError:\n"
    policy += "    pass\n" + RANDOM_MOVER
    sub = write_submission(tmp_path / "test_submission", policy=policy)
    code, text = invoke("run", sub, "--out", tmp_path / "out", *TWO, "--isolated")
    assert code == 0, text
    assert not marker.exists()
    code, text = invoke("run", sub, "--out", tmp_path / "trusted", *TWO)  # the control
    assert code == 0 and marker.exists()
