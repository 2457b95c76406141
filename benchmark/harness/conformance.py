"""``mre-bench check``: the public conformance check of a submission folder.

The same function runs in the pull-request workflow (:mod:`benchmark.harness.pr_check`) and on a
contributor's or a reviewer's machine. It checks, in order:

1. ``manifest``: ``submission.toml`` parses, every field is valid, and its ``name`` is the
   folder's name;
2. ``files``: every file the manifest lists is present with its sha256;
3. ``entry point``: the module imports and the factory is callable;
4. ``episode``: a short episode runs with every action and message valid;
5. ``isolation``: the same episode with the whole team in one process (as ``mre-bench run``
   plays it) and with each policy in a process of its own that receives only observations (as
   the replay of its records plays it) gives the identical trajectory;
6. ``determinism``: the same episode twice, and a second episode twice, give identical
   trajectories.

Items 2 to 6 need the ones before them; the check stops at the first failure of items 1 to 3.
Items 4 to 6 are all run, so one report shows every problem of a policy that loads.

Where the code runs. Items 1 and 2 read the manifest and list files, executing nothing: they run
in this process. Items 3 to 6 run the submission's code, never in this process:

- **Sandboxed** (the default). Items 3, 4 and 6 play every episode through
  :class:`~benchmark.harness.isolation.IsolatedRunner`: each robot's policy in a sandbox of its
  own, the simulator here, so their trajectories are this process' own. Item 5's one-process
  half runs in one more sandbox (:func:`benchmark.harness.sandbox.bwrap_command`, with the whole
  package bound read-only): the simulator and every robot's policy in one process, the episode
  handed in as a pickle, its trajectories handed back as JSON, read under a size cap and a time
  limit. Where no sandbox can be built, the check raises
  :class:`~benchmark.harness.sandbox.SandboxUnavailable` once items 1 and 2 are done; it never
  falls back to running the code unsandboxed.
- **Pull request** (``untrusted=True``). The same without item 5's one-process half, whose
  trajectories the code itself could forge: every trajectory the verdict reads is simulated
  here. Item 5 is then the isolated run; the replay of the run records holds the code to them.
- **Trusted** (``trusted=True``, ``mre-bench check --trusted``), for one's own code only. Items 3,
  4 and 6 and item 5's one-process half run unsandboxed, as ``mre-bench run`` runs code, but in
  a child process (``python -c``, in a session of its own) instead of the caller's; item 5's
  isolated half runs in the sandbox, or where none can be built, each policy in a forked,
  unsandboxed process of its own (its detail says so). Nothing a policy started outlives the
  check: on Linux the child makes itself the subreaper of its descendants
  (``PR_SET_CHILD_SUBREAPER``), so a process that double-forks or leaves the session is still
  re-parented to it, and kills every one of them before it reports (on ``SIGTERM`` too); this
  process then kills whatever is left in the child's session, and the child itself. Elsewhere
  than Linux only the child's process group is killed.
"""

from __future__ import annotations

import base64
import contextlib
import dataclasses
import json
import multiprocessing
import os
import pickle
import re
import select
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
import zlib
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from types import FrameType, MappingProxyType
from typing import IO, Any

import numpy as np

from benchmark.api.policy import Observation, PolicyError, RobotContext, describe, printable
from benchmark.dataset import Dataset, load_dataset
from benchmark.harness.isolation import SETUP_TIMEOUT_S, IsolatedRunner
from benchmark.harness.sandbox import (
    PACKAGE,
    Limits,
    bwrap_command,
    closing_fds,
    numba_seed,
    require_sandbox,
    sandbox_problem,
    stage_submission,
)
from benchmark.harness.submission import (
    MANIFEST_NAME,
    SubmissionError,
    SubmissionManifest,
    check_files,
    digest_files,
    load_factory,
    read_manifest,
)
from benchmark.sim.episode import (
    EpisodeResult,
    EpisodeSpec,
    finish,
    make_world,
    play,
    robot_contexts,
    run_episode,
)
from benchmark.sim.schedule import EpisodeKey
from benchmark.sim.trajectory import Trajectory, TrajectoryFormatError
from benchmark.sim.watchdog import DecisionTimer

MANIFEST = "manifest"
FILES = "files"
ENTRY_POINT = "entry point"
EPISODE = "episode"
ISOLATION = "isolation"
DETERMINISM = "determinism"
ITEMS = (MANIFEST, FILES, ENTRY_POINT, EPISODE, ISOLATION, DETERMINISM)
"""The names of the check's items, in the order they run."""

CHECK_STEPS = 30
"""Length of the check's short episodes: enough for moves, goals and exchanges to happen."""


@dataclass(frozen=True)
class CheckItem:
    name: str
    """One of :data:`ITEMS`."""
    ok: bool
    detail: str
    """What was checked and found; on a failure, what is wrong and where (file, field, robot,
    step)."""


