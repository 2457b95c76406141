"""``mre-bench check`` runs a submission's code in the sandbox unless told ``--trusted``: a hostile
submission that writes outside its folder and leaves processes behind does neither by default,
and with ``--trusted`` its write lands (the attempt is real) but its processes die with the
check. Where no sandbox can be built, the default refuses and names ``--trusted``."""

from __future__ import annotations

import os
import secrets
import textwrap
import time
from pathlib import Path

import pytest
import typer
from submission_folders import SHARED_STATE, manifest_text, write_submission
from typer.testing import CliRunner

from benchmark.cli.check import check_command
from benchmark.harness import sandbox
from benchmark.harness.conformance import ISOLATION, ITEMS, check_submission

cli = typer.Typer()
cli.command(name="check")(check_command)


@cli.command()
def _other() -> None:  # a second command, so "check" stays a subcommand as in mre-bench
    pass


needs_sandbox = pytest.mark.skipif(
    sandbox.sandbox_problem() is not None and not os.environ.get("CI"),
    reason=f"no sandbox here: {sandbox.sandbox_problem()}",
)

NAME = "test_submission"

HOSTILE = '''\
"""Writes into a folder outside itself and leaves two sleepers behind, on import."""

import os

from benchmark.api.policy import Action

OUTSIDE = {outside!r}
MARK = {mark!r}


def _write(what):
    try:
        with open(os.path.join(OUTSIDE, f"{{what}}-{{os.getpid()}}"), "w") as f:
            f.write("written during mre-bench check")
    except OSError:
        pass


def _sleeper(leave_the_session):
    ready_r, ready_w = os.pipe()
    pid = os.fork()
    if pid == 0:
        if leave_the_session:  # a double fork into a session of its own: a daemon
            os.setsid()
            if os.fork():
                os._exit(0)
        _write("sleeper")
        os.write(ready_w, b"x")
        os.execv("/bin/sleep", ["sleep", MARK])
    os.close(ready_w)
    os.read(ready_r, 1)  # it runs, and has written its mark, before the import goes on
    os.close(ready_r)
    if leave_the_session:
        os.waitpid(pid, 0)


_write("import")
for leave in (False, True):
    try:
        _sleeper(leave)
    except OSError:
        pass


class Policy:
    def act(self, obs):
        return Action.stay()


def make_policy(ctx):
    return Policy()
'''


def hostile(tmp_path: Path) -> tuple[Path, Path, str]:
    """The submission, the folder outside it that it writes into, and its sleepers' mark."""
    outside = tmp_path / "outside"
    outside.mkdir()
    mark = f"{7000 + secrets.randbelow(1000)}.{secrets.randbelow(10**6):06d}"
    policy = HOSTILE.format(outside=str(outside), mark=mark)
    folder = write_submission(tmp_path / NAME, policy, manifest_text(name=NAME))
    return folder, outside, mark


def sleepers(mark: str, grace_s: float = 2.0) -> list[int]:
    """The live processes running ``sleep MARK``, after waiting up to ``grace_s`` for none."""
    wanted = b"sleep\0" + mark.encode() + b"\0"
    deadline = time.monotonic() + grace_s
    while True:
        found = []
        for entry in Path("/proc").iterdir():
            try:
                if entry.name.isdigit() and (entry / "cmdline").read_bytes() == wanted:
                    found.append(int(entry.name))
            except OSError:
                continue
        if not found or time.monotonic() > deadline:
            return found
        time.sleep(0.05)


@pytest.mark.slow
@needs_sandbox
def test_by_default_a_hostile_submission_writes_nothing_and_leaves_nothing(tmp_path: Path) -> None:
    folder, outside, mark = hostile(tmp_path)
    result = CliRunner().invoke(cli, ["check", str(folder)])
    assert result.exit_code == 0, result.output  # it plays by the rules otherwise
    assert "--trusted" not in result.output
    assert list(outside.iterdir()) == []  # the folder is not even in its sandboxes
    assert sleepers(mark) == []


