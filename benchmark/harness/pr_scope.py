"""What a pull request changes, and whether the pull-request check may pass it at all.

A contribution is one folder, ``submissions/<name>/``: its code and the run records ``mre-bench
run`` made of it. A pull request that changes a submission folder and anything else (a file at
the top level, ``submissions/README.md``, another method's folder or records, ``leaderboard/``,
``benchmark/``, ``baselines/``) is refused, each such path named: nothing outside the folder may
ride along with a contribution the check passes. Inside the one folder, these are refused too,
each path with why (the changes come from ``git diff --name-status``, so deletions are seen):

- **a bundled baseline's records**: any change under ``submissions/<name>/`` where ``<name>`` is
  a bundled baseline (``baselines/<name>/submission.toml``, in the checker's tree or the pull
  request's); maintainers re-make those records, and a pull request could otherwise replace the
  reference's with a worse one;
- **removing a method**: deleting its manifest ``submissions/<name>/submission.toml`` (so
  deleting the whole folder too); withdrawing a method is a maintainer's change;
- **removing a record or part of one**: deleting any file under ``submissions/<name>/runs/``. A
  record is re-made in place (``mre-bench run --out`` the same folder rewrites its files), never
  removed by a pull request: the check cannot tell a method's author from anyone else, and a
  missing record drops the method from that track;
- **compiled caches**: adding or changing a file under ``__pycache__/`` or one named ``*.pyc``,
  ``*.pyo`` or numba's ``*.nbi`` / ``*.nbc``. They are outside the code digest, yet the code
  loads them, so they could change what the method does with the digest unchanged.

Deleting other files of a method whose manifest stays (old code, old weights, a README) is
allowed: what is left must still pass the conformance check, and every record left must replay
identically with it.

A pull request that changes no submission folder is not a submission (a maintainer's change to
the package, the baselines or the site): the check has nothing to say about it, the workflow does
not run on it (it triggers on ``submissions/**``), and people review it.
"""

from __future__ import annotations

import subprocess
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from benchmark import PACKAGE_ROOT
from benchmark.harness.submission import MANIFEST_NAME, RECORDS_FOLDER

SUBMISSIONS = "submissions"
BASELINES = "baselines"
CACHE_FOLDER = "__pycache__"
CACHE_SUFFIXES = (".pyc", ".pyo", ".nbi", ".nbc")
"""Python's bytecode and numba's cache index and data."""

_WHY = {
    "leaderboard": "the site is built by maintainers from verified records",
    "baselines": "a bundled baseline is changed by maintainers and reviewed by people",
    "benchmark": "the package is changed by maintainers and reviewed by people",
    "submissions": "a file of submissions/ itself, not of the submission's folder",
}


class PRCheckError(Exception):
    """The check itself could not run (no git, an unknown base ref)."""


@dataclass(frozen=True)
class Change:
    """One path a pull request changes."""

    path: str
    """Relative to the repository, POSIX."""
    status: str = "M"
    """git's letter: ``A`` added, ``M`` modified, ``D`` deleted, ``T`` type changed."""

    @property
    def deleted(self) -> bool:
        return self.status == "D"


@dataclass
class Scope:
    """The submission folder a pull request changes, and what it may not change."""

    folder: Path | None = None
    """``submissions/<name>``, relative to the repository; None if no submission changed."""
    refused: list[str] = field(default_factory=list)
    """One line per refused path: the path, then why."""


def git(repo: Path, *args: str, shown: str | None = None) -> bytes:
    """What ``git -C repo ARGS`` prints; a :class:`PRCheckError` naming ``shown`` (default: the
    first two arguments) and git's message when it fails or git is missing."""
    try:
        done = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, check=False)
    except FileNotFoundError:
        raise PRCheckError("git is not installed") from None
    if done.returncode != 0:
        message = done.stderr.decode(errors="replace").strip()
        raise PRCheckError(f"git {shown or ' '.join(args[:2])} in {repo} failed: {message}")
    return done.stdout


def changes(base: str, repo: Path = PACKAGE_ROOT) -> list[Change]:
    """Every path changed between the merge base of ``base`` and ``HEAD``, with its status (a
    rename is a deletion and an addition)."""
    out = git(repo, "diff", "--name-status", "--no-renames", "-z", f"{base}...HEAD",
              shown=f"diff {base}...HEAD")  # fmt: skip
    # -z --name-status: a status letter, then its path, each ended by NUL.
    fields = out.decode().split("\0")[:-1]
    return [Change(path, status[0]) for status, path in zip(fields[::2], fields[1::2], strict=True)]


