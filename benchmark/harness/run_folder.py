"""The run folder's bookkeeping: the provenance of a run and of each session that added to it,
and resuming a folder (checking what it holds, dropping a torn tail) so a run may come in pieces."""

from __future__ import annotations

import contextlib
import fcntl
import os
import platform
import subprocess
from collections.abc import Iterator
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
from benchmark.numerics import cpu_environment, cpu_model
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
            cpu_numerics=cpu_environment(),
            cpu=cpu_model(),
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
    """Start ``out`` afresh or resume the run it holds.

    Returns the provenance to write once there is something to play (a resumed one gains
    ``session``), the line keys already recorded, and how many of them failed. A folder holding
    episodes but no provenance is refused, never appended to."""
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
    elif (out / EPISODES_FILE).exists():
        raise RecordError(
            f"{out / EPISODES_FILE}: a record without its provenance.json, so nothing says what "
            "made it; refused rather than appended to: move it away or use another --out"
        )
    else:
        failed = 0
    return provenance, done_keys, failed


OUTPUT_LOG = "policy-output.log"
"""What isolated policies printed, per episode and robot (capped), for debugging."""

LOCK_FILE = ".run.lock"


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold the run folder for one run: a second run into it is refused while the first lives.

    An advisory ``flock``: the kernel releases it when the process dies, however it dies."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        handle = (out / LOCK_FILE).open("a")
    except OSError as exc:
        raise RunError(f"--out {out}: cannot write there ({exc.strerror or exc})") from None
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        raise RunError(f"{out}: another run is writing into this folder; wait for it") from None
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            (out / LOCK_FILE).unlink()
        handle.close()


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
