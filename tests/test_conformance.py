"""The public conformance check: each way a submission can be wrong fails the item it should,
with a message that says where (every bundled baseline passing it: tests/test_bundled_checks.py).

Items 1 and 2 execute nothing. The tests of items 3 to 6 that are not marked slow run the check
``trusted`` (the code unsandboxed in a child process; the isolated run in the sandbox), the slow
ones in the default, sandboxed mode; ``tests/test_check_sandboxed.py`` shows what each mode lets
a hostile submission do."""

from __future__ import annotations

import hashlib
import re
import textwrap
from pathlib import Path

import pytest
import typer
from submission_folders import SHARED_STATE
from typer.testing import CliRunner

from benchmark import PACKAGE_ROOT
from benchmark.cli.check import check_command
from benchmark.harness.conformance import (
    DETERMINISM,
    ENTRY_POINT,
    EPISODE,
    FILES,
    ISOLATION,
    ITEMS,
    MANIFEST,
    CheckReport,
    check_submission,
)
from benchmark.harness.submission import MANIFEST_NAME

BASELINES = sorted(p.parent for p in (PACKAGE_ROOT / "baselines").glob(f"*/{MANIFEST_NAME}"))

MANIFEST_TEXT = """\
name = "probe"
version = "0.1.0"
authors = ["A. Tester"]
description = "A policy written by a test."
entry_point = "policy:make_policy"
"""

STAY = """\
from benchmark.api.policy import Action


class Policy:
    def __init__(self, ctx):
        self.robot = ctx.robot

    def act(self, obs):
        return Action.stay()


def make_policy(ctx):
    return Policy(ctx)
"""


def write_submission(
    root: Path, policy: str = STAY, manifest: str = MANIFEST_TEXT, **files: bytes
) -> Path:
    """A submission folder under ``root`` with this manifest, ``policy.py`` and extra files."""
    folder = root / "probe"
    folder.mkdir()
    (folder / MANIFEST_NAME).write_text(manifest)
    (folder / "policy.py").write_text(textwrap.dedent(policy))
    for name, data in files.items():
        (folder / name).write_bytes(data)
    return folder


def failed_item(report: CheckReport, name: str) -> str:
    """The detail of the report's first failure, which must be the item ``name``."""
    assert not report.ok
    assert report.failures, report.items
    first = report.failures[0]
    assert first.name == name, report.items
    return " ".join(first.detail.split())


# ------------------------------------------------------------------------------ the baselines


# ------------------------------------------------------------------------------ items 1 to 3


def test_malformed_toml_fails_the_manifest_and_stops(tmp_path: Path) -> None:
    folder = write_submission(tmp_path, manifest='name = "probe\nversion = 1\n')
    report = check_submission(folder)
    detail = failed_item(report, MANIFEST)
    assert f"{folder / MANIFEST_NAME}: not valid TOML" in detail
    assert len(report.items) == 1  # nothing after a failure of the first three items


def test_a_folder_not_named_as_its_manifest_fails_the_manifest(tmp_path: Path) -> None:
    folder = write_submission(tmp_path)
    folder = folder.rename(tmp_path / "nearest_frontier")
    report = check_submission(folder)
    detail = failed_item(report, MANIFEST)
    assert f"{folder / MANIFEST_NAME}: field 'name' is 'probe', but the folder is" in detail
    assert len(report.items) == 1


def test_unknown_manifest_field_is_named(tmp_path: Path) -> None:
    folder = write_submission(tmp_path, manifest=MANIFEST_TEXT + 'trianed_on = "usar-v1/train"\n')
    detail = failed_item(check_submission(folder), MANIFEST)
    assert str(folder / MANIFEST_NAME) in detail
    assert "field 'trianed_on'" in detail and "Extra inputs are not permitted" in detail


def test_missing_entry_point_file_is_named(tmp_path: Path) -> None:
    manifest = MANIFEST_TEXT.replace("policy:make_policy", "agent:make_policy")
    folder = write_submission(tmp_path, manifest=manifest)
    report = check_submission(folder, trusted=True)
    detail = failed_item(report, ENTRY_POINT)
    assert "field 'entry_point'" in detail and "no file agent.py" in detail
    assert [item.name for item in report.items] == [MANIFEST, FILES, ENTRY_POINT]


def test_import_error_in_the_module_is_reported(tmp_path: Path) -> None:
    folder = write_submission(tmp_path, "import not_a_module_anyone_has\n" + STAY)
    detail = failed_item(check_submission(folder, trusted=True), ENTRY_POINT)
    assert "importing it raised" in detail and "not_a_module_anyone_has" in detail


