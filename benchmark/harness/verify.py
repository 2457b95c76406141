"""``mre-bench verify``: check a run record and replay its episodes from its provenance.

A record verifies when its files parse with every line's checksum intact, it holds exactly the
episodes its options select, in canonical order, the submission's code still has the recorded
digest, the dataset still has the recorded manifest digest, and the replayed episodes give the
same lines, byte for byte.

A sample (the default: 20 episodes) is drawn from a seed its author cannot predict: the sha256 of
the record's ``episodes.jsonl`` together with a fresh 128-bit nonce, which the command prints so
that ``--nonce HEX`` repeats exactly that sample. A forger who rewrites and reseals lines cannot
know which to leave alone, and a changed record draws another sample even under the same nonce.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from benchmark import PACKAGE_ROOT
from benchmark.api.protocol import PROTOCOL_VERSION
from benchmark.dataset import Dataset, load_dataset
from benchmark.harness.executors import play_all
from benchmark.harness.records import (
    EPISODES_FILE,
    PROVENANCE_FILE,
    EpisodeLine,
    Provenance,
    RecordError,
    code_digest,
    read_episodes,
    read_provenance,
)
from benchmark.harness.run_plan import line_key, select_keys
from benchmark.harness.submission import read_manifest
from benchmark.sim.schedule import EpisodeKey


@dataclasses.dataclass
class Verdict:
    folder: Path
    checked: int = 0
    """Episodes replayed."""
    problems: list[str] = dataclasses.field(default_factory=list)
    nonce: bytes | None = None
    """The nonce the sample was drawn with; None when every episode was replayed."""
    replayed: list[tuple[str, int, str, str, int]] = dataclasses.field(default_factory=list)
    """The record keys of the replayed episodes, in canonical order."""

    @property
    def ok(self) -> bool:
        return not self.problems


def run_folders(path: Path) -> list[Path]:
    """A run folder itself, or every run folder under a submission's ``runs/``."""
    if (path / PROVENANCE_FILE).is_file():
        return [path]
    found = sorted(p.parent for p in path.glob(f"runs/*/{PROVENANCE_FILE}"))
    if not found:
        raise RecordError(f"{path}: no {PROVENANCE_FILE} here nor under {path / 'runs'}")
    return found


def resolve_submission(provenance: Provenance, override: Path | None) -> Path:
    if override is not None:
        return override
    folder = Path(provenance.submission.folder)
    return folder if folder.is_absolute() else PACKAGE_ROOT / folder


def differences(recorded: EpisodeLine, replayed: EpisodeLine) -> list[str]:
    """Which parts of two lines of the same episode differ, by field name."""
    out = []
    if recorded.error != replayed.error:
        out.append(f"error: recorded {recorded.error!r}, replayed {replayed.error!r}")
    if recorded.trajectory_sha256 != replayed.trajectory_sha256:
        out.append("trajectory differs")
    a, b = dataclasses.asdict(recorded.metrics), dataclasses.asdict(replayed.metrics)
    for name in a:
        if a[name] != b[name] and name != "coverage_curve":
            out.append(f"metrics.{name}: recorded {a[name]!r}, replayed {b[name]!r}")
    if not out and recorded.to_line() != replayed.to_line():
        out.append("line bytes differ")
    return out


@dataclasses.dataclass
class RecordCheck:
    """A run record read and checked without replaying anything."""

    folder: Path
    provenance: Provenance
    lines: list[EpisodeLine]
    dataset: Dataset
    keys: list[EpisodeKey]
    problems: list[str]


def inspect_record(folder: Path) -> RecordCheck:
    """Parse a run record and check it against its dataset: every line's checksum (raises,
    naming the line), the dataset's digest and files, and completeness (exactly the episodes the
    options select, in canonical order). Problems are collected, not raised."""
    provenance = read_provenance(folder)
    lines, _ = read_episodes(folder)  # a torn or edited line raises, naming its number
    problems: list[str] = []
    if provenance.protocol_version != PROTOCOL_VERSION:
        problems.append(
            f"{folder / PROVENANCE_FILE}: protocol {provenance.protocol_version}, this benchmark "
            f"runs {PROTOCOL_VERSION}"
        )
    ds = load_dataset(provenance.options.dataset)
    if ds.manifest_sha256() != provenance.dataset.manifest_sha256:
        problems.append(f"{ds.root}: dataset manifest differs from the recorded digest")
    ds.verify_files()
    keys = select_keys(ds, provenance.options)
    expected = [line_key(ds, k) for k in keys]
    got = [line.key for line in lines]
    if got != expected:
        missing = [k for k in expected if k not in set(got)]
        extra = [k for k in got if k not in set(expected)]
        where = folder / EPISODES_FILE
        if missing:
            problems.append(
                f"{where}: {len(missing)} of {len(expected)} episodes missing "
                f"(first: {missing[0]}); resume the run to complete it"
            )
        if extra:
            problems.append(f"{where}: {len(extra)} episodes not in the run's options")
        if not missing and not extra:
            problems.append(f"{where}: episodes out of canonical order")
    if provenance.episodes != len(expected):
        problems.append(
            f"{folder / PROVENANCE_FILE}: field 'episodes' is {provenance.episodes}, the options "
            f"select {len(expected)}"
        )
    return RecordCheck(folder, provenance, lines, ds, keys, problems)


