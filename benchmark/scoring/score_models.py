"""The scores file's schema, ``scores.json``: per submission, dataset and condition, each
metric's estimate, its comparison with the reference and what the method's training runs add;
the rankings; and the records refused. Fields are only ever added, with defaults, so every
scores file written before stays readable."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

SCORES_VERSION = 1
_DEFAULT_RUN: list[int | None] = [None]
"""The training runs of an entry from a scores file written before they were scored."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Interval(_Strict):
    mean: float
    low: float
    high: float


class PairedScore(_Strict):
    difference: Interval
    """Mean of (this method - reference) over identical episodes, with its interval."""
    relative: float
    won: float
    """Share of episodes where this method is strictly better."""
    tied: float
    distinguishable: bool


class RunScores(_Strict):
    """What the method's training runs add. With several, the metric's ``estimate`` and
    ``vs_reference`` are over every run, their intervals taking the runs' variation in
    (``benchmark.scoring.seeds``)."""

    n_runs: int
    per_run: list[float]
    """Each run's mean, in the order of the entry's ``training_runs``."""
    iqm: Interval
    """Interquartile mean over every run's episodes, with its interval."""
    episodes_only: bool
    """One run: its intervals cover the episodes' variation only, not the training seed's."""


class MetricScore(_Strict):
    estimate: Interval
    vs_reference: PairedScore | None
    per_map: list[float]
    """Mean over each map's episodes (of every run), by map index."""
    runs: RunScores | None = None
    """None in scores files made before training runs were scored."""


class CoverageCurve(_Strict):
    distance: list[float]
    mean: list[float]
    low: list[float]
    high: list[float]


class ConditionScores(_Strict):
    condition: str
    p_comm: float
    episodes: int
    failed: int
    metrics: dict[str, MetricScore]
    coverage_by_distance: CoverageCurve


class Entry(_Strict):
    name: str
    version: str
    description: str
    authors: list[str]
    paper: str | None
    code: str | None
    trained: bool
    trained_on: str | None
    """The split its weights for this entry's dataset learned from."""
    dataset: str
    split: str
    record: str
    """The run folder, relative to the scored root (its first training run's, with several)."""
    records: list[str] = Field(default_factory=list)
    """Every run folder scored, one per training run, in the order of ``training_runs``."""
    training_runs: list[int | None] = Field(default_factory=lambda: _DEFAULT_RUN.copy())
    """The training runs scored, by seed (``[null]``: the default weights, one run)."""
    set_aside: list[str] = Field(default_factory=list)
    """Records of the same method, dataset and split left out, each with why."""
    code_sha256: str
    dataset_manifest_sha256: str
    protocol_version: str
    package_version: str
    git_commit: str | None
    libraries: dict[str, str]
    finished: str | None
    conditions: list[ConditionScores]


class RankRow(_Strict):
    rank: int
    name: str
    tied_with_previous: bool
    """Not distinguishable (95 %) from the method ranked just above."""
    mean: float
    low: float
    high: float


class Ranking(_Strict):
    dataset: str
    condition: str
    metric: str
    rows: list[RankRow]


class Refusal(_Strict):
    record: str
    reasons: list[str]


class Scores(_Strict):
    scores_version: int = SCORES_VERSION
    package_version: str
    seed: int
    reference: str
    metrics: dict[str, str]
    """Metric name -> what it means (and which way is better)."""
    entries: list[Entry]
    rankings: list[Ranking]
    refused: list[Refusal]
