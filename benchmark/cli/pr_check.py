"""``mre-bench pr-check``: the one check to run before opening a pull request, and the one the
pull-request workflow runs (``.github/workflows/submissions.yml``, its job ``check``).

It judges what the pull request will hold, ``BASE...HEAD``, and refuses to run while the working
tree differs from ``HEAD`` (listing what to commit or remove). Then, for the one submission
folder the pull request changes: lint and format (ruff) and the type check (mypy) of the
folder, which run none of its code; the conformance check with every policy sandboxed; and
every run record replayed once in the sandbox, on every core, by the replay ``mre-bench
verify`` runs (:mod:`benchmark.harness.pr_check`). Progress shows on a terminal as bars, and
off one (a CI log) as a line per record every few seconds. The verdict, last, is plain text:
``PASS``, ``FAIL`` with every problem, or ``NOT CHECKED`` with what to commit.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path
from typing import Annotated

import typer

from benchmark import PACKAGE_ROOT
from benchmark.cli.console import err, stdout

CONFIG = PACKAGE_ROOT / "pyproject.toml"
TOOLS = (
    ("lint", ("ruff", "check"), ("--no-cache", "--config", str(CONFIG))),
    ("format", ("ruff", "format", "--check"), ("--no-cache", "--config", str(CONFIG))),
    ("types", ("mypy",), ("--config-file", str(CONFIG), "--cache-dir",
                          str(PACKAGE_ROOT / ".mypy_cache"))),
)  # fmt: skip
"""What runs over the folder before any of its code does, as main's CI runs it on the merge:
each tool, its arguments as shown, and the checker's own configuration (the pull request's may
not change it) and caches (never written into the checked tree)."""


def pr_check_command(
    base: Annotated[
        str, typer.Option(help="The branch the pull request merges into.")
    ] = "origin/main",
    repo: Annotated[
        Path | None,
        typer.Option(help="The repository checked (default: the one you are in, as for git)."),
    ] = None,
    dataset: Annotated[
        str | None, typer.Option(help="Dataset of the conformance check (default: as check's).")
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(min=1, help="Processes replaying the records (default: one per core)."),
    ] = None,
) -> None:
    """Check a pull request before opening it, exactly as its workflow will: the working tree
    must be the last commit; then the folder's lint, format and types, the conformance check
    and a full replay of every run record, each policy sandboxed."""
    from benchmark.cli.progress import episode_progress
    from benchmark.dataset import DatasetError
    from benchmark.harness.pr_check import check_pull_request, summary
    from benchmark.harness.pr_scope import PRCheckError
    from benchmark.harness.sandbox import SandboxUnavailable

    n = workers or os.cpu_count() or 1
    try:
        where = repo if repo is not None else _this_repository()
        with episode_progress(err) as progress:
            verdict = check_pull_request(
                base, where, dataset, log=lambda m: err.print(m, highlight=False),
                progress=progress, workers=n, before=folder_checks,
            )  # fmt: skip
    except (PRCheckError, DatasetError, SandboxUnavailable) as exc:
        err.print(f"error: {exc}", highlight=False)
        raise typer.Exit(2) from None
    stdout.print(summary(verdict), highlight=False, soft_wrap=True)
    if verdict.uncommitted:
        raise typer.Exit(2)
    if not verdict.ok:
        raise typer.Exit(1)


def _this_repository() -> Path:
    """The git repository holding the current directory (its top), as git finds it."""
    from benchmark.harness.pr_scope import PRCheckError

    done = subprocess.run(["git", "rev-parse", "--show-toplevel"], capture_output=True,
                          text=True, check=False)  # fmt: skip
    if done.returncode != 0:
        raise PRCheckError(
            f"not inside a git repository ({done.stderr.strip()}): run it in your clone, or "
            "name the clone with --repo"
        )
    return Path(done.stdout.strip())


def folder_checks(repo: Path, folder: Path) -> list[tuple[bool, str]]:
    """What is checked of the folder before its code runs: :func:`folder_tools`, then
    :func:`record_protocols`."""
    return folder_tools(repo, folder) + record_protocols(repo / folder)


def record_protocols(folder: Path) -> list[tuple[bool, str]]:
    """(passed, detail) per run record under ``folder/runs``: whether ``mre-bench score`` would
    take it as a full-protocol record made under the protocol's limits (read from its
    provenance; a record that cannot be read is the replay's to report)."""
    from benchmark.harness.records import PROVENANCE_FILE, RecordError
    from benchmark.harness.verify import inspect_record
    from benchmark.scoring.trust import is_full_protocol, limit_problems

    found: list[tuple[bool, str]] = []
    for run in sorted(p.parent for p in folder.glob(f"runs/*/{PROVENANCE_FILE}")):
        try:
            check = inspect_record(run)
        except (RecordError, OSError, ValueError):
            continue
        problems = limit_problems(check)  # as `score` judges it
        if not is_full_protocol(check):
            problems.append(
                f"{run / PROVENANCE_FILE}: not the full protocol (a subset of conditions, starts, "
                "replicates, maps or a --limit); run it again without them"
            )
        rel = f"run record {run.relative_to(folder.parent.parent)}"
        if problems:
            found.extend((False, f"{rel}: {p} (`mre-bench score` refuses it)") for p in problems)
        else:
            found.append((True, f"{rel}: the full protocol, under the protocol's limits"))
    return found


def folder_tools(repo: Path, folder: Path) -> list[tuple[bool, str]]:
    """(passed, detail) of each of :data:`TOOLS` over ``folder`` (relative to ``repo``), run
    from ``repo``. Reads the code, never runs it."""
    found = []
    for name, (tool, *args), config in TOOLS:
        if importlib.util.find_spec(tool) is None:
            found.append((False, f"{name}: {tool} is not installed (pip install -e '.[contrib]')"))
            continue
        command = [sys.executable, "-m", tool, *args, *config, folder.as_posix()]
        done = subprocess.run(command, cwd=repo, capture_output=True, text=True, check=False)
        shown = f"`{' '.join((tool, *args, folder.as_posix()))}`"
        if done.returncode == 0:
            found.append((True, f"{name}: {shown} passes"))
        else:
            said = (done.stdout + done.stderr).strip().splitlines()[-20:]
            found.append((False, "\n".join([f"{name}: {shown} fails:", *said])))
    return found