@dataclass
class CheckReport:
    folder: Path
    items: list[CheckItem] = field(default_factory=list)
    trusted: bool = False
    """The code ran unsandboxed (``trusted=True``)."""

    @property
    def ok(self) -> bool:
        """Every item ran and passed."""
        return len(self.items) == len(ITEMS) and all(item.ok for item in self.items)

    def item(self, name: str) -> CheckItem | None:
        """The item of that name, or None if the check stopped before it."""
        return next((item for item in self.items if item.name == name), None)

    @property
    def failures(self) -> list[CheckItem]:
        return [item for item in self.items if not item.ok]


def check_submission(
    folder: Path,
    dataset: str | None = None,
    *,
    decision_timeout: float = 10.0,
    trusted: bool = False,
    untrusted: bool = False,
) -> CheckReport:
    """Run the conformance check on a submission folder; see the module docstring.

    By default every item that runs the submission's code runs it in a sandbox; where none can
    be built, raises :class:`~benchmark.harness.sandbox.SandboxUnavailable` after items 1 and 2.
    ``trusted`` runs it unsandboxed in a child process, for one's own code only, and kills what
    it started when the check returns; ``untrusted`` is the pull-request check's mode (no
    trajectory the code could forge). ``decision_timeout`` bounds each decision, so a policy
    that hangs fails the check instead of stalling it. A dataset that cannot be loaded raises
    :class:`benchmark.dataset.DatasetError`: that is not the submission's fault.
    """
    if trusted and untrusted:
        raise ValueError("check_submission: trusted and untrusted exclude each other")
    folder = Path(folder)
    report = CheckReport(folder, trusted=trusted)
    manifest = _read_files(folder, report.items)
    if manifest is None:
        return report
    ds = load_dataset(dataset or _default_dataset(manifest))
    first, second = _episodes(ds)
    if trusted:
        report.items.extend(_trusted(folder, manifest, first, second, decision_timeout))
    else:
        require_sandbox()
        items = _sandboxed(folder, manifest, first, second, decision_timeout, not untrusted)
        report.items.extend(items)
    return report


def _read_files(folder: Path, items: list[CheckItem]) -> SubmissionManifest | None:
    """Items 1 and 2, which execute nothing: the manifest, if both pass."""
    try:
        manifest = read_manifest(folder)
    except SubmissionError as exc:
        items.append(CheckItem(MANIFEST, False, str(exc)))
        return None
    name = folder.resolve().name
    if manifest.name != name:
        items.append(
            CheckItem(
                MANIFEST,
                False,
                f"{folder / MANIFEST_NAME}: field 'name' is {manifest.name!r}, but the folder is "
                f"{name!r}; they must match (mre-bench run records under "
                "submissions/<name>/runs/)",
            )
        )
        return None
    items.append(CheckItem(MANIFEST, True, f"{folder / MANIFEST_NAME}: {_describe(manifest)}"))
    try:
        check_files(folder, manifest)
        digest_files(folder)  # what the sandbox is given of the folder: a symlink is refused
    except SubmissionError as exc:
        items.append(CheckItem(FILES, False, str(exc)))
        return None
    n = len(manifest.files)
    listed = f"{n} listed file(s) present, sha256 matching" if n else "no extra files listed"
    items.append(CheckItem(FILES, True, listed))
    return manifest


def _default_dataset(manifest: SubmissionManifest) -> str:
    """usar-v1, unless the submission has per-track weights and none for it: then its first."""
    tracks = manifest.trained_on
    if isinstance(tracks, dict) and "usar-v1" not in tracks:
        return next(iter(tracks))
    return "usar-v1"


def _describe(manifest: SubmissionManifest) -> str:
    on = manifest.trained_on
    if isinstance(on, dict):
        on = ", ".join(f"{split} for {dataset}" for dataset, split in on.items())
    trained = f", trained on {on}" if manifest.trained else ""
    return f"{manifest.name} {manifest.version}, entry point {manifest.entry_point}{trained}"


def _short(ds: Dataset, key: EpisodeKey) -> EpisodeSpec:
    # Shortened, the episode draws a shorter schedule than the frozen one: no digest to check.
    spec = ds.episode(key)
    rules = dataclasses.replace(spec.rules, t_max=min(CHECK_STEPS, spec.rules.t_max))
    label = f"{spec.label} (first {rules.t_max} steps)"
    return dataclasses.replace(spec, rules=rules, schedule_digest=None, label=label)


def _episodes(ds: Dataset) -> tuple[EpisodeSpec, EpisodeSpec | None]:
    """The first test episode, and one that differs from it in map, condition, start and
    replicate where the dataset has one (else any other episode, else none)."""
    keys = ds.episode_keys("test")
    a = keys[0]
    others = [
        k
        for k in keys[1:]
        if k.map_index != a.map_index
        and k.condition != a.condition
        and k.start != a.start
        and k.replicate != a.replicate
    ] or keys[1:]
    return _short(ds, a), (_short(ds, others[0]) if others else None)


