"""Where a submission that trains per dataset keeps each track's weights: ``TRACK/weights.pt``
(the track's default) and ``TRACK/run-K/weights.pt`` (training run K), found from its
manifest's ``trained_on`` table.

The same layout for every learned method, so one lookup serves each method's shipped policy and
``mre-bench train --ship``. A bundled method's policy runs it in the sandbox, which holds this
module: it imports nothing but the submission's manifest.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from benchmark.harness.submission import MANIFEST_NAME, SubmissionManifest

WEIGHTS_NAME = "weights.pt"
"""What a training run writes and a submission ships, per track."""


def track_folder(submission: Path, dataset: str | None) -> Path:
    """Where a submission keeps a track's training.toml and weights: DATASET/, or itself."""
    return submission / dataset if dataset else submission


def track_weights(
    folder: Path, table: Mapping[str, str], dataset: str | None, training_run: int | None = None
) -> Path:
    """The weights a submission uses on ``dataset``: ``TRACK/weights.pt``, where TRACK is the
    dataset of the split its ``trained_on`` table names for ``dataset``; for training run K
    (``RobotContext.training_run``, the seed it trained with), ``TRACK/run-K/weights.pt``."""
    split = table.get(dataset) if dataset else None
    if split is None:
        raise ValueError(
            f"{folder / MANIFEST_NAME}: field 'trained_on' has no weights for dataset "
            f"{dataset!r} (it has: {', '.join(table) or 'no table of datasets'})"
        )
    track = folder / split.split("/")[0]
    return track / WEIGHTS_NAME if training_run is None else track / run_weights(training_run)


def run_weights(training_run: int) -> str:
    """Where training run K's weights lie inside its track's folder."""
    return f"run-{training_run}/{WEIGHTS_NAME}"


def check_run_weights(folder: Path, manifest: SubmissionManifest) -> None:
    """Every declared training run's weights are listed under ``[files]``, so their sha256 is
    checked like the default weights' (``benchmark.harness.submission.check_files``)."""
    table = manifest.trained_on if isinstance(manifest.trained_on, dict) else {}
    for dataset in sorted(manifest.training_runs or {}):
        for run in manifest.runs_for(dataset):
            rel = track_weights(folder, table, dataset, run).relative_to(folder).as_posix()
            if rel not in manifest.files:
                raise ValueError(
                    f"{folder / MANIFEST_NAME}: field 'training_runs' names run {run} of "
                    f"{dataset!r}, but field 'files' does not list {rel!r} with its sha256"
                )
