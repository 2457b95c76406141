"""The training runs of one method: which trusted records ``score`` takes together.

Records of one submission on one dataset and split that differ only in their training run
(``options.training_run``, the seed the run trained with) are one method's independent runs,
scored together (``benchmark.scoring.seeds``). A record of the default weights (no training run)
is the method's only run where no numbered run lies beside it; beside numbered runs it is set
aside, named in the entry, since the default weights are usually a copy of one of the runs and
would count that run twice.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from benchmark.dataset.store import track_of
from benchmark.harness.records import PROVENANCE_FILE
from benchmark.harness.verify import RecordCheck


@dataclass
class RunGroup:
    """One method's runs on one dataset and split, ordered by training run."""

    checks: list[RecordCheck]
    set_aside: list[RecordCheck] = field(default_factory=list)

    @property
    def first(self) -> RecordCheck:
        return self.checks[0]

    @property
    def training_runs(self) -> list[int | None]:
        return [c.provenance.options.training_run for c in self.checks]


def group_key(check: RecordCheck) -> tuple[str, str, str]:
    p = check.provenance
    return (p.submission.name, p.options.dataset, p.options.split)


def training_run_problems(check: RecordCheck) -> list[str]:
    """A numbered run its own recorded manifest does not declare is not one of its runs."""
    p = check.provenance
    run = p.options.training_run
    runs = p.submission.manifest.runs_for(track_of(p.options.dataset))
    if run is None or run in runs:
        return []
    return [
        f"{check.folder / PROVENANCE_FILE}: field 'options.training_run' is {run}, but the "
        f"recorded manifest's 'training_runs' has {runs or 'none'} for {p.options.dataset!r}"
    ]


def group_runs(checks: list[RecordCheck]) -> list[RunGroup]:
    """The checks grouped by method, dataset and split, in the order each group first appears;
    each group's runs ordered by training run."""
    by_key: dict[tuple[str, str, str], list[RecordCheck]] = {}
    for check in checks:
        by_key.setdefault(group_key(check), []).append(check)
    groups = []
    for members in by_key.values():
        numbered = [c for c in members if c.provenance.options.training_run is not None]
        default = [c for c in members if c.provenance.options.training_run is None]
        numbered.sort(key=lambda c: int(c.provenance.options.training_run or 0))
        groups.append(RunGroup(numbered, default) if numbered else RunGroup(default))
    return groups