def test_factory_that_is_not_callable_is_reported(tmp_path: Path) -> None:
    folder = write_submission(tmp_path, "make_policy = 3\n")
    detail = failed_item(check_submission(folder, trusted=True), ENTRY_POINT)
    assert "no callable 'make_policy'" in detail


def test_missing_weights_file_is_named(tmp_path: Path) -> None:
    manifest = MANIFEST_TEXT + f'[files]\n"weights.bin" = "{"0" * 64}"\n'
    folder = write_submission(tmp_path, manifest=manifest)
    detail = failed_item(check_submission(folder), FILES)
    assert "field 'files.weights.bin': file is missing" in detail


def test_wrong_sha256_of_a_weights_file_is_named(tmp_path: Path) -> None:
    data = b"\x00\x01 not the weights that were hashed"
    manifest = MANIFEST_TEXT + f'[files]\n"weights.bin" = "{"0" * 64}"\n'
    folder = write_submission(tmp_path, manifest=manifest, **{"weights.bin": data})
    detail = failed_item(check_submission(folder), FILES)
    actual = hashlib.sha256(data).hexdigest()
    expected = f"{folder / 'weights.bin'}: sha256 {actual} does not match field 'files.weights.bin'"
    assert expected in detail


@pytest.mark.slow
def test_listed_weights_with_the_right_sha256_pass(tmp_path: Path) -> None:
    data = b"weights"
    manifest = MANIFEST_TEXT + f'[files]\n"w.bin" = "{hashlib.sha256(data).hexdigest()}"\n'
    report = check_submission(write_submission(tmp_path, manifest=manifest, **{"w.bin": data}))
    assert report.ok, report.failures


# ------------------------------------------------------------------------------ items 4 to 6


def test_policy_that_raises_mid_episode_names_robot_and_step(tmp_path: Path) -> None:
    policy = STAY.replace(
        "        return Action.stay()",
        "        if self.robot == 1 and obs.step == 5:\n"
        "            raise ValueError('lost my map')\n"
        "        return Action.stay()",
    )
    report = check_submission(write_submission(tmp_path, policy), trusted=True)
    detail = failed_item(report, EPISODE)
    assert "robot 1 at step 5: act() raised ValueError('lost my map')" in detail
    assert "test/000/" in detail  # the episode it happened in
    # Isolated, it fails the same way; and it does so every time.
    isolation = report.item(ISOLATION)
    assert isolation is not None and not isolation.ok
    assert "robot 1 at step 5" in isolation.detail
    determinism = report.item(DETERMINISM)
    assert determinism is not None and determinism.ok


def test_policy_that_returns_an_invalid_action_names_robot_and_step(tmp_path: Path) -> None:
    policy = STAY.replace(
        "        return Action.stay()",
        "        return Action(move=12) if (self.robot, obs.step) == (2, 3) else Action.stay()",
    )
    report = check_submission(write_submission(tmp_path, policy), trusted=True)
    detail = failed_item(report, EPISODE)
    assert "robot 2 at step 3: move 12 is not in 0..8" in detail


@pytest.mark.slow
def test_policy_that_hangs_is_stopped_and_named(tmp_path: Path) -> None:
    policy = "import time\n" + STAY.replace(
        "        return Action.stay()",
        "        if self.robot == 0 and obs.step == 2:\n"
        "            time.sleep(30)\n"
        "        return Action.stay()",
    )
    report = check_submission(write_submission(tmp_path, policy), decision_timeout=0.3)
    detail = failed_item(report, EPISODE)
    assert "robot 0 at step 2: no answer" in detail  # the isolated runner's words on the limit


NONDETERMINISTIC = """\
import os
import random

from benchmark.api.policy import Action

_random = random.Random(int.from_bytes(os.urandom(8), "little"))


class Policy:
    def act(self, obs):
        return Action(move=_random.randrange(9))


def make_policy(ctx):
    return Policy()
"""


@pytest.mark.slow
def test_policy_seeded_from_the_os_fails_determinism(tmp_path: Path) -> None:
    report = check_submission(write_submission(tmp_path, NONDETERMINISTIC))
    determinism = report.item(DETERMINISM)
    assert determinism is not None and not determinism.ok
    detail = " ".join(determinism.detail.split())
    assert "two runs with the same seeds gave trajectories" in detail
    assert re.search(r"first difference: robot \d at step \d+", detail), detail
    assert "ctx.rng" in detail
    # Its isolated run differs too, and the check says why: not because of isolation.
    isolation = report.item(ISOLATION)
    assert isolation is not None and not isolation.ok
    assert "not deterministic even in one process" in isolation.detail
    episode = report.item(EPISODE)
    assert episode is not None and episode.ok  # every action it plays is valid


