"""A training run's checkpoint folder, the same for every method's trainer: written whole into
a new folder that then replaces the old one, so a kill at any moment leaves one whole
checkpoint, and read back with its metadata checked against the run resuming it; the logs cut
back to it on resume; and the run's record of the machines it ran on (``machine.json``)."""

from __future__ import annotations

import json
import platform
import shutil
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

CHECKPOINT = "checkpoint"
META = "meta.json"


def keep_rows_through(path: Path, last: int) -> None:
    """Drop the rows of a CSV log whose first column (an episode or iteration number) is above
    ``last``, and a partly written last line: a run resumed from its checkpoint plays those
    again. The header stays; a missing log is left missing."""
    if not path.exists():
        return
    lines = path.read_text().splitlines(keepends=True)
    kept = lines[:1] + [
        line for line in lines[1:] if line.endswith("\n") and int(line.split(",")[0]) <= last
    ]
    if kept != lines:
        path.write_text("".join(kept))


def fresh_folder(out: Path) -> Path:
    """An empty folder to write the next checkpoint into."""
    tmp = out / f"{CHECKPOINT}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    return tmp


def commit(out: Path, tmp: Path, meta: dict[str, Any]) -> None:
    """Write ``meta`` last, then put ``tmp`` in the checkpoint's place."""
    (tmp / META).write_text(json.dumps(meta, indent=1) + "\n")
    final, old = out / CHECKPOINT, out / f"{CHECKPOINT}.old"
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        final.rename(old)
    tmp.rename(final)
    shutil.rmtree(old, ignore_errors=True)


def read(out: Path, seed: int, same_config: Callable[[Any], bool],
         error: type[Exception]) -> tuple[Path, dict[str, Any]]:  # fmt: skip
    """The checkpoint folder to resume from and its metadata, refusing (``error``, naming the
    file and field) a missing one, another seed or a configuration ``same_config`` rejects."""
    folder = out / CHECKPOINT
    if not folder.exists() and (out / f"{CHECKPOINT}.old").exists():
        folder = out / f"{CHECKPOINT}.old"  # killed between the two renames
    meta_path = folder / META
    if not meta_path.is_file():
        raise error(f"{out}: no checkpoint to resume from")
    try:
        meta = json.loads(meta_path.read_text())
        found_seed, config = meta["seed"], meta["config"]
    except (json.JSONDecodeError, KeyError, TypeError, RecursionError) as exc:
        raise error(f"{meta_path}: not a checkpoint's metadata ({exc})") from None
    if found_seed != seed:
        raise error(f"{meta_path}: field 'seed' is {found_seed}, not {seed}")
    if not same_config(config):
        raise error(f"{meta_path}: field 'config' differs from this configuration")
    return folder, meta


MACHINE = "machine.json"


def record_machine(out: Path, episode: int, threads: int) -> None:
    """Add this start (or resume, from ``episode``) to the run's ``machine.json``: where it ran,
    on which CPU code path, since a run's bits depend on them (``benchmark.numerics``)."""
    import torch  # only the trainers, which have it loaded, write this

    from benchmark.numerics import cpu_environment, cpu_model

    path = out / MACHINE
    sessions = json.loads(path.read_text()) if path.is_file() else []
    sessions.append({
        "started": datetime.now(UTC).isoformat(timespec="seconds"),
        "from_episode": episode,
        "cpu": cpu_model(),
        "cpu_numerics": cpu_environment(),
        "torch": torch.__version__,
        "threads": threads,
        "platform": platform.platform(),
    })  # fmt: skip
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(sessions, indent=1) + "\n")
    tmp.replace(path)
