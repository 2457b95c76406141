"""What a run plays: the options' defaults, the episodes they select in the dataset's canonical
order, and the checks made before anything is written."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from benchmark.dataset import Dataset, DatasetError, load_dataset
from benchmark.dataset.store import track_of
from benchmark.harness.records import RunOptions
from benchmark.harness.sandbox import SandboxUnavailable, require_sandbox
from benchmark.harness.submission import (
    MANIFEST_NAME,
    Submission,
    inspect_submission,
    load_submission,
)
from benchmark.sim.episode import ScheduleDriftError
from benchmark.sim.schedule import EpisodeKey


class RunError(Exception):
    """A run that cannot start or continue; the message says why and what to do."""


def select_keys(ds: Dataset, options: RunOptions) -> list[EpisodeKey]:
    """The episodes the options ask for, in the dataset's canonical order."""
    conditions = {ds.condition_index(c) for c in options.conditions}
    starts = {ds.start_index(s) for s in options.starts}
    keys = [
        k
        for k in ds.episode_keys(options.split)
        if k.condition in conditions
        and k.start in starts
        and k.replicate in options.replicates
        and k.map_index in options.maps
    ]
    return keys if options.limit is None else keys[: options.limit]


def default_options(ds: Dataset, split: str = "test", **changes: Any) -> RunOptions:
    """Every condition, start, replicate and map of a split, with ``changes`` applied."""
    base: dict[str, Any] = {
        "dataset": ds.id,
        "split": split,
        "conditions": [c.name for c in ds.conditions],
        "starts": list(ds.manifest.start_corners),
        "replicates": list(range(ds.manifest.replicates)),
        "maps": list(range(ds.split_size(split))),
    }
    base.update({k: v for k, v in changes.items() if v is not None})
    return RunOptions(**base)


def line_key(ds: Dataset, key: EpisodeKey) -> tuple[str, int, str, str, int]:
    return (
        key.split,
        key.map_index,
        ds.conditions[key.condition].name,
        ds.manifest.start_corners[key.start],
        key.replicate,
    )


def plan_run(folder: Path, options: RunOptions) -> tuple[Submission, Dataset, list[EpisodeKey]]:
    """The submission, the dataset and the selected episodes, each checked before the run
    writes anything."""
    if options.isolated:
        # Untrusted code is never imported here; refuse now if it cannot run anywhere else.
        try:
            require_sandbox()
        except SandboxUnavailable as exc:
            raise RunError(str(exc)) from None
        sub = inspect_submission(folder)
    else:
        sub = load_submission(folder)
    # A held-out round of a track takes the track's weights.
    sub.manifest.check_dataset(track_of(options.dataset), folder / MANIFEST_NAME)
    sub.manifest.check_training_run(
        track_of(options.dataset), options.training_run, folder / MANIFEST_NAME
    )
    ds = load_dataset(options.dataset)
    ds.verify_files()  # a tampered dataset is refused before any episode runs
    keys = select_keys(ds, options)
    if not keys:
        raise RunError("the options select no episode")
    try:
        # Drift of the generator or of numpy shows in every schedule: one check refuses the run
        # before anything is written (each episode still checks its own as it is drawn).
        ds.episode(keys[0]).schedule()
    except ScheduleDriftError as exc:
        raise DatasetError(str(exc)) from None
    return sub, ds, keys