def _episode_item(first: EpisodeSpec, a: EpisodeResult) -> CheckItem:
    if a.error is None:
        steps = a.trajectory.steps
        return CheckItem(EPISODE, True, f"{first.label}: {steps} steps, every action valid")
    return CheckItem(EPISODE, False, f"{first.label}: {a.error}")


_Pair = tuple[EpisodeSpec | None, EpisodeResult | None, EpisodeResult | None]


def _determinism_item(pairs: list[_Pair]) -> CheckItem:
    nondeterministic = []
    for spec, one, two in pairs:
        if spec is not None and one is not None and two is not None:
            problem = _compare(one, two)
            if problem is not None:
                nondeterministic.append(f"{spec.label}: two runs with the same seeds {problem}")
    if nondeterministic:
        return CheckItem(
            DETERMINISM,
            False,
            "; ".join(nondeterministic)
            + ". Draw every random choice from ctx.rng (never the random module, np.random or "
            "the clock) and keep no state from one episode to the next",
        )
    n = sum(spec is not None for spec, _, _ in pairs)
    return CheckItem(
        DETERMINISM, True, f"{n} episode(s), each played twice with identical trajectories"
    )


def _isolation_item(
    first: EpisodeSpec,
    together: EpisodeResult,
    together_again: EpisodeResult,
    isolated: EpisodeResult,
    how: str,
) -> CheckItem:
    """Item 5: ``together`` (twice) is the team in one process, ``isolated`` each policy in a
    process of its own, as ``how`` says."""
    a, iso = together, isolated
    if iso.error is not None and iso.error != a.error:
        return CheckItem(ISOLATION, False, f"{first.label}, isolated: {iso.error}")
    if (problem := _compare(a, iso)) is not None:
        cause = (
            "the policy is not deterministic even in one process (see determinism)"
            if _compare(a, together_again) is not None
            else "the policy depends on state shared between robots in one process (module "
            "globals, class attributes) or on its caller; robots may share only messages"
        )
        return CheckItem(
            ISOLATION, False, f"{first.label}: in-process and isolated runs {problem}: {cause}"
        )
    if iso.error is not None:
        return CheckItem(
            ISOLATION, False, f"{first.label}, isolated: failed as in-process: {iso.error}"
        )
    return CheckItem(
        ISOLATION,
        True,
        f"{first.label}: trajectory {iso.trajectory.digest()[:12]} identical with the team in "
        f"one process and with {how}",
    )


# ------------------------------------------------------------------------------ sandboxed

_AT_START = re.compile(r"robot -?\d+ at step 0: ")
"""How an isolated episode fails before any step: starting the sandbox (robot -1), importing the
module or building a policy (the steps of an episode are numbered from 1)."""

_SANDBOXED = "each policy in a sandbox of its own"


def _sandboxed(
    folder: Path,
    manifest: SubmissionManifest,
    first: EpisodeSpec,
    second: EpisodeSpec | None,
    decision_timeout: float,
    one_process: bool,
) -> list[CheckItem]:
    """Items 3 to 6, every episode played through :class:`IsolatedRunner`, so nothing of the
    submission runs in this process and every trajectory they judge is this process' own; with
    ``one_process``, item 5 compares the first with the team in one process, in a sandbox."""
    module = manifest.entry_point.partition(":")[0].replace(".", "/") + ".py"
    where = f"{folder / MANIFEST_NAME}: field 'entry_point' ({manifest.entry_point!r})"
    if not (folder / module).is_file():
        return [CheckItem(ENTRY_POINT, False, f"{where}: no file {module} in {folder}")]
    with IsolatedRunner(folder, manifest.entry_point, decision_timeout) as runner:
        a = runner.run(first)
        if a.error is not None and _AT_START.match(a.error):
            return [CheckItem(ENTRY_POINT, False, f"{where}: in the sandbox, {a.error}")]
        a_again = runner.run(first)
        b = b_again = None
        if second is not None:
            b, b_again = runner.run(second), runner.run(second)
    entry = CheckItem(
        ENTRY_POINT,
        True,
        f"{manifest.entry_point} imports in the sandbox and builds every robot's policy",
    )
    if one_process:
        isolation = _one_process_isolation(folder, manifest, first, a, decision_timeout)
    elif a.error is None:
        isolation = CheckItem(
            ISOLATION,
            True,
            f"{first.label}: trajectory {a.trajectory.digest()[:12]}, {_SANDBOXED} (the "
            "one-process comparison is mre-bench check's; the replay of the run records holds "
            "the code to them)",
        )
    else:
        isolation = CheckItem(ISOLATION, False, f"{first.label}, isolated: {a.error}")
    pairs: list[_Pair] = [(first, a, a_again), (second, b, b_again)]
    return [entry, _episode_item(first, a), isolation, _determinism_item(pairs)]