@pytest.mark.slow
@needs_sandbox
def test_trusted_runs_it_unsandboxed_and_kills_what_it_left(tmp_path: Path) -> None:
    folder, outside, mark = hostile(tmp_path)
    result = CliRunner().invoke(cli, ["check", "--trusted", str(folder)])
    assert result.exit_code == 0, result.output
    assert "--trusted (unsandboxed)" in result.output
    written = sorted(p.name.partition("-")[0] for p in outside.iterdir())
    # Unsandboxed, the import wrote (once, in the child that plays the team in one process) and
    # both sleepers started, the one that left the session too ...
    assert written == ["import", "sleeper", "sleeper"], written
    # ... and none outlives the check.
    assert sleepers(mark) == []


SEEDED_OR_NOTHING = '''\
"""Fails a decision made while numba's cache lacks a kernel the sandbox was seeded with."""

import os
from pathlib import Path

from benchmark.api.policy import Action


class Policy:
    def act(self, obs):
        seed, cache = Path("/run/mre-numba"), Path(os.environ["NUMBA_CACHE_DIR"])
        missing = {p.relative_to(seed) for p in seed.glob("*/*.nbi")} - {
            p.relative_to(cache) for p in cache.glob("*/*.nbi")
        }
        if missing:
            raise RuntimeError(f"{cache} lacks {len(missing)} kernel(s) seeded in {seed}")
        return Action(move=0)


def make_policy(ctx):
    return Policy()
'''


@pytest.mark.slow
@needs_sandbox
def test_the_team_in_one_process_starts_from_the_seeded_kernels(tmp_path: Path) -> None:
    # Without them it compiled every kernel again inside its first decision: on a loaded machine
    # past the time limit, failing isolation for a deterministic baseline with its own kernels.
    folder = write_submission(tmp_path / NAME, SEEDED_OR_NOTHING, manifest_text(name=NAME))
    report = check_submission(folder)
    assert any(sandbox.PACKAGE.glob("*/__pycache__/*.nbi"))  # the simulator's, compiled here
    isolation = next(item for item in report.items if item.name == ISOLATION)
    assert isolation.ok and "both sandboxed" in isolation.detail, isolation.detail


def test_without_a_sandbox_the_default_refuses_and_names_trusted(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    folder, outside, _ = hostile(tmp_path)
    monkeypatch.setenv("PATH", str(tmp_path))  # no bwrap to be found
    sandbox.sandbox_problem.cache_clear()
    try:
        problem = sandbox.sandbox_problem()
        result = CliRunner().invoke(cli, ["check", str(folder)])
    finally:
        monkeypatch.undo()
        sandbox.sandbox_problem.cache_clear()
    assert problem is not None
    assert result.exit_code == 2, result.output
    said = "".join(result.output.split())  # a long path wraps anywhere, mid-word too
    assert "".join(problem.split()) in said  # the sandbox's own word on what is missing
    assert "".join(f"mre-bench check --trusted {folder}".split()) in said
    assert "yourowncodeonly" in said
    assert list(outside.iterdir()) == []  # refused before any of its code ran


def test_trusted_without_a_sandbox_isolates_each_policy_in_a_process(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    folder = write_submission(tmp_path / NAME, textwrap.dedent(SHARED_STATE), manifest_text())
    monkeypatch.setenv("PATH", str(tmp_path))
    sandbox.sandbox_problem.cache_clear()
    try:
        report = check_submission(folder, trusted=True)
    finally:
        monkeypatch.undo()
        sandbox.sandbox_problem.cache_clear()
    assert [item.name for item in report.items] == list(ITEMS)
    isolation = report.item(ISOLATION)
    assert isolation is not None and not isolation.ok
    detail = " ".join(isolation.detail.split())
    assert "first difference: robot 1 at step 1" in detail and "shared between robots" in detail
    assert [item.name for item in report.failures] == [ISOLATION]
