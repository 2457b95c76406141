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
        Path, typer.Option(help="The repository checked (default: this checkout).")
    ] = PACKAGE_ROOT,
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
        with episode_progress(err) as progress:
            verdict = check_pull_request(
                base, repo, dataset, log=lambda m: err.print(m, highlight=False),
                progress=progress, workers=n, before=folder_tools,
            )  # fmt: skip
    except (PRCheckError, DatasetError, SandboxUnavailable) as exc:
        err.print(f"error: {exc}", highlight=False)
        raise typer.Exit(2) from None
    stdout.print(summary(verdict), highlight=False, soft_wrap=True)
    if verdict.uncommitted:
        raise typer.Exit(2)
    if not verdict.ok:
        raise typer.Exit(1)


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