def verify_run(
    folder: Path,
    sample: int | None = 20,
    nonce: bytes | None = None,
    isolated: bool | None = None,
    submission: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    workers: int = 1,
) -> Verdict:
    """Verify one run folder; ``sample=None`` replays every episode, on ``workers`` processes.

    The sample is drawn by :func:`sample_episodes` from the record and ``nonce`` (a fresh one
    from :func:`fresh_nonce` when None; the verdict holds it). ``isolated`` overrides the
    recorded option (the leaderboard and the pull-request check replay isolated).
    """
    verdict = Verdict(folder)
    record = inspect_record(folder)
    provenance, ds, keys = record.provenance, record.dataset, record.keys
    sub_folder = resolve_submission(provenance, submission)
    manifest = read_manifest(sub_folder)
    if manifest != provenance.submission.manifest:
        verdict.problems.append(f"{sub_folder}: submission.toml differs from the recorded manifest")
    digest = code_digest(sub_folder)
    if digest != provenance.submission.code_sha256:
        verdict.problems.append(
            f"{sub_folder}: code digest {digest} differs from the recorded "
            f"{provenance.submission.code_sha256} (code or weights changed since the run)"
        )
    verdict.problems.extend(record.problems)
    if verdict.problems:
        return verdict  # replaying a record that is already wrong would only repeat it

    by_key = {line.key: line for line in record.lines}
    if sample is not None and sample < len(keys):
        verdict.nonce = fresh_nonce() if nonce is None else nonce
        chosen = sample_episodes(folder, keys, sample, verdict.nonce)
    else:
        chosen = keys
    options = provenance.options
    if isolated is not None:
        options = options.model_copy(update={"isolated": isolated})
    player_args = (str(sub_folder), manifest.entry_point, ds.id, options.model_dump_json())
    # Played as a run plays them (one sandbox per robot and worker, reused episode after
    # episode), each line compared as it comes, in whatever order the workers finish.
    results = play_all("local", player_args, chosen, workers, ds, None)
    found: dict[int, str] = {}
    for done, (index, (text, *_)) in enumerate(results, start=1):
        recorded = by_key[line_key(ds, chosen[index])]
        if text != recorded.to_line():
            diff = "; ".join(differences(recorded, EpisodeLine.model_validate_json(text)))
            found[index] = f"episode {json.dumps(recorded.key)}: {diff}"
        verdict.checked += 1
        if progress is not None:
            progress(done, len(chosen))
    verdict.problems.extend(found[i] for i in sorted(found))  # in canonical order
    verdict.replayed = [line_key(ds, k) for k in chosen]
    return verdict


NONCE_BYTES = 16
"""A fresh nonce is 128 bits: no author can guess it before the run."""


def fresh_nonce() -> bytes:
    """A nonce no one can predict; print it (hex) so the sample can be drawn again."""
    return os.urandom(NONCE_BYTES)


def sample_seed(folder: Path, nonce: bytes) -> int:
    """sha256 of (sha256 of the record's episodes file, nonce), as an integer seed."""
    record = hashlib.sha256((folder / EPISODES_FILE).read_bytes()).digest()
    return int.from_bytes(hashlib.sha256(record + nonce).digest(), "big")


def sample_episodes(
    folder: Path, keys: list[EpisodeKey], sample: int, nonce: bytes
) -> list[EpisodeKey]:
    """``sample`` of the record's episodes, in canonical order, drawn from
    :func:`sample_seed`: the same record and nonce give the same episodes."""
    if sample >= len(keys):
        return list(keys)
    rng = np.random.default_rng(sample_seed(folder, nonce))
    picked = rng.choice(len(keys), size=sample, replace=False)
    return [keys[i] for i in sorted(picked.tolist())]
