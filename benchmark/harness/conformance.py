"""``mre-bench check``: the public conformance check of a submission folder.

The same function runs in the pull-request workflow (:mod:`benchmark.harness.pr_check`) and on a
contributor's machine before they open the pull request. It checks, in order:

1. ``manifest``: ``submission.toml`` parses and every field is valid;
2. ``files``: every file the manifest lists is present with its sha256;
3. ``entry point``: the module imports and the factory is callable;
4. ``episode``: a short episode runs with every action and message valid;
5. ``isolation``: the same episode, each policy in a process of its own that receives only
   observations, gives the identical trajectory;
6. ``determinism``: the same episode twice, and a second episode twice, give identical
   trajectories.

Items 2 to 6 need the ones before them; the check stops at the first failure of items 1 to 3.
Items 4 to 6 are all run, so one report shows every problem of a policy that loads.
"""

from __future__ import annotations

import dataclasses
import json
import sys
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

    def to_json(self) -> str:
        items = [dataclasses.asdict(item) for item in self.items]
        return json.dumps({"folder": str(self.folder), "items": items})

    @staticmethod
    def from_json(text: str) -> CheckReport:
        data = json.loads(text)
        items = [CheckItem(str(i["name"]), bool(i["ok"]), str(i["detail"])) for i in data["items"]]
        return CheckReport(Path(data["folder"]), items)


def check_submission(
    folder: Path, dataset: str | None = None, *, decision_timeout: float = 10.0
) -> CheckReport:
    """Run the conformance check on a submission folder; see the module docstring.

    ``decision_timeout`` bounds each decision, in this process and in isolation, so a policy
    that hangs fails the check instead of stalling it. A dataset that cannot be loaded raises
    :class:`benchmark.dataset.DatasetError`: that is not the submission's fault.
    """
    folder = Path(folder)
    report = CheckReport(folder)
    add = report.items.append

    try:
        manifest = read_manifest(folder)
    except SubmissionError as exc:
        add(CheckItem(MANIFEST, False, str(exc)))
        return report
    add(CheckItem(MANIFEST, True, f"{folder / MANIFEST_NAME}: {_describe(manifest)}"))

    try:
        check_files(folder, manifest)
    except SubmissionError as exc:
        add(CheckItem(FILES, False, str(exc)))
        return report
    n = len(manifest.files)
    listed = f"{n} listed file(s) present, sha256 matching" if n else "no extra files listed"
    add(CheckItem(FILES, True, listed))

    try:
        factory = load_factory(folder, manifest.entry_point)
    except SubmissionError as exc:
        add(CheckItem(ENTRY_POINT, False, str(exc)))
        return report
    add(CheckItem(ENTRY_POINT, True, f"{manifest.entry_point} imports and is callable"))

    ds = load_dataset(dataset or _default_dataset(manifest))
    first, second = _episodes(ds)
    with DecisionTimer(decision_timeout) as timer:

        def play(spec: EpisodeSpec) -> EpisodeResult:
            return run_episode(factory, spec, timer=timer)

        runs = _play_all(folder, manifest, play, first, second, decision_timeout)
    report.items.extend(_judge(runs, first, second))
    return report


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
    a = runs.first
    if a.error is None:
        steps = a.trajectory.steps
        episode = CheckItem(EPISODE, True, f"{first.label}: {steps} steps, every action valid")
    else:
        episode = CheckItem(EPISODE, False, f"{first.label}: {a.error}")

    nondeterministic = []
    pairs = [(first, runs.first, runs.first_again), (second, runs.second, runs.second_again)]
    for spec, one, two in pairs:
        if spec is not None and one is not None and two is not None:
            problem = _compare(one, two)
            if problem is not None:
                nondeterministic.append(f"{spec.label}: two runs with the same seeds {problem}")
    if nondeterministic:
        determinism = CheckItem(
            DETERMINISM,
            False,
            "; ".join(nondeterministic)
            + ". Draw every random choice from ctx.rng (never the random module, np.random or "
            "the clock) and keep no state from one episode to the next",
        )
    else:
        n = 2 if second is not None else 1
        determinism = CheckItem(
            DETERMINISM, True, f"{n} episode(s), each played twice with identical trajectories"
        )

    iso = runs.isolated
    if iso.error is not None and iso.error != a.error:
        isolation = CheckItem(ISOLATION, False, f"{first.label}, isolated: {iso.error}")
    elif (problem := _compare(a, iso)) is not None:
        cause = (
            "the policy is not deterministic even in one process (see determinism)"
            if _compare(a, runs.first_again) is not None
            else "the policy depends on state shared between robots in one process (module "
            "globals, class attributes) or on its caller; robots may share only messages"
        )
        isolation = CheckItem(
            ISOLATION, False, f"{first.label}: in-process and isolated runs {problem}: {cause}"
        )
    elif iso.error is not None:
        isolation = CheckItem(
            ISOLATION, False, f"{first.label}, isolated: failed as in-process: {iso.error}"
        )
    else:
        isolation = CheckItem(
            ISOLATION,
            True,
            f"{first.label}: trajectory {iso.trajectory.digest()[:12]} identical with each "
            "policy in its own process",
        )
    return [episode, isolation, determinism]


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


REPORT_PREFIX = "mre-bench-check-report: "
"""Marks the line of ``python -m benchmark.harness.conformance FOLDER DATASET`` that holds the
report."""


def _main(argv: list[str]) -> int:
    """``python -m benchmark.harness.conformance FOLDER [DATASET]``: the report as one JSON line,
    for a caller that keeps the submission's code out of its own process
    (:mod:`benchmark.harness.pr_check`).
    """
    folder, dataset = Path(argv[0]), argv[1] if len(argv) > 1 else None
    report = check_submission(folder, dataset)
    print(REPORT_PREFIX + report.to_json(), flush=True)
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
