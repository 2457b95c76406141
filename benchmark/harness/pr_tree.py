"""Whether the working tree is what a pull request would contain, so that the pull-request check
run on a contributor's machine judges exactly what the workflow will judge.

The check reads the submission's files from the disk but takes the list of what changed from
git (``base...HEAD``, :mod:`benchmark.harness.pr_scope`). Both agree only when the working tree
is ``HEAD``: nothing modified, staged or deleted and not committed, no file git does not know
of, and no file of the submission's folder that git ignores yet the check would read (a file
the code digest covers, a record's file): the pull request would lack it, and the workflow's
verdict would differ. :func:`tree_differences` lists each such path with what to do; the
check refuses to run while there is any. In the workflow's clean checkout there is none.
"""

from __future__ import annotations

from pathlib import Path

from benchmark.harness.pr_scope import git, is_cache, submission_folder
from benchmark.harness.submission import RECORDS_FOLDER, SubmissionError, digest_files

_STATUS = {
    "M": "modified",
    "T": "changed type",
    "A": "added",
    "D": "deleted",
    "R": "renamed",
    "C": "copied",
    "U": "unmerged",
    "?": "not tracked",
}


def uncommitted(repo: Path) -> list[tuple[str, str]]:
    """(path, what git says of it) for every path where the working tree or the index differs
    from ``HEAD``, files git does not track included (ignored ones left out)."""
    out = git(repo, "status", "--porcelain=v1", "-z", "--untracked-files=all", "--no-renames")
    entries = out.decode(errors="surrogateescape").split("\0")[:-1]
    found = []
    for entry in entries:
        code, path = entry[:2], entry[3:]
        letter = next((c for c in code if c != " "), "?")
        found.append((path, _STATUS.get(letter, "changed")))
    return found


def ignored_but_read(repo: Path, folder: Path) -> list[str]:
    """Paths of ``folder`` (relative to ``repo``) that git ignores although the check reads
    them: a file the code digest covers, or a file of a run record. Caches are ignored rightly
    (the check neither digests nor mounts them)."""
    out = git(repo, "ls-files", "-z", "--others", "--ignored", "--exclude-standard", "--",
               folder.as_posix())  # fmt: skip
    ignored = set(out.decode(errors="surrogateescape").split("\0")[:-1])
    if not ignored:
        return []
    try:
        covered = {(folder / rel).as_posix() for rel in digest_files(repo / folder)}
    except SubmissionError:
        covered = set()  # a symlink: the check itself names it
    records = f"{folder.as_posix()}/{RECORDS_FOLDER}/"
    return sorted(p for p in ignored if not is_cache(p) and (p in covered or p.startswith(records)))


def tree_differences(repo: Path, folder: Path | None = None) -> list[str]:
    """One line per path that makes the working tree differ from the commit a pull request
    would hold (``HEAD``), each with what to do; empty when they are the same. ``folder``: the
    submission folder the pull request changes (``submissions/<name>``), if known; it and every
    submission folder with uncommitted files are searched for ignored files the check reads."""
    lines = []
    changed = uncommitted(repo)
    for path, what in changed:
        inside = submission_folder(path)
        if inside is not None:
            todo = "commit it (or delete it)" if what != "deleted" else "commit the deletion"
        else:
            todo = (
                "outside the submission folder: remove it (`mre-bench` writes its scratch "
                "files under out/, which git ignores), or commit it if it belongs to a "
                "maintainer's change"
            )
        lines.append(f"{path}: {what}; {todo}")
    folders = {f for p, _ in changed if (f := submission_folder(p)) is not None}
    for where in sorted(folders | ({folder} if folder is not None else set())):
        lines.extend(
            f"{path}: ignored by git, so the pull request would lack it, yet the check reads "
            "it; rename it or stop ignoring it (.gitignore), then commit it"
            for path in ignored_but_read(repo, where)
        )
    return lines


def refusal(lines: list[str]) -> str:
    """The error that stops the check while the working tree differs from ``HEAD``."""
    shown = "\n".join(f"  {line}" for line in lines)
    return (
        f"the working tree differs from the last commit (HEAD) in {len(lines)} path(s), so "
        "this check would not judge what the pull request holds:\n"
        f"{shown}\n"
        "commit what belongs to the method's folder and remove the rest, then run the check "
        "again (`git status` lists the same)"
    )
