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

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from benchmark.dataset import Dataset, load_dataset
from benchmark.harness.check_items import (
    DETERMINISM,
    ENTRY_POINT,
    EPISODE,
    FILES,
    ISOLATION,
    ITEMS,
    MANIFEST,
    CheckItem,
    first_difference,
)
from benchmark.harness.check_modes import sandboxed_items, trusted_items
from benchmark.harness.sandbox import require_sandbox
from benchmark.harness.submission import (
    MANIFEST_NAME,
    SubmissionError,
    SubmissionManifest,
    check_files,
    digest_files,
    read_manifest,
)
from benchmark.sim.episode import EpisodeSpec
from benchmark.sim.schedule import EpisodeKey

__all__ = [
    "CHECK_STEPS",
    "DETERMINISM",
    "ENTRY_POINT",
    "EPISODE",
    "FILES",
    "ISOLATION",
    "ITEMS",
    "MANIFEST",
    "CheckItem",
    "CheckReport",
    "check_submission",
    "first_difference",
]

CHECK_STEPS = 30
"""Length of the check's short episodes: enough for moves, goals and exchanges to happen."""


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
        report.items.extend(trusted_items(folder, manifest, first, second, decision_timeout))
    else:
        require_sandbox()
        items = sandboxed_items(folder, manifest, first, second, decision_timeout, not untrusted)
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