def changed_files(base: str, repo: Path = PACKAGE_ROOT) -> list[str]:
    """Paths (relative, POSIX) changed between the merge base of ``base`` and ``HEAD``, the
    deleted ones included."""
    return [c.path for c in changes(base, repo)]


def bundled_baselines(*repos: Path) -> set[str]:
    """Names of the bundled baselines (``baselines/<name>/submission.toml``) of any of
    ``repos``."""
    return {p.parent.name for repo in repos for p in (repo / BASELINES).glob(f"*/{MANIFEST_NAME}")}


def submission_folder(path: str) -> Path | None:
    """``submissions/<name>`` if the path lies inside one, else None."""
    parts = PurePosixPath(path).parts
    if len(parts) >= 3 and parts[0] == SUBMISSIONS:
        return Path(parts[0], parts[1])
    return None


def is_cache(path: str) -> bool:
    """A compiled cache: inside ``__pycache__/``, or bytecode or a numba cache file."""
    pure = PurePosixPath(path)
    return CACHE_FOLDER in pure.parts or pure.suffix.lower() in CACHE_SUFFIXES


def _refusal(change: Change, folder: Path, baselines: Collection[str]) -> str | None:
    """Why a path inside ``folder`` may not change like this whatever else changes, or None."""
    path, name = change.path, folder.name
    inside = PurePosixPath(path).parts[2:]
    if name in baselines:
        return (
            f"{path}: {folder.as_posix()}/ holds the records of the bundled baseline "
            f"{BASELINES}/{name}/; bundled baselines' records are re-made by maintainers (a "
            "contributed method takes a name of its own)"
        )
    if change.deleted and inside == (MANIFEST_NAME,):
        return (
            f"{path}: deleting the manifest removes the method {folder.as_posix()}/; "
            "withdrawing a method is a maintainer's change"
        )
    if change.deleted and len(inside) >= 3 and inside[0] == RECORDS_FOLDER:
        record = folder / RECORDS_FOLDER / inside[1]
        return (
            f"{path}: deletes a file of the run record {record.as_posix()}/; a record is re-made "
            "in place (`mre-bench run --out` the same folder), removing one is a maintainer's "
            "change"
        )
    if not change.deleted and is_cache(path):
        return (
            f"{path}: a compiled cache (__pycache__/, *.pyc, numba's *.nbi/*.nbc) is outside the "
            "code digest yet loaded by the code, so it could change what the method does "
            "unseen; do not commit caches"
        )
    return None


def pull_request_scope(
    changed: Sequence[str | Change], baselines: Collection[str] | None = None
) -> Scope:
    """The one submission folder the changed paths lie in, and every path refused: those
    outside it, those its rules refuse (a bundled baseline's records, a deleted manifest or
    record file, a cache), or every path of each folder when several submission folders change.

    A plain path counts as modified. ``baselines``: the bundled baselines' names (default: this
    package's, :func:`bundled_baselines`).
    """
    if baselines is None:
        baselines = bundled_baselines(PACKAGE_ROOT)
    by_folder: dict[Path, list[Change]] = {}
    outside = []
    for item in changed:
        change = Change(item) if isinstance(item, str) else item
        folder = submission_folder(change.path)
        if folder is None:
            outside.append(change.path)
        else:
            by_folder.setdefault(folder, []).append(change)
    if not by_folder:
        return Scope()  # not a submission: nothing for this check to pass or refuse
    scope = Scope(folder=min(by_folder) if len(by_folder) == 1 else None)
    for path in outside:
        top = PurePosixPath(path).parts[0] if "/" in path else ""
        why = _WHY.get(top, "outside the submission's folder")
        scope.refused.append(f"{path}: {why}")
    names = ", ".join(f"{f.as_posix()}/" for f in sorted(by_folder))
    for folder in sorted(by_folder):
        for change in by_folder[folder]:
            refusal = _refusal(change, folder, baselines)
            if refusal is None and len(by_folder) > 1:
                refusal = (
                    f"{change.path}: one pull request contributes one method, this one changes "
                    f"{names}"
                )
            if refusal is not None:
                scope.refused.append(refusal)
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
