"""The run folder's bookkeeping: the provenance of a run and of each session that added to it,
and resuming a folder (checking what it holds, dropping a torn tail) so a run may come in pieces."""

from __future__ import annotations

import os
import platform
import subprocess
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from benchmark import PACKAGE_ROOT
from benchmark.api.protocol import PROTOCOL_VERSION
from benchmark.dataset import Dataset
from benchmark.harness.records import (
    EPISODES_FILE,
    TIMINGS_FILE,
    DatasetInfo,
    Machine,
    Provenance,
    RecordError,
    RunOptions,
    Session,
    SubmissionInfo,
    code_digest,
    read_episodes,
    read_provenance,
    write_provenance,
)
from benchmark.harness.run_plan import RunError, line_key
from benchmark.harness.submission import Submission
from benchmark.sim.schedule import EpisodeKey

# ------------------------------------------------------------------------------ provenance


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", *args], cwd=PACKAGE_ROOT, capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def _libraries() -> dict[str, str]:
    found = {}
    for name in ("mre-bench", "numpy", "numba", "pydantic", "typer", "ray", "torch"):
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return found


def new_session(executor: str, workers: int) -> Session:
    status = _git("status", "--porcelain")
    return Session(
        started=now(),
        git_commit=_git("rev-parse", "HEAD"),
        git_dirty=None if status is None else bool(status),
        machine=Machine(
            platform=platform.platform(),
            processor=platform.processor() or platform.machine(),
            cpus=os.cpu_count() or 1,
            python=platform.python_version(),
        ),
        libraries=_libraries(),
        executor=executor,
        workers=workers,
    )


def make_provenance(sub: Submission, folder_arg: str, ds: Dataset, options: RunOptions,
                    n_episodes: int, session: Session) -> Provenance:  # fmt: skip
    return Provenance(
        package_version=metadata.version("mre-bench"),
        protocol_version=PROTOCOL_VERSION,
        submission=SubmissionInfo(
            name=sub.manifest.name,
            version=sub.manifest.version,
            folder=folder_arg,
            manifest=sub.manifest,
            code_sha256=code_digest(sub.root),
        ),
        dataset=DatasetInfo(
            id=ds.id, version=ds.manifest.version, manifest_sha256=ds.manifest_sha256()
        ),
        options=options,
        episodes=n_episodes,
        sessions=[session],
    )


def portable_path(folder: Path) -> str:
    """A folder inside the repository as a path relative to its root (the same on every
    clone); any other folder as an absolute path."""
    resolved = folder.resolve()
    try:
        return resolved.relative_to(PACKAGE_ROOT).as_posix()
    except ValueError:
        return resolved.as_posix()


def identity_differences(old: Provenance, new: Provenance) -> list[str]:
    a, b = old.identity(), new.identity()
    return [f"{k}: recorded {a[k]!r}, now {b[k]!r}" for k in a if a[k] != b[k]]


def close_session(out: Path, provenance: Provenance, interrupted: bool, ran: int) -> None:
    """Write the provenance again with its last session marked finished."""
    final = provenance.sessions[-1].model_copy(
        update={"finished": now(), "interrupted": interrupted, "episodes_run": ran}
    )
    sessions = [*provenance.sessions[:-1], final]
    write_provenance(out, provenance.model_copy(update={"sessions": sessions}))


# ------------------------------------------------------------------------------ resuming


def open_record(
    out: Path, ds: Dataset, keys: list[EpisodeKey], provenance: Provenance, session: Session
) -> tuple[Provenance, set[tuple], int]:
    """Start ``out`` afresh or resume the run it holds, and write its provenance.

    Returns the provenance (a resumed one gains ``session``), the line keys already recorded,
    and how many of them failed."""
    done_keys: set[tuple] = set()
    if (out / "provenance.json").exists():
        old = read_provenance(out)
        differences = identity_differences(old, provenance)
        if differences:
            raise RunError(
                f"{out} holds a run with other options or code; use another --out, or delete "
                "the folder to start over. Differences:\n  " + "\n  ".join(differences)
            )
        recorded, valid_bytes = read_episodes(out, allow_torn_tail=True)
        wanted = {line_key(ds, k) for k in keys}
        for old_line in recorded:
            if old_line.key not in wanted:
                raise RecordError(
                    f"{out / EPISODES_FILE}: episode {old_line.key} is not in this run"
                )
        expected = [line_key(ds, k) for k in keys[: len(recorded)]]
        if [old_line.key for old_line in recorded] != expected:
            raise RecordError(f"{out / EPISODES_FILE}: episodes are out of the canonical order")
        _truncate(out / EPISODES_FILE, valid_bytes)
        _keep_lines(out / TIMINGS_FILE, len(recorded))
        done_keys = {old_line.key for old_line in recorded}
        failed = sum(old_line.error is not None for old_line in recorded)
        provenance = old.model_copy(update={"sessions": [*old.sessions, session]})
    else:
        out.mkdir(parents=True, exist_ok=True)
        failed = 0
    write_provenance(out, provenance)
    return provenance, done_keys, failed


def sync(*files: Any) -> None:
    for f in files:
        f.flush()
        os.fsync(f.fileno())


def _keep_lines(path: Path, n: int) -> None:
    """Keep the first ``n`` lines of a side file (timings of episodes that were redone go)."""
    if not path.exists():
        return
    lines = path.read_bytes().splitlines(keepends=True)
    kept = [line for line in lines[:n] if line.endswith(b"\n")]
    if len(kept) != len(lines):
        path.write_bytes(b"".join(kept))


def _truncate(path: Path, size: int) -> None:
    if path.exists() and path.stat().st_size != size:
        with path.open("r+b") as f:
            f.truncate(size)
            os.fsync(f.fileno())