def _one_process_isolation(
    folder: Path,
    manifest: SubmissionManifest,
    first: EpisodeSpec,
    isolated: EpisodeResult,
    decision_timeout: float,
) -> CheckItem:
    """Item 5 of the sandboxed check: the first episode played twice with the whole team in one
    process, in a sandbox of its own, against ``isolated``."""
    n = first.rules.n_robots
    memory = Limits().memory_bytes
    limits = Limits(memory_bytes=None if memory is None else memory * n)  # the team's, together
    job = _Job(folder.resolve(), manifest.entry_point, (first, first), decision_timeout, limits)
    played = _play_in_child(job, sandboxed=True)
    doing = f"{first.label}, the team in one process (sandboxed)"
    if played.failure is not None or played.entry is not None:
        return CheckItem(ISOLATION, False, f"{doing}: {played.failure or played.entry}")
    together, together_again = played.episodes
    item = _isolation_item(first, together, together_again, isolated, _SANDBOXED)
    if item.ok:
        return dataclasses.replace(item, detail=item.detail + " (both sandboxed)")
    return item


# ------------------------------------------------------------------------------ trusted


def _trusted(
    folder: Path,
    manifest: SubmissionManifest,
    first: EpisodeSpec,
    second: EpisodeSpec | None,
    decision_timeout: float,
) -> list[CheckItem]:
    """Items 3 to 6 with the team in one unsandboxed child process; the isolated run in the
    sandbox, or where none can be built, in a forked process per robot."""
    specs = (first, first) if second is None else (first, first, second, second)
    problem = sandbox_problem()
    job = _Job(
        folder.resolve(),
        manifest.entry_point,
        specs,
        decision_timeout,
        fork_isolated=problem is not None,
    )
    played = _play_in_child(job, sandboxed=False)
    if not played.loaded or played.entry is not None:
        where = f"{folder / MANIFEST_NAME}: field 'entry_point' ({manifest.entry_point!r})"
        detail = played.entry or f"{where}: loading it, {played.failure}"
        return [CheckItem(ENTRY_POINT, False, detail)]
    entry = CheckItem(ENTRY_POINT, True, f"{manifest.entry_point} imports and is callable")
    if played.failure is not None:
        return [entry, CheckItem(EPISODE, False, f"{first.label}: {played.failure}")]
    a, a_again, *rest = played.episodes
    b, b_again = rest if rest else (None, None)
    if problem is None:
        with IsolatedRunner(folder, manifest.entry_point, decision_timeout) as runner:
            isolated = runner.run(first)
        how = _SANDBOXED
    else:
        assert played.isolated is not None
        isolated = played.isolated
        how = "each policy in a process of its own (unsandboxed: no sandbox can be built here)"
    pairs: list[_Pair] = [(first, a, a_again), (second, b, b_again)]
    return [
        entry,
        _episode_item(first, a),
        _isolation_item(first, a, a_again, isolated, how),
        _determinism_item(pairs),
    ]


# ------------------------------------------------------------------------------ the child process

_CHILD = "from benchmark.harness.conformance import _child_main; _child_main()"
"""What the child runs, with ``python -P -c``; its one argument is the descriptor it reports on."""

_HEADER = struct.Struct(">Q")
_REPORT_BYTES = 16 << 20
"""Largest report read from a child (a short episode's trajectory takes a few kilobytes)."""
_TAIL_BYTES = 4096
"""How much of what a sandboxed child prints is kept, for the message if it dies."""


@dataclass(frozen=True)
class _Job:
    """What the child does: load the entry point, play ``specs`` with the team in one process."""

    folder: Path
    entry_point: str
    specs: tuple[EpisodeSpec, ...]
    decision_timeout: float
    limits: Limits | None = None
    """Resource limits the child sets on itself before loading the code (sandboxed)."""
    fork_isolated: bool = False
    """First play ``specs[0]`` with each policy in a forked process of its own, before the code
    is loaded in the child (trusted, where no sandbox can be built)."""

    def budget(self) -> float:
        """Wall-clock seconds an honest child needs at most: starting and loading, then every
        decision (and each robot's factory) at its time limit."""
        episodes = [
            (spec.rules.t_max + 1) * spec.rules.n_robots * self.decision_timeout
            for spec in self.specs
        ]
        return SETUP_TIMEOUT_S + sum(episodes) + (episodes[0] if self.fork_isolated else 0.0)


