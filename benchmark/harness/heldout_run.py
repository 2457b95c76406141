"""Running methods on a held-out round: which methods, where their records go, in what sandbox.

Every method with a public test record of the track under ``submissions/`` runs the round's
full protocol, from the submission folder its public record names, into
``<records>/<name>/runs/<round>-test`` (outside the repository, like the round's maps). A
contributed method always runs sandboxed (``isolated``); a bundled baseline may run in process.
"""

from __future__ import annotations

import os
from pathlib import Path

from benchmark import PACKAGE_ROOT
from benchmark.dataset import Dataset
from benchmark.dataset.store import ENV_EXTRA
from benchmark.harness.records import PROVENANCE_FILE, RecordError, read_provenance
from benchmark.harness.run_plan import default_options
from benchmark.harness.runner import RunSummary, run_submission
from benchmark.harness.submission import read_manifest
from benchmark.harness.verify import resolve_submission

BASELINES = PACKAGE_ROOT / "baselines"


def use_dataset_root(folder: Path) -> None:
    """Make the datasets in ``folder`` loadable by id, here and in every worker started later
    (they inherit the environment): ``$MRE_BENCH_EXTRA_DATASETS`` gains ``folder``."""
    roots = [p for p in os.environ.get(ENV_EXTRA, "").split(os.pathsep) if p]
    resolved = str(folder.expanduser().resolve())
    if resolved not in roots:
        os.environ[ENV_EXTRA] = os.pathsep.join([*roots, resolved])


def is_bundled(folder: Path) -> bool:
    """Whether ``folder`` is one of the baselines this repository ships (trusted code)."""
    return folder.resolve().parent == BASELINES.resolve()


def public_methods(track: str, submissions: Path) -> list[Path]:
    """The submission folder of every method with a public test record of ``track``."""
    folders: dict[str, Path] = {}
    for path in sorted(submissions.glob(f"*/runs/{track}-test/{PROVENANCE_FILE}")):
        try:
            provenance = read_provenance(path.parent)
        except (RecordError, ValueError) as exc:
            raise RecordError(f"{path}: {exc}") from None
        folders.setdefault(provenance.submission.name, resolve_submission(provenance, None))
    return [folders[name] for name in sorted(folders)]


def run_heldout(
    folder: Path, ds: Dataset, records: Path, isolated: bool, workers: int = 1
) -> RunSummary:
    """Run one method over the round's full test protocol; a contributed one always isolated."""
    name = read_manifest(folder).name
    options = default_options(ds, "test", isolated=isolated or not is_bundled(folder))
    out = records / name / "runs" / f"{ds.id}-test"
    return run_submission(folder, options, out, workers=workers)
