"""``mre-bench check``: the public conformance check of a submission folder.

The same function runs in the pull-request workflow (:mod:`benchmark.harness.pr_check`) and on a
contributor's machine before they open the pull request. It checks, in order:

1. ``manifest``: ``submission.toml`` parses, every field is valid, and its ``name`` is the
   folder's name;
2. ``files``: every file the manifest lists is present with its sha256;
3. ``entry point``: the module imports and the factory is callable;
4. ``episode``: a short episode runs with every action and message valid;
5. ``isolation``: the same episode, each policy in a process of its own that receives only
   observations, gives the identical trajectory;
6. ``determinism``: the same episode twice, and a second episode twice, give identical
   trajectories.

Items 2 to 6 need the ones before them; the check stops at the first failure of items 1 to 3.
Items 4 to 6 are all run, so one report shows every problem of a policy that loads.

``untrusted=True`` is the pull-request check's mode: the submission's code never runs in this
process, which produces the verdict. Items 1 and 2 read files and execute nothing; items 3 to 6
play every episode through :class:`~benchmark.harness.isolation.IsolatedRunner` (each robot's
policy sandboxed, receiving only observations), so the simulator, the trajectories and their
judgement stay here. The in-process comparison of item 5 is then left out: it would run the code
here. Its place is taken by the replay, in the sandbox, of the records the code made.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from benchmark.dataset import Dataset, load_dataset
from benchmark.harness.isolation import IsolatedRunner
from benchmark.harness.submission import (
    MANIFEST_NAME,
    SubmissionError,
    SubmissionManifest,
    check_files,
    load_factory,
    read_manifest,
)
from benchmark.sim.episode import EpisodeResult, EpisodeSpec, run_episode
from benchmark.sim.schedule import EpisodeKey
from benchmark.sim.trajectory import Trajectory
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
    untrusted: bool = False,
) -> CheckReport:
    """Run the conformance check on a submission folder; see the module docstring.

    ``decision_timeout`` bounds each decision, in this process and in isolation, so a policy
    that hangs fails the check instead of stalling it. ``untrusted`` runs no code of the
    submission in this process. A dataset that cannot be loaded raises
    :class:`benchmark.dataset.DatasetError`: that is not the submission's fault.
    """
    folder = Path(folder)
    report = CheckReport(folder)
    manifest = _read_files(folder, report.items)
    if manifest is None:
        return report
    ds = load_dataset(dataset or _default_dataset(manifest))
    first, second = _episodes(ds)
    if untrusted:
        report.items.extend(_sandboxed(folder, manifest, first, second, decision_timeout))
        return report

    try:
        factory = load_factory(folder, manifest.entry_point)
    except SubmissionError as exc:
        report.items.append(CheckItem(ENTRY_POINT, False, str(exc)))
        return report
    report.items.append(
        CheckItem(ENTRY_POINT, True, f"{manifest.entry_point} imports and is callable")
    )
    with DecisionTimer(decision_timeout) as timer:

        def play(spec: EpisodeSpec) -> EpisodeResult:
            return run_episode(factory, spec, timer=timer)

        runs = _play_all(folder, manifest, play, first, second, decision_timeout)
    report.items.extend(_judge(runs, first, second))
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


@dataclass
class _Runs:
    first: EpisodeResult
    first_again: EpisodeResult
    isolated: EpisodeResult
    second: EpisodeResult | None
    second_again: EpisodeResult | None


def _play_all(
    folder: Path,
    manifest: SubmissionManifest,
    play: Callable[[EpisodeSpec], EpisodeResult],
    first: EpisodeSpec,
    second: EpisodeSpec | None,
    decision_timeout: float,
) -> _Runs:
    a, a_again = play(first), play(first)
    b = b_again = None
    if second is not None:
        b, b_again = play(second), play(second)
    with IsolatedRunner(folder, manifest.entry_point, decision_timeout) as runner:
        isolated = runner.run(first)
    return _Runs(a, a_again, isolated, b, b_again)


def _judge(runs: _Runs, first: EpisodeSpec, second: EpisodeSpec | None) -> list[CheckItem]:
    pairs = [(first, runs.first, runs.first_again), (second, runs.second, runs.second_again)]
    return [
        _episode_item(first, runs.first),
        _isolation_item(runs, first),
        _determinism_item(pairs),
    ]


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


def _isolation_item(runs: _Runs, first: EpisodeSpec) -> CheckItem:
    a, iso = runs.first, runs.isolated
    if iso.error is not None and iso.error != a.error:
        return CheckItem(ISOLATION, False, f"{first.label}, isolated: {iso.error}")
    if (problem := _compare(a, iso)) is not None:
        cause = (
            "the policy is not deterministic even in one process (see determinism)"
            if _compare(a, runs.first_again) is not None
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
        f"{first.label}: trajectory {iso.trajectory.digest()[:12]} identical with each "
        "policy in its own process",
    )


# ------------------------------------------------------------------------------ untrusted mode

_AT_START = re.compile(r"robot -?\d+ at step 0: ")
"""How an isolated episode fails before any step: starting the sandbox (robot -1), importing the
module or building a policy (the steps of an episode are numbered from 1)."""


def _sandboxed(
    folder: Path,
    manifest: SubmissionManifest,
    first: EpisodeSpec,
    second: EpisodeSpec | None,
    decision_timeout: float,
) -> list[CheckItem]:
    """Items 3 to 6 with every episode played through :class:`IsolatedRunner`: nothing of the
    submission runs in this process, and every trajectory is this process' own."""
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
    if a.error is None:
        isolation = CheckItem(
            ISOLATION,
            True,
            f"{first.label}: trajectory {a.trajectory.digest()[:12]}, each policy in a sandbox "
            "of its own (the in-process comparison is mre-bench check's; the replay of the "
            "run records holds the code to it)",
        )
    else:
        isolation = CheckItem(ISOLATION, False, f"{first.label}, isolated: {a.error}")
    pairs: list[_Pair] = [(first, a, a_again), (second, b, b_again)]
    return [entry, _episode_item(first, a), isolation, _determinism_item(pairs)]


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