@dataclass
class _Played:
    """What a child reported."""

    loaded: bool = False
    """It reported on the entry point."""
    entry: str | None = None
    """Why the entry point does not load, if it does not."""
    episodes: list[EpisodeResult] = field(default_factory=list)
    isolated: EpisodeResult | None = None
    """With :attr:`_Job.fork_isolated`: ``specs[0]`` with a process per robot."""
    failure: str | None = None
    """Why its report is missing or unreadable: the child died, hung or sent something else."""


class _NoReport(Exception):
    """A child's report did not come: ``ended`` (end of file), else timed out or unreadable."""

    def __init__(self, why: str, ended: bool = False) -> None:
        super().__init__(why)
        self.ended = ended


def _play_in_child(job: _Job, sandboxed: bool) -> _Played:
    """Run ``job`` in a child process, in a sandbox or (trusted) not, and read its report; the
    child and everything it started are dead when this returns."""
    played = _Played()
    read_fd, write_fd = os.pipe()
    with contextlib.ExitStack() as stack:
        stack.callback(os.close, read_fd)
        command = [sys.executable, "-P", "-c", _CHILD, str(write_fd)]
        fds: list[int] = []  # what the sandbox needs open (see bwrap_command)
        try:
            with closing_fds(fds):
                if sandboxed:
                    stage = stack.enter_context(tempfile.TemporaryDirectory(prefix="mre-check-"))
                    command = _sandbox_command(job.folder, Path(stage), command, fds)
                # Trusted, what the code prints reaches the terminal, as in process.
                output = subprocess.PIPE if sandboxed else None
                proc = subprocess.Popen(
                    command,
                    stdin=subprocess.PIPE,
                    stdout=output,
                    stderr=subprocess.STDOUT if sandboxed else None,
                    pass_fds=(write_fd, *fds),
                    start_new_session=True,
                )
        finally:
            os.close(write_fd)
        tail = _Tail(proc.stdout) if proc.stdout is not None else None
        stack.callback(_end_child, proc, tail, graceful=not sandboxed)
        assert proc.stdin is not None
        _feed(proc.stdin, pickle.dumps(job))
        start, budget = time.monotonic(), job.budget()
        deadline = start + SETUP_TIMEOUT_S
        try:
            report = _read_report(read_fd, deadline)
            played.entry = _text_or_none(report, "entry")
            played.loaded = True
            if played.entry is not None:
                return played
            deadline = start + budget
            report = _read_report(read_fd, deadline)
            episodes = report.get("episodes")
            if not isinstance(episodes, list) or len(episodes) != len(job.specs):
                raise _NoReport(f"reported {describe(episodes, 200)} instead of the episodes")
            played.episodes = [_result(e, s) for e, s in zip(episodes, job.specs, strict=True)]
            if job.fork_isolated:
                played.isolated = _result(report.get("isolated"), job.specs[0])
        except _NoReport as exc:
            played.failure = _failure(exc, proc, tail, deadline - start)
    return played


def _sandbox_command(folder: Path, stage: Path, command: list[str], fds: list[int]) -> list[str]:
    """The sandbox of :mod:`benchmark.harness.sandbox` over a staged copy of the submission,
    with the whole package bound read-only over the public parts it shows a policy: this
    sandbox runs the simulator too. The code sees the check's short episode, nothing else of
    the host."""
    stage.chmod(0o755)
    code = stage_submission(folder, digest_files(folder), stage / "code")
    seed = numba_seed(folder, stage / "numba")
    argv = bwrap_command(code, seed, Limits(), command, folder=folder, fds=fds)
    at = argv.index("--")
    return [*argv[:at], "--ro-bind", str(PACKAGE), str(PACKAGE), *argv[at:]]


def _feed(pipe: IO[bytes], data: bytes) -> None:
    """Write ``data`` to the child's stdin from a thread: a child that never reads it cannot
    block the check."""

    def write() -> None:
        with contextlib.suppress(OSError):
            pipe.write(data)
        with contextlib.suppress(OSError):
            pipe.close()

    threading.Thread(target=write, daemon=True, name="check-feed").start()


