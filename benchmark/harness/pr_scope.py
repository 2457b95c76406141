"""What a pull request changes, and whether the pull-request check may pass it at all.

A contribution is one folder, ``submissions/<name>/``: its code and the run records ``mre-bench
run`` made of it. A pull request that changes a submission folder and anything else (a file at
the top level, ``submissions/README.md``, another method's folder or records, ``leaderboard/``,
``benchmark/``, ``baselines/``) is refused, each such path named: nothing outside the folder may
ride along with a contribution the check passes.

A pull request that changes no submission folder is not a submission (a maintainer's change to
the package, the baselines or the site): the check has nothing to say about it, the workflow does
not run on it (it triggers on ``submissions/**``), and people review it.
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from benchmark import PACKAGE_ROOT
from benchmark.harness.submission import MANIFEST_NAME

SUBMISSIONS = "submissions"
BASELINES = "baselines"

_WHY = {
    "leaderboard": "the site is built by maintainers from verified records",
    "baselines": "a bundled baseline is changed by maintainers and reviewed by people",
    "benchmark": "the package is changed by maintainers and reviewed by people",
    "submissions": "a file of submissions/ itself, not of the submission's folder",
}


class PRCheckError(Exception):
    """The check itself could not run (no git, an unknown base ref)."""


@dataclass
class Scope:
    """The submission folder a pull request changes, and what it may not change."""

    folder: Path | None = None
    """``submissions/<name>``, relative to the repository; None if no submission changed."""
    refused: list[str] = field(default_factory=list)
    """One line per refused path: the path, then why."""


def changed_files(base: str, repo: Path = PACKAGE_ROOT) -> list[str]:
    """Paths (relative, POSIX) changed between the merge base of ``base`` and ``HEAD``."""
    try:
        done = subprocess.run(
            ["git", "-C", str(repo), "diff", "--name-only", "--no-renames", "-z", f"{base}...HEAD"],
            capture_output=True,
            check=False,
        )
    except FileNotFoundError:
        raise PRCheckError("git is not installed") from None
    if done.returncode != 0:
        message = done.stderr.decode(errors="replace").strip()
        raise PRCheckError(f"git diff {base}...HEAD in {repo} failed: {message}")
    return [p for p in done.stdout.decode().split("\0") if p]


def submission_folder(path: str) -> Path | None:
    """``submissions/<name>`` if the path lies inside one, else None."""
    parts = PurePosixPath(path).parts
    if len(parts) >= 3 and parts[0] == SUBMISSIONS:
        return Path(parts[0], parts[1])
    return None


def pull_request_scope(changed: list[str]) -> Scope:
    """The one submission folder the changed paths lie in, and every path refused: those
    outside it, or every path of each folder when several submission folders change."""
    by_folder: dict[Path, list[str]] = {}
    outside = []
    for path in changed:
        folder = submission_folder(path)
        if folder is None:
            outside.append(path)
        else:
            by_folder.setdefault(folder, []).append(path)
    if not by_folder:
        return Scope()  # not a submission: nothing for this check to pass or refuse
    scope = Scope(folder=min(by_folder) if len(by_folder) == 1 else None)
    for path in outside:
        top = PurePosixPath(path).parts[0] if "/" in path else ""
        why = _WHY.get(top, "outside the submission's folder")
        scope.refused.append(f"{path}: {why}")
    if len(by_folder) > 1:
        names = ", ".join(f"{f.as_posix()}/" for f in sorted(by_folder))
        for folder in sorted(by_folder):
            scope.refused.extend(
                f"{path}: one pull request contributes one method, this one changes {names}"
                for path in by_folder[folder]
            )
    return scope


def code_folder(folder: Path, repo: Path = PACKAGE_ROOT) -> Path:
    """Where the code of ``submissions/<name>`` lives, relative to ``repo``: the folder itself,
    or ``baselines/<name>`` for a bundled baseline's run records (its folder holds no manifest).
    """
    baseline = Path(BASELINES, folder.name)
    if (
        not (repo / folder / MANIFEST_NAME).is_file()
        and (repo / baseline / MANIFEST_NAME).is_file()
    ):
        return baseline
    return folder


def baseline_name_taken(folder: Path, repo: Path = PACKAGE_ROOT) -> str | None:
    """The problem, if ``submissions/<name>`` has a manifest of its own although ``<name>`` is
    a bundled baseline's: records under it would claim the baseline's name."""
    baseline = Path(BASELINES, folder.name)
    if (repo / folder / MANIFEST_NAME).is_file() and (repo / baseline / MANIFEST_NAME).is_file():
        return (
            f"{folder / MANIFEST_NAME}: the name {folder.name!r} is the bundled baseline "
            f"{baseline.as_posix()}/'s; a contributed method takes a name of its own"
        )
    return None
