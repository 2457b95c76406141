"""How a training run ships into its submission (``mre-bench train --ship``), whatever the
method: its weights copied to where the track's policy finds them (``benchmark.learning.tracks``),
its documentation beside them, and the weights' sha256 set in the manifest.

One function for every method, since every method's run folder holds the same files
(:data:`DOCUMENTS`, and the weights).
"""

from __future__ import annotations

import hashlib
import re
import shutil
from pathlib import Path

from benchmark.harness.submission import MANIFEST_NAME, SubmissionError
from benchmark.learning.checkpoints import MACHINE
from benchmark.learning.selection import SELECTION_NAME
from benchmark.learning.tracks import WEIGHTS_NAME, run_weights, track_folder

LOG_NAME = "log.csv"
"""A run's training log (each method's trainer writes its own columns)."""
CURVE_NAME = "learning_curve.png"
"""A run's learning curve, drawn from its log by the train command."""
DOCUMENTS = (LOG_NAME, CURVE_NAME, SELECTION_NAME, MACHINE)
"""What ships beside the weights, where the run has it."""


def _entry(rel: str) -> re.Pattern[str]:
    """The manifest's ``[files]`` line of ``rel``, its sha256 the pattern's end."""
    return re.compile(rf'^("?{re.escape(rel)}"?\s*=\s*)"[0-9a-f]*"', re.MULTILINE)


def _targets(text: str, prefix: str, seed: int) -> list[tuple[str, str]]:
    """Where in the track a run of ``seed`` ships: (its weights, its documentation folder)."""
    listed_runs = sorted(int(m) for m in re.findall(
        rf'^"?{re.escape(prefix)}run-(\d+)/{re.escape(WEIGHTS_NAME)}"?\s*=', text, re.MULTILINE
    ))  # fmt: skip
    targets: list[tuple[str, str]] = []
    if seed in listed_runs:
        targets.append((run_weights(seed), f"training/run-{seed}"))
    if seed not in listed_runs or (
        seed == listed_runs[0] and _entry(prefix + WEIGHTS_NAME).search(text)
    ):
        targets.append((WEIGHTS_NAME, "training"))
    return targets


def ship_weights(
    submission: Path, run: Path, dataset: str | None = None, seed: int = 0
) -> tuple[str, list[str]]:
    """Copy a run's weights, log and curve (and checkpoint selection, if any) into the
    submission, and set the weights' sha256 in its manifest, whose ``files`` must list them.

    Where ``files`` lists ``TRACK/run-S/weights.pt`` for the run's seed S, the run ships as
    training run S: weights to ``run-S/``, documentation to ``training/run-S/``; the lowest such
    run is also the track's default (``TRACK/weights.pt``, ``training/``), if that is listed.
    Otherwise the run ships as the default weights. Returns the weights' sha256 and the paths
    (inside the submission) it wrote them to.
    """
    track = track_folder(submission, dataset)
    prefix = f"{dataset}/" if dataset else ""
    manifest = submission / MANIFEST_NAME
    text = manifest.read_text(encoding="utf-8")
    targets = _targets(text, prefix, seed)
    for weights, _docs in targets:
        if not _entry(prefix + weights).search(text):
            raise SubmissionError(
                f"{manifest}: field 'files' has no {prefix + weights!r} entry to update"
            )
    digest = hashlib.sha256((run / WEIGHTS_NAME).read_bytes()).hexdigest()
    for weights, docs in targets:
        (track / weights).parent.mkdir(parents=True, exist_ok=True)
        (track / docs).mkdir(parents=True, exist_ok=True)
        shutil.copyfile(run / WEIGHTS_NAME, track / weights)
        for name in DOCUMENTS:
            if (run / name).is_file():
                shutil.copyfile(run / name, track / docs / name)
        text = _entry(prefix + weights).sub(rf'\g<1>"{digest}"', text)
    manifest.write_text(text, encoding="utf-8")
    return digest, [prefix + weights for weights, _ in targets]