class _Tail:
    """Drains what a sandboxed child prints, keeping the last :data:`_TAIL_BYTES`."""

    def __init__(self, pipe: IO[bytes]) -> None:
        self.pipe, self.kept = pipe, b""
        self.thread = threading.Thread(target=self._drain, daemon=True, name="check-tail")
        self.thread.start()

    def _drain(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            while chunk := os.read(self.pipe.fileno(), 1 << 16):
                self.kept = (self.kept + chunk)[-_TAIL_BYTES:]

    def text(self) -> str:
        self.thread.join(1.0)
        lines = self.kept.decode(errors="replace").strip().splitlines()
        return printable(" | ".join(line.strip() for line in lines[-3:] if line.strip()))

    def close(self) -> None:
        self.thread.join(1.0)
        self.pipe.close()


def _read_report(fd: int, deadline: float) -> dict[str, Any]:
    """One length-prefixed JSON object from ``fd``, whole before ``deadline``, at most
    :data:`_REPORT_BYTES`; decoding errors (depth included) are a :class:`_NoReport`."""
    (size,) = _HEADER.unpack(_read_exactly(fd, _HEADER.size, deadline))
    if size > _REPORT_BYTES:
        raise _NoReport(f"announced a report of {size} bytes (at most {_REPORT_BYTES})")
    data = _read_exactly(fd, size, deadline)
    try:
        report = json.loads(data)
    except (ValueError, RecursionError) as exc:
        raise _NoReport(f"sent a report that is not JSON ({describe(exc, 200)})") from None
    if not isinstance(report, dict):
        raise _NoReport(f"sent {describe(report, 200)} instead of a report")
    return report


def _read_exactly(fd: int, size: int, deadline: float) -> bytes:
    data = bytearray()
    while len(data) < size:
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            raise _NoReport("timeout")
        chunk = os.read(fd, min(size - len(data), 1 << 20))
        if not chunk:
            raise _NoReport("ended", ended=True)
        data += chunk
    return bytes(data)


def _failure(
    exc: _NoReport, proc: subprocess.Popen[bytes], tail: _Tail | None, budget: float
) -> str:
    if str(exc) == "timeout":
        return f"no report within {budget:g} s (stopped)"
    if not exc.ended:
        return str(exc)
    code = _exit_code(proc, 5.0)
    said = tail.text() if tail is not None else ""
    why = f"its process ended (exit code {code}) before it reported"
    return f"{why}: {said}" if said else why


def _text_or_none(report: dict[str, Any], key: str) -> str | None:
    value = report.get(key)
    if value is not None and not isinstance(value, str):
        raise _NoReport(f"reported {key} {describe(value, 200)}, not a text")
    return None if value is None else printable(value[:10_000])


def _result(value: object, spec: EpisodeSpec) -> EpisodeResult:
    """A reported episode, checked to be one of ``spec`` (its robots, at most its steps) and
    bounded in size before it is decompressed."""
    if not isinstance(value, dict) or set(value) != {"error", "trajectory"}:
        raise _NoReport(f"reported {describe(value, 200)} instead of an episode")
    error = _text_or_none(value, "error")
    compact = value["trajectory"]
    if not isinstance(compact, dict) or not isinstance(compact.get("data"), str):
        raise _NoReport(f"reported {describe(compact, 200)} instead of a trajectory")
    steps, n = compact.get("steps"), compact.get("n_robots")
    if type(steps) is not int or not 0 <= steps <= spec.rules.t_max or n != spec.rules.n_robots:
        raise _NoReport(f"reported a trajectory of {steps!r} steps and {n!r} robots")
    room = (steps + 1) * (64 * n + 64)  # more than a step's arrays take
    try:
        data = base64.b64decode(compact["data"], validate=True)
        raw = zlib.decompressobj().decompress(data, room + 1)
    except (ValueError, zlib.error) as exc:
        raise _NoReport(f"reported a trajectory that does not decode ({exc})") from None
    if len(raw) > room:
        raise _NoReport("reported a trajectory larger than its episode")
    try:
        return EpisodeResult(Trajectory.from_compact(compact), error)
    except TrajectoryFormatError as exc:
        raise _NoReport(f"reported a trajectory that does not decode ({exc})") from None


def _end_child(proc: subprocess.Popen[bytes], tail: _Tail | None, graceful: bool) -> None:
    """Kill the child and whatever it left: asked first (``graceful``: the trusted child then
    kills its descendants itself), then every process of its session or below it. The child
    is reaped last, so its pid, which names the session and the group, is never reused while
    they are swept."""
    if graceful and _exit_code(proc, 0.0) is None:
        with contextlib.suppress(ProcessLookupError):
            os.kill(proc.pid, signal.SIGTERM)
        _exit_code(proc, 5.0)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)
    for _ in range(100):
        left = _leftovers(proc.pid)
        if not left:
            break
        for pid in left:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
    proc.kill()
    proc.wait()
    if tail is not None:
        tail.close()  # at its end of file now: every process that held the pipe is gone


def _exit_code(proc: subprocess.Popen[bytes], wait_s: float) -> int | None:
    """The child's exit code (minus a signal that killed it) once it has ended, waiting up to
    ``wait_s``; None while it runs. It stays unreaped (``WNOWAIT``)."""
    deadline = time.monotonic() + wait_s
    while True:
        try:
            info = os.waitid(os.P_PID, proc.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT)
        except ChildProcessError:
            return proc.returncode
        if info is not None and info.si_pid:
            if info.si_code == os.CLD_EXITED:
                return info.si_status
            return -info.si_status
        if time.monotonic() >= deadline:
            return None
        time.sleep(0.02)


