"""Run records: one JSON line per episode, and a provenance file saying what produced them.

A run folder holds ``provenance.json`` (the submission, its code digest, dataset, options,
versions, machine, and one session per start or resume), ``episodes.jsonl`` (one line per
episode, in the protocol's canonical order, each carrying its own checksum) and
``timings.jsonl`` (wall time per episode, and CPU time in process). Times live apart so that
the episodes file of a run is byte-identical however, wherever and in how many pieces it was
produced.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    StrictInt,
    ValidationError,
    model_serializer,
)

from benchmark.harness.submission import SubmissionManifest
from benchmark.harness.submission import (
    code_digest as code_digest,  # re-exported for record readers
)
from benchmark.sim.metrics import EpisodeMetrics
from benchmark.validation import format_errors

RECORD_VERSION = 1
EPISODES_FILE = "episodes.jsonl"
PROVENANCE_FILE = "provenance.json"
TIMINGS_FILE = "timings.jsonl"


class RecordError(Exception):
    """A run record that is malformed, tampered with, or does not match what is asked."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class CompactTrajectory(_Strict):
    """:meth:`benchmark.sim.trajectory.Trajectory.to_compact`."""

    steps: int
    n_robots: int
    n_explorable: int
    data: str
    """The trajectory's arrays, raw bytes in a fixed order, zlib-compressed, base64."""


_EMPTY_CHECKSUM = '"checksum":""}'


class EpisodeLine(_Strict):
    """One episode of a run."""

    split: Literal["train", "validation", "test"]
    map: int
    condition: str
    start: str
    replicate: int
    error: str | None
    """Why the episode failed (a policy broke the interface, hung or crashed), or null."""
    metrics: EpisodeMetrics
    trajectory: CompactTrajectory
    trajectory_sha256: str
    checksum: str = ""
    """sha256 of this line's JSON with this field empty: a hand edit or a torn write shows."""

    @property
    def key(self) -> tuple[str, int, str, str, int]:
        return (self.split, self.map, self.condition, self.start, self.replicate)

    def _unsealed_json(self) -> str:
        unsealed = self.model_copy(update={"checksum": ""}) if self.checksum else self
        return unsealed.model_dump_json()

    def compute_checksum(self) -> str:
        return hashlib.sha256(self._unsealed_json().encode()).hexdigest()

    def to_line(self) -> str:
        """The line as written: its JSON with the checksum filled in, and a newline."""
        text = self._unsealed_json()
        assert text.endswith(_EMPTY_CHECKSUM)  # checksum is the last field
        digest = hashlib.sha256(text.encode()).hexdigest()
        return f'{text[: -len(_EMPTY_CHECKSUM)]}"checksum":"{digest}"}}\n'