@pytest.mark.parametrize("trusted", [True, pytest.param(False, marks=pytest.mark.slow)])
def test_policy_sharing_module_state_between_robots_fails_isolation(
    tmp_path: Path, trusted: bool
) -> None:
    # Sandboxed, the team in one process plays in a sandbox of its own.
    report = check_submission(write_submission(tmp_path, SHARED_STATE), trusted=trusted)
    detail = failed_item(report, ISOLATION)
    assert "in-process and isolated runs gave trajectories" in detail
    assert "first difference: robot 1 at step 1" in detail
    assert "shared between robots" in detail
    determinism = report.item(DETERMINISM)
    assert determinism is not None and determinism.ok  # deterministic in one process


def test_the_check_does_not_depend_on_the_working_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    write_submission(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert check_submission(Path("probe"), trusted=True).ok


# ------------------------------------------------------------------------------ where the code runs

LEAVES_A_MARK = (
    """\
import builtins

builtins._mre_probe_ran_here = True  # visible to any code of the process that imported this
"""
    + STAY
)


@pytest.mark.slow
@pytest.mark.parametrize(
    "mode", [{}, {"untrusted": True}, {"trusted": True}], ids=["sandboxed", "untrusted", "trusted"]
)
def test_no_mode_runs_submission_code_in_this_process(tmp_path: Path, mode: dict) -> None:
    import builtins

    folder = write_submission(tmp_path, LEAVES_A_MARK)
    try:
        report = check_submission(folder, **mode)
        assert report.ok, report.failures
        assert [item.name for item in report.items] == list(ITEMS)
        assert not hasattr(builtins, "_mre_probe_ran_here")  # trusted: it ran in a child process
    finally:
        vars(builtins).pop("_mre_probe_ran_here", None)


def test_trusted_and_untrusted_exclude_each_other(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="exclude each other"):
        check_submission(write_submission(tmp_path), trusted=True, untrusted=True)


# ------------------------------------------------------------------------------ untrusted mode


@pytest.mark.slow
def test_untrusted_mode_reports_an_import_error_from_the_sandbox(tmp_path: Path) -> None:
    folder = write_submission(tmp_path, "import not_a_module_anyone_has\n" + STAY)
    report = check_submission(folder, untrusted=True)
    detail = failed_item(report, ENTRY_POINT)
    assert f"{folder / MANIFEST_NAME}: field 'entry_point'" in detail
    assert "in the sandbox" in detail and "not_a_module_anyone_has" in detail
    assert [item.name for item in report.items] == [MANIFEST, FILES, ENTRY_POINT]


@pytest.mark.slow
def test_untrusted_mode_fails_a_bad_action_and_nondeterminism(tmp_path: Path) -> None:
    bad = STAY.replace(
        "        return Action.stay()",
        "        return Action(move=12) if (self.robot, obs.step) == (2, 3) else Action.stay()",
    )
    detail = failed_item(check_submission(write_submission(tmp_path, bad), untrusted=True), EPISODE)
    assert "robot 2 at step 3: move 12 is not in 0..8" in detail
    (tmp_path / "probe").rename(tmp_path / "bad")
    report = check_submission(write_submission(tmp_path, NONDETERMINISTIC), untrusted=True)
    determinism = report.item(DETERMINISM)
    assert determinism is not None and not determinism.ok
    assert "two runs with the same seeds gave trajectories" in determinism.detail


# ------------------------------------------------------------------------------ the command

cli = typer.Typer()
cli.command(name="check")(check_command)


@cli.command()
def _other() -> None:  # a second command, so "check" stays a subcommand as in mre-bench
    pass


@pytest.mark.slow
def test_check_command_prints_each_item_and_sets_the_exit_code(tmp_path: Path) -> None:
    runner = CliRunner()
    light = next(p for p in BASELINES if p.name == "nearest_frontier")  # no torch to start
    good = runner.invoke(cli, ["check", str(light)])
    assert good.exit_code == 0, good.output
    assert good.output.count("✓") == len(ITEMS)
    assert all(name in good.output for name in ITEMS)

    bad_policy = STAY.replace("Action.stay()", "Action(move=-1)")
    bad = runner.invoke(cli, ["check", str(write_submission(tmp_path, bad_policy))])
    assert bad.exit_code == 1
    assert "✗" in bad.output and "first failure: episode" in " ".join(bad.output.split())

    not_a_folder = runner.invoke(cli, ["check", str(tmp_path / "probe" / "policy.py")])
    assert not_a_folder.exit_code == 2
    assert "not a folder" in not_a_folder.output

    unknown = runner.invoke(cli, ["check", str(light), "--dataset", "usar-v9"])
    assert unknown.exit_code == 2 and "usar-v9" in unknown.output