def _processes() -> list[tuple[int, int, int]]:
    """(pid, parent's pid, session) of every process ``/proc`` shows; none without ``/proc``."""
    found = []
    with contextlib.suppress(OSError):
        for name in os.listdir("/proc"):
            if not name.isdigit():
                continue
            try:
                stat = Path("/proc", name, "stat").read_text()
            except OSError:
                continue
            fields = stat.rpartition(")")[2].split()
            if fields[0] != "Z":
                found.append((int(name), int(fields[1]), int(fields[3])))
    return found


def _leftovers(root: int) -> list[int]:
    """Live processes in ``root``'s session or descended from it, ``root`` aside."""
    parent = {pid: ppid for pid, ppid, _ in _processes()}
    session = {pid: sid for pid, _, sid in _processes()}

    def below(pid: int) -> bool:
        for _ in range(len(parent)):
            pid = parent.get(pid, 0)
            if pid in (0, 1) or pid == root:
                return pid == root
        return False

    return [pid for pid in parent if pid != root and (session.get(pid) == root or below(pid))]


# The child's side.


def _child_main() -> None:
    """The child: reads a :class:`_Job` pickled on stdin (written by the check's own process),
    reports on the descriptor ``sys.argv[1]``, and kills its descendants before each report
    that ends its work and before it exits. Never returns."""
    out = int(sys.argv[1])
    code = 0
    try:
        job: _Job = pickle.load(sys.stdin.buffer)
        _become_subreaper()
        signal.signal(signal.SIGTERM, _on_sigterm)
        if job.limits is not None:
            _limit(job.limits)
        isolated = _play_forked(job, job.specs[0]) if job.fork_isolated else None
        try:
            factory = load_factory(job.folder, job.entry_point)
        except SubmissionError as exc:
            _kill_descendants()
            _send(out, {"entry": str(exc)})
            return
        except BaseException as exc:  # SystemExit, KeyboardInterrupt raised by the import
            _kill_descendants()
            where = f"{job.folder / MANIFEST_NAME}: field 'entry_point' ({job.entry_point!r})"
            _send(out, {"entry": f"{where}: importing it raised {describe(exc)}"})
            return
        _send(out, {"entry": None})
        with DecisionTimer(job.decision_timeout) as timer:
            episodes = [run_episode(factory, spec, timer=timer) for spec in job.specs]
        _kill_descendants()
        report: dict[str, Any] = {"episodes": [_reported(r) for r in episodes]}
        if isolated is not None:
            report["isolated"] = _reported(isolated)
        _send(out, report)
    except BaseException:
        code = 1
        with contextlib.suppress(BaseException):
            import traceback

            traceback.print_exc()
    finally:
        _kill_descendants()
        with contextlib.suppress(BaseException):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)  # no atexit handler of the policy's runs


def _reported(result: EpisodeResult) -> dict[str, Any]:
    return {"error": result.error, "trajectory": result.trajectory.to_compact()}


def _send(fd: int, report: dict[str, Any]) -> None:
    data = json.dumps(report, allow_nan=False).encode()
    data = _HEADER.pack(len(data)) + data
    while data:
        data = data[os.write(fd, data) :]


def _become_subreaper() -> None:
    """On Linux, orphans among this process' descendants are re-parented to it, not to init,
    so :func:`_kill_descendants` finds those that double-forked or left the session."""
    if sys.platform.startswith("linux"):
        import ctypes

        pr_set_child_subreaper = 36
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_child_subreaper, 1, 0, 0, 0)


def _kill_descendants() -> None:
    """Kill and reap this process' children until none is left (orphans of the killed ones
    become its children in turn, see :func:`_become_subreaper`)."""
    me = os.getpid()
    for _ in range(1000):
        children = [pid for pid, ppid, _ in _processes() if ppid == me]
        if not children:
            return
        for pid in children:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        for pid in children:
            with contextlib.suppress(ChildProcessError):
                os.waitpid(pid, 0)


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    _kill_descendants()
    os._exit(1)


def _limit(limits: Limits) -> None:
    """Resource limits of the sandboxed child, as the policy host sets them on a policy."""
    import resource

    def cap(kind: int, value: int | None) -> None:
        if value is not None:
            resource.setrlimit(kind, (value, value))

    cap(resource.RLIMIT_AS, limits.memory_bytes)
    cap(resource.RLIMIT_FSIZE, limits.file_bytes)
    cap(resource.RLIMIT_CPU, limits.cpu_seconds)
    running = sum(1 for name in os.listdir("/proc") if name.isdigit())
    cap(resource.RLIMIT_NPROC, running + limits.processes)


