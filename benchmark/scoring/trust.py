"""What ``score`` checks of a record before it trusts it, beyond ``verify.inspect_record``.

A record's files are written by whoever made the run, so nothing in them is taken on its word:
the submission folder the provenance names must still have the recorded code digest and
manifest; the record's folder, the code folder and the manifest must agree on the method's
name; a bundled baseline's name belongs to the folder under ``baselines/`` alone; the record's
limits (:data:`PROTOCOL_LIMITS`) must be the protocol's; and every episode's metrics must be
those its recorded trajectory gives. Replaying episodes (``verify``) is what checks the
trajectories themselves; these checks need no submission code to run.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from benchmark import PACKAGE_ROOT
from benchmark.api.protocol import Rules
from benchmark.harness.records import EPISODES_FILE, PROVENANCE_FILE, EpisodeLine
from benchmark.harness.run_plan import default_options
from benchmark.harness.submission import MANIFEST_NAME, SubmissionError, code_digest, read_manifest
from benchmark.harness.verify import RecordCheck, resolve_submission
from benchmark.sim.metrics import episode_metrics
from benchmark.sim.trajectory import Trajectory

BASELINES = PACKAGE_ROOT / "baselines"
"""Bundled methods: a record named after one of these folders must be made from it."""
RUNS = "runs"
PROTOCOL_LIMITS = ("decision_timeout", "memory_mb", "setup_timeout")
"""The options of a record that bound its policies (``RunOptions``): a record made under other
values is not the protocol's, even when it replays identically. A tighter limit can fail every
episode of a method (``--memory-mb 1`` fails each at step 1, and replays so), a looser one gives
it more than others had. Compared whether the run was isolated or not: a replay in the sandbox
(the pull-request check, the leaderboard's) applies the record's own limits."""


def missing_provenance(folder: Path) -> str | None:
    """Why a run folder holding episodes cannot be scored for want of its provenance, or None."""
    path = folder / PROVENANCE_FILE
    if path.is_file():
        return None
    return f"{path}: missing beside {EPISODES_FILE}; a record without its provenance is not scored"


class Digests:
    """Code digests of submission folders, each computed once per ``score`` call."""

    def __init__(self) -> None:
        self._known: dict[Path, str | SubmissionError] = {}

    def of(self, folder: Path) -> str:
        """The folder's current code digest; raises SubmissionError (a symlink, no folder)."""
        key = folder.resolve()
        if key not in self._known:
            try:
                self._known[key] = code_digest(key)
            except SubmissionError as exc:
                self._known[key] = exc
            except OSError as exc:
                self._known[key] = SubmissionError(f"{folder}: unreadable: {exc}")
        found = self._known[key]
        if isinstance(found, SubmissionError):
            raise found
        return found


def record_problems(check: RecordCheck, digests: Digests) -> list[str]:
    """Every reason not to trust a parsed record, each naming the file and what is wrong."""
    return [
        *_name_problems(check),
        *_code_problems(check, digests),
        *limit_problems(check),
        *metric_problems(check),
    ]


def limit_problems(check: RecordCheck) -> list[str]:
    """One reason per limit of :data:`PROTOCOL_LIMITS` whose recorded value is not the
    protocol's (``default_options``): the file, the field, its value and the protocol's."""
    recorded = check.provenance.options
    protocol = default_options(check.dataset, recorded.split)
    where = check.folder / PROVENANCE_FILE
    return [
        f"{where}: field 'options.{name}' is {getattr(recorded, name)!r}, the protocol's is "
        f"{getattr(protocol, name)!r}: a record made under other limits is not scored"
        for name in PROTOCOL_LIMITS
        if getattr(recorded, name) != getattr(protocol, name)
    ]


def is_full_protocol(check: RecordCheck) -> bool:
    """Whether a record asked its split's full protocol: every condition, start, replicate and
    map, no ``--limit``. Isolation, the limits (:func:`limit_problems` reports those, each
    named) and the training run (each run plays the full protocol) are not compared."""
    recorded = check.provenance.options
    full = default_options(check.dataset, recorded.split)
    same = {name: getattr(full, name) for name in (*PROTOCOL_LIMITS, "training_run")}
    return recorded.model_copy(update={"isolated": False, **same}) == full


def _name_problems(check: RecordCheck) -> list[str]:
    sub = check.provenance.submission
    where = check.folder / PROVENANCE_FILE
    problems = []
    if sub.manifest.name != sub.name or sub.manifest.version != sub.version:
        problems.append(
            f"{where}: field 'submission.name'/'version' ({sub.name} {sub.version}) differs "
            f"from 'submission.manifest' ({sub.manifest.name} {sub.manifest.version})"
        )
    run_folder = check.folder.resolve()
    if run_folder.parent.name == RUNS and run_folder.parents[1].name != sub.name:
        problems.append(
            f"{check.folder}: lies in submission folder {run_folder.parents[1].name!r}, but "
            f"{where} field 'submission.name' is {sub.name!r}"
        )
    code = resolve_submission(check.provenance, None).resolve()
    if code.name != sub.name:
        problems.append(
            f"{where}: field 'submission.folder' names folder {code.name!r}, its manifest the "
            f"method {sub.name!r}"
        )
    return problems


def _code_problems(check: RecordCheck, digests: Digests) -> list[str]:
    sub = check.provenance.submission
    where = check.folder / PROVENANCE_FILE
    code = resolve_submission(check.provenance, None)
    problems = []
    baseline = BASELINES / sub.name
    if baseline.is_dir() and code.resolve() != baseline.resolve():
        problems.append(
            f"{where}: claims the bundled baseline {sub.name!r}, but field 'submission.folder' "
            f"is {sub.folder!r}, not baselines/{sub.name}"
        )
    try:
        digest = digests.of(code)
        manifest = read_manifest(code)
    except SubmissionError as exc:
        return [*problems, f"{where}: field 'submission.folder' ({sub.folder!r}): {exc}"]
    if digest != sub.code_sha256:
        problems.append(
            f"{code}: code digest {digest} differs from {where} field 'submission.code_sha256' "
            f"({sub.code_sha256}): code, weights or data changed since the run"
        )
    if manifest != sub.manifest:
        problems.append(f"{code / MANIFEST_NAME}: differs from {where} field 'submission.manifest'")
    return problems


def metric_problems(check: RecordCheck) -> list[str]:
    """One reason if any episode's metrics, or its trajectory digest, are not those its
    recorded trajectory gives under the dataset's rules: how many, and the first."""
    bad = []
    for number, line in enumerate(check.lines, start=1):
        wrong = _disagreement(line, check.dataset.rules)
        if wrong:
            bad.append(f"line {number}, episode {json.dumps(line.key)}: {wrong}")
    if not bad:
        return []
    return [
        f"{check.folder / EPISODES_FILE}: {len(bad)} of {len(check.lines)} episodes disagree "
        f"with their recorded trajectories (first: {bad[0]})"
    ]


def _disagreement(line: EpisodeLine, rules: Rules) -> str:
    """What of the line is not what its trajectory gives ("" when all of it is)."""
    try:
        traj = Trajectory.from_compact(line.trajectory.model_dump())
        recomputed = episode_metrics(traj, rules)
    except ValueError as exc:  # TrajectoryFormatError included
        return f"field 'trajectory' does not decode: {exc}"
    if traj.digest() != line.trajectory_sha256:
        return "field 'trajectory_sha256' is not the digest of field 'trajectory'"
    if line.metrics == recomputed:
        return ""
    wrong = []
    for field in dataclasses.fields(recomputed):
        stored, truth = getattr(line.metrics, field.name), getattr(recomputed, field.name)
        if stored != truth:
            wrong.append(
                f"metrics.{field.name}: recorded {_short(stored)}, recomputed {_short(truth)}"
            )
    return "; ".join(wrong)


def _short(value: object) -> str:
    if isinstance(value, tuple) and len(value) > 4:
        return f"({len(value)} values starting {', '.join(map(repr, value[:3]))}, ...)"
    return repr(value)