class RunOptions(_Strict):
    """What was asked of a run; a resume must ask exactly the same."""

    dataset: str
    split: Literal["train", "validation", "test"]
    conditions: list[str]
    starts: list[str]
    replicates: list[int]
    maps: list[int]
    limit: int | None = Field(default=None, ge=1)
    """Only the first ``limit`` episodes of the selection, in canonical order."""
    isolated: bool = False
    """Each policy in its own process that sees only observations."""
    decision_timeout: float = Field(default=10.0, gt=0, allow_inf_nan=False)
    """Seconds one act() may take before the episode is stopped as failed."""
    memory_mb: int | None = Field(default=4096, gt=0)
    """Memory limit of each policy process, MiB (isolated runs only; None: no limit)."""
    setup_timeout: float = Field(default=120.0, gt=0, allow_inf_nan=False)
    """Seconds a sandbox may take to start and a robot's policy to be built (isolated runs)."""
    training_run: StrictInt | None = Field(default=None, ge=0)
    """Which of the submission's training runs played, by the seed it trained with (its
    manifest's ``training_runs``); None: its default weights."""

    @model_serializer(mode="wrap")
    def _leave_out_default_run(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        # A run of the default weights writes its options exactly as before the field existed.
        data = handler(self)
        if self.training_run is None:
            data.pop("training_run", None)
        return data


class Machine(_Strict):
    platform: str
    processor: str
    cpus: int
    python: str
    cpu_numerics: dict[str, str] = {}
    """The PyTorch CPU code path in force (``benchmark.numerics``); empty in older records."""
    cpu: str = ""
    """The CPU's name, family and model (``benchmark.numerics.cpu_model``): a learned policy's
    numerics depend on it besides the pinned path; empty in older records."""

    @model_serializer(mode="wrap")
    def _leave_out_unrecorded(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        # An older record, which had neither field, writes back byte for byte.
        data = handler(self)
        for name in ("cpu_numerics", "cpu"):
            if not data.get(name):
                data.pop(name, None)
        return data


class Session(_Strict):
    """One start (or resume) of the run."""

    started: str
    finished: str | None = None
    interrupted: bool = False
    git_commit: str | None
    git_dirty: bool | None
    machine: Machine
    libraries: dict[str, str]
    executor: str
    workers: int
    episodes_run: int = 0


class SubmissionInfo(_Strict):
    name: str
    version: str
    folder: str
    """The submission folder, relative to the repository root when inside it."""
    manifest: SubmissionManifest
    code_sha256: str
    """Digest of every file of the submission folder (code and weights), run records excluded."""


class DatasetInfo(_Strict):
    id: str
    version: int | str
    manifest_sha256: str


class Provenance(_Strict):
    record_version: int = RECORD_VERSION
    package_version: str
    protocol_version: str
    submission: SubmissionInfo
    dataset: DatasetInfo
    options: RunOptions
    episodes: int
    """How many episodes the options select: a complete record has exactly this many lines."""
    sessions: list[Session]

    def identity(self) -> dict[str, object]:
        """What must match for a resume: everything but the sessions and the folder as typed."""
        return {
            "record_version": self.record_version,
            "package_version": self.package_version,
            "protocol_version": self.protocol_version,
            "submission.name": self.submission.name,
            "submission.version": self.submission.version,
            "submission.manifest": self.submission.manifest.model_dump(),
            "submission.code_sha256": self.submission.code_sha256,
            "dataset": self.dataset.model_dump(),
            **{f"options.{k}": v for k, v in self.options.model_dump().items()},
            # Named even when None (left out of the dump), so a resume asks for the same run.
            "options.training_run": self.options.training_run,
        }


def read_provenance(folder: Path) -> Provenance:
    path = folder / PROVENANCE_FILE
    try:
        return Provenance.model_validate_json(path.read_bytes())
    except FileNotFoundError:
        raise RecordError(f"{path}: missing; not a run folder") from None
    except ValidationError as exc:
        raise RecordError(format_errors(path, exc)) from None


def write_provenance(folder: Path, provenance: Provenance) -> None:
    """Atomically: a crash leaves the old file or the new one, never half of one."""
    path = folder / PROVENANCE_FILE
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(provenance.model_dump_json(indent=2) + "\n", encoding="utf-8")
    with tmp.open("rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def parse_line(text: str, where: str) -> EpisodeLine:
    try:
        line = EpisodeLine.model_validate_json(text)
    except ValidationError as exc:
        raise RecordError(format_errors(where, exc)) from None
    if line.checksum != line.compute_checksum():
        raise RecordError(f"{where}: field 'checksum' does not match the line (edited by hand?)")
    return line


def read_episodes(folder: Path, allow_torn_tail: bool = False) -> tuple[list[EpisodeLine], int]:
    """Every line of ``episodes.jsonl``, checked; returns them and the byte length they span.

    A last line without its newline is a write cut short (kill -9, power loss): with
    ``allow_torn_tail`` it is dropped (the caller truncates it and redoes the episode), else it
    is an error. Any other bad line is an error naming its line number.
    """
    path = folder / EPISODES_FILE
    if not path.exists():
        return [], 0
    data = path.read_bytes()
    lines: list[EpisodeLine] = []
    seen: dict[tuple, int] = {}
    offset = 0
    for number, raw in enumerate(data.splitlines(keepends=True), start=1):
        where = f"{path}: line {number}"
        if not raw.endswith(b"\n"):
            if allow_torn_tail:
                break
            raise RecordError(f"{where}: cut short (no newline); the run was interrupted")
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise RecordError(f"{where}: not UTF-8") from None
        line = parse_line(text, where)
        if line.key in seen:
            first = seen[line.key]
            raise RecordError(f"{where}: episode {line.key} already recorded on line {first}")
        seen[line.key] = number
        lines.append(line)
        offset += len(raw)
    return lines, offset