def _play_forked(job: _Job, spec: EpisodeSpec) -> EpisodeResult:
    """``spec`` with each robot's policy in a forked process of its own (trusted code only)."""
    world = make_world(spec)
    team = _ForkedTeam(job, spec)
    try:
        error = team.error or play(world, team)
    finally:
        team.close()
    return finish(world, error, False)


class _ForkedTeam:
    """Each robot's policy in a forked, unsandboxed process that receives only observations:
    isolation without a sandbox, for trusted code (pickles both ways)."""

    def __init__(self, job: _Job, spec: EpisodeSpec) -> None:
        fork = multiprocessing.get_context("fork")
        self.timeout = job.decision_timeout
        self.conns: list[Connection] = []
        self.procs: list[multiprocessing.process.BaseProcess] = []
        for ctx in robot_contexts(spec):
            ours, theirs = fork.Pipe()
            args = (theirs, job.folder, job.entry_point, ctx)
            proc = fork.Process(target=_forked_policy, args=args, daemon=True)
            proc.start()
            theirs.close()
            self.conns.append(ours)
            self.procs.append(proc)
        self.error: str | None = None
        for robot in range(len(self.conns)):
            try:
                kind, value = self._receive(robot, 0, SETUP_TIMEOUT_S)
            except PolicyError as exc:
                self.error = str(exc)
                return
            if kind == "error":
                self.error = str(value)  # "policy factory raised ...", as in one process
                return

    def _receive(self, robot: int, step: int, timeout: float) -> tuple[str, object]:
        conn = self.conns[robot]
        if not conn.poll(timeout):
            raise PolicyError(robot, step, f"no answer within {timeout:g} s (stopped)")
        try:
            reply: tuple[str, object] = conn.recv()
        except (EOFError, OSError):
            code = self.procs[robot].exitcode
            raise PolicyError(robot, step, f"policy process died (exit code {code})") from None
        return reply

    def act(self, robot: int, obs: Observation) -> object:
        fields = (
            obs.robot,
            obs.step,
            obs.position,
            obs.local_map,
            obs.teammate_positions,
            obs.teammate_seen_at,
            dict(obs.messages),
            obs.exchanged_with,
            obs.goal_unreachable,
        )
        self.conns[robot].send(fields)
        kind, value = self._receive(robot, obs.step, self.timeout)
        if kind == "error":
            raise PolicyError(robot, obs.step, str(value))
        return value

    def close(self) -> None:
        for conn in self.conns:
            with contextlib.suppress(OSError):
                conn.send(None)
            conn.close()
        for proc in self.procs:
            proc.join(1.0)
            if proc.is_alive():
                proc.kill()
                proc.join()


def _forked_policy(conn: Connection, folder: Path, entry_point: str, ctx: RobotContext) -> None:
    try:
        policy = load_factory(folder, entry_point)(ctx)
    except BaseException as exc:
        conn.send(("error", f"policy factory raised {describe(exc)}"))
        return
    conn.send(("ok", None))
    while (fields := conn.recv()) is not None:
        fields = list(fields)
        fields[3].flags.writeable = False
        fields[6] = MappingProxyType(fields[6])
        try:
            reply: tuple[str, object] = ("action", policy.act(Observation(*fields)))
        except BaseException as exc:
            reply = ("error", f"act() raised {describe(exc)}")
        try:
            conn.send(reply)
        except Exception as exc:
            conn.send(("error", f"act() returned {describe(reply[1])}: {describe(exc)}"))


def _compare(one: EpisodeResult, two: EpisodeResult) -> str | None:
    """None if two results of one episode are identical, else how they first differ."""
    if one.error != two.error:
        return f"ended differently ({one.error or 'no error'} / {two.error or 'no error'})"
    da, db = one.trajectory.digest(), two.trajectory.digest()
    if da == db:
        return None
    where = first_difference(one.trajectory, two.trajectory)
    return f"gave trajectories {da[:12]} and {db[:12]} ({where})"


def first_difference(a: Trajectory, b: Trajectory) -> str:
    """Where two trajectories of one episode first part: the robot and the step."""
    steps = min(len(a.known), len(b.known))
    pa, pb = a.positions[:steps], b.positions[:steps]
    moved = np.argwhere((pa != pb).any(axis=2))
    if len(moved):
        t, robot = (int(v) for v in moved[0])
        return (
            f"first difference: robot {robot} at step {t}, at {tuple(pa[t, robot].tolist())} "
            f"in one and {tuple(pb[t, robot].tolist())} in the other"
        )
    for name in ("messages", "goal_unreachable", "known", "exchanged"):
        va, vb = getattr(a, name)[:steps], getattr(b, name)[:steps]
        rows = np.argwhere(va != vb)
        if len(rows):
            return f"first difference: {name} at step {int(rows[0][0])}"
    if a.steps != b.steps:
        return f"one ended at step {a.steps}, the other at step {b.steps}"
    return "the trajectories differ"
