"""``mre-bench score``: run records in, a versioned scores file out.

Only complete records of the full protocol of a frozen dataset, that pass every check of
``trust`` (code digest, names, metrics recomputed from trajectories), are scored; anything else
is refused with every reason listed. Scores are per submission, dataset and condition: the mean of
each metric with its stratified bootstrap interval, and the paired difference to the reference
method (Nearest Frontier) over identical episodes. Every interval of a condition draws from the
generator of its episodes (``draws``: their keys and the dataset, nothing else), so the same
records always give the same numbers and identical episodes give identical intervals, whoever
played them. A method's several training runs (``run_groups``) are scored together, with the
runs' variation in every interval (``seeds``: a t component over the runs).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from benchmark.dataset import DatasetError
from benchmark.harness.records import EPISODES_FILE, PROVENANCE_FILE, EpisodeLine, RecordError
from benchmark.harness.verify import RecordCheck, inspect_record
from benchmark.scoring.coverage_curves import COVERAGE_POINTS as COVERAGE_POINTS
from benchmark.scoring.coverage_curves import coverage_curve
from benchmark.scoring.draws import episodes_rng
from benchmark.scoring.run_groups import RunGroup, group_runs, training_run_problems
from benchmark.scoring.score_models import (
    ConditionScores,
    Entry,
    Interval,
    MetricScore,
    PairedScore,
    Ranking,
    RankRow,
    Refusal,
    RunScores,
    Scores,
)
from benchmark.scoring.seeds import rank_runs, runs_iqm_ci, runs_mean_ci, runs_paired
from benchmark.scoring.stats import Estimate, Fresh
from benchmark.scoring.trust import (
    Digests,
    is_full_protocol,
    missing_provenance,
    record_problems,
)
from benchmark.sim.metrics import EpisodeMetrics
from benchmark.validation import format_errors

SCORES_FILE = "scores.json"
REFERENCE = "nearest_frontier"
RANK_METRIC = "steps"
SEED = 20261214
"""The scores file's ``seed`` field, kept for its readers: since draws version 1
(``benchmark.scoring.draws``) no interval draws from it; each draws from its episodes."""
_RECORD_FILES = (PROVENANCE_FILE, EPISODES_FILE)


def _time_to(level: float) -> Callable[[EpisodeMetrics, int], float]:
    def read(m: EpisodeMetrics, t_max: int) -> float:
        step = m.time_to[level]
        return float(t_max if step is None else step)  # censored at T_max: never reached

    return read


def as_scored(line: EpisodeLine, t_max: int) -> EpisodeMetrics:
    """A failed episode scores as one that never finished: steps and every time-to at T_max,
    not completed (its truncated steps would otherwise reward a method for crashing early)."""
    m = line.metrics
    if line.error is None:
        return m
    return dataclasses.replace(
        m, steps=t_max, completed=False, time_to=dict.fromkeys(m.time_to, None)
    )


# name -> (how to read it from an episode's metrics, higher is better, what it means)
METRICS: dict[str, tuple[Callable[[EpisodeMetrics, int], float], bool, str]] = {
    "steps": (lambda m, t: float(m.steps), False, "steps to full coverage (T_max if never)"),
    "distance": (lambda m, t: m.distance, False, "team distance travelled"),
    "local_interactions": (
        lambda m, t: float(m.local_interactions), False, "times a pair came into range",
    ),
    "contact_steps": (lambda m, t: float(m.contact_steps), False, "pair-steps in range"),
    "objective": (lambda m, t: m.objective, True, "thesis eq. 4, coverage per distance"),
    "completion": (lambda m, t: float(m.completed), True, "share of episodes completed"),
    "time_to_50": (_time_to(0.5), False, "steps to 50 % coverage"),
    "time_to_90": (_time_to(0.9), False, "steps to 90 % coverage"),
    "time_to_100": (_time_to(1.0), False, "steps to 100 % coverage (T_max if never)"),
}  # fmt: skip


# ------------------------------------------------------------------------------ scoring


def find_records(root: Path) -> list[Path]:
    """Every run folder under ``root`` (``*/runs/*`` holding a provenance or an episodes file),
    or ``root`` itself; one without its provenance is found too, to be refused, not skipped."""
    if any((root / name).is_file() for name in _RECORD_FILES):
        return [root]
    return sorted({p.parent for name in _RECORD_FILES for p in root.glob(f"*/runs/*/{name}")})


def condition_rng(check: RecordCheck, condition: str) -> Fresh:
    """The generator of ``condition``'s episodes in a record (every run of a method plays the
    same ones), new at each call: :func:`benchmark.scoring.draws.episodes_rng` of their keys."""
    keys = [line.key for line in check.lines if line.condition == condition]
    p = check.provenance
    return lambda: episodes_rng(p.options.dataset, p.dataset.manifest_sha256, keys)


def _interval(e: Estimate) -> Interval:
    return Interval(mean=e.mean, low=e.low, high=e.high)


def _arrays(group: RunGroup) -> dict[str, dict[str, np.ndarray]]:
    """condition -> metric -> float[runs, maps, episodes per map], in canonical order."""
    per_run = [_run_arrays(check) for check in group.checks]
    return {
        condition: {name: np.stack([run[condition][name] for run in per_run]) for name in metrics}
        for condition, metrics in per_run[0].items()
    }


def _run_arrays(check: RecordCheck) -> dict[str, dict[str, np.ndarray]]:
    """condition -> metric -> float[maps, episodes per map], in canonical order."""
    t_max = check.dataset.rules.t_max
    n_maps = len(check.provenance.options.maps)
    out: dict[str, dict[str, np.ndarray]] = {}
    by_condition: dict[str, list[EpisodeLine]] = {}
    for line in check.lines:
        by_condition.setdefault(line.condition, []).append(line)
    for condition, lines in by_condition.items():
        out[condition] = {
            name: np.array([read(as_scored(line, t_max), t_max) for line in lines]).reshape(
                n_maps, -1
            )
            for name, (read, _, _) in METRICS.items()
        }
    return out


def _refusals(check: RecordCheck) -> list[str]:
    reasons = list(check.problems)
    if not is_full_protocol(check):
        reasons.append("not the full protocol (a subset of conditions, starts, replicates or maps)")
    return reasons


def score(root: Path, progress: Callable[[str], None] | None = None) -> Scores:
    """Score every run record under ``root``; refused records are listed with their reasons."""
    from importlib import metadata

    checks: list[RecordCheck] = []
    refused: list[Refusal] = []
    seen: dict[tuple[str, str, str, int | None], str] = {}
    digests = Digests()
    for folder in find_records(root):
        rel = _relative(folder, root)
        if progress is not None:
            progress(rel)
        if missing := missing_provenance(folder):
            refused.append(Refusal(record=rel, reasons=[missing]))
            continue
        try:
            check = inspect_record(folder)
        except (RecordError, DatasetError, ValidationError, OSError) as exc:
            text = format_errors(folder, exc) if isinstance(exc, ValidationError) else str(exc)
            refused.append(Refusal(record=rel, reasons=[text]))
            continue
        reasons = _refusals(check) + record_problems(check, digests)
        reasons += training_run_problems(check)
        p = check.provenance
        ident = (p.submission.name, p.options.dataset, p.options.split, p.options.training_run)
        if ident in seen:
            run = "" if ident[3] is None else f" training run {ident[3]}"
            reasons.append(
                f"a second record of {ident[0]} on {ident[1]} {ident[2]}{run} ({seen[ident]})"
            )
        if reasons:
            refused.append(Refusal(record=rel, reasons=reasons))
            continue
        seen[ident] = rel
        checks.append(check)

    groups = group_runs(checks)
    arrays = {
        (g.first.provenance.submission.name, g.first.provenance.options.dataset): _arrays(g)
        for g in groups
    }
    entries = [_entry(g, root, arrays) for g in groups]
    rankings = _rankings([g.first for g in groups], arrays)
    return Scores(
        package_version=metadata.version("mre-bench"),
        seed=SEED,
        reference=REFERENCE,
        metrics={
            name: f"{what} ({'higher' if up else 'lower'} is better)"
            for name, (_, up, what) in METRICS.items()
        },
        entries=entries,
        rankings=rankings,
        refused=refused,
    )


def _relative(folder: Path, root: Path) -> str:
    try:
        return folder.resolve().relative_to(root.resolve()).as_posix()
    except ValueError:
        return folder.as_posix()


def _metric(name: str, fresh: Fresh, metric: str, values: np.ndarray,
            reference: np.ndarray | None) -> MetricScore:  # fmt: skip
    """One metric of one condition over the method's runs (``values``: runs, maps, episodes);
    ``fresh`` gives the generator of the condition's episodes."""
    up = METRICS[metric][1]
    vs = None
    if reference is not None and name != REFERENCE:
        pr = runs_paired(values, reference, fresh(), up)
        vs = PairedScore(
            difference=_interval(pr.difference), relative=pr.relative, won=pr.won,
            tied=pr.tied, distinguishable=pr.distinguishable,
        )  # fmt: skip
    n_runs = values.shape[0]
    return MetricScore(
        estimate=_interval(runs_mean_ci(values, fresh())),
        vs_reference=vs,
        per_map=(values[0].mean(axis=1) if n_runs == 1 else values.mean(axis=(0, 2))).tolist(),
        runs=RunScores(
            n_runs=n_runs,
            per_run=[float(run.mean()) for run in values],
            iqm=_interval(runs_iqm_ci(values, fresh())),
            episodes_only=n_runs == 1,
        ),
    )


def _entry(group: RunGroup, root: Path, arrays: dict) -> Entry:
    check = group.first
    p = check.provenance
    name, dataset = p.submission.name, p.options.dataset
    mine = arrays[name, dataset]
    reference = arrays.get((REFERENCE, dataset))
    conditions = []
    max_distance = max(line.metrics.distance for c in group.checks for line in c.lines)
    n_maps = len(p.options.maps)
    for cond in check.dataset.conditions:
        if cond.name not in mine:
            continue
        runs = [[line for line in c.lines if line.condition == cond.name] for c in group.checks]
        lines = [line for run in runs for line in run]
        fresh = condition_rng(check, cond.name)
        metrics = {
            metric: _metric(name, fresh, metric, mine[cond.name][metric],
                            None if reference is None else reference[cond.name][metric])
            for metric in METRICS
        }  # fmt: skip
        conditions.append(
            ConditionScores(
                condition=cond.name,
                p_comm=cond.p_comm,
                episodes=len(lines),
                failed=sum(line.error is not None for line in lines),
                metrics=metrics,
                coverage_by_distance=coverage_curve(runs, n_maps, max_distance, fresh()),
            )
        )
    last = p.sessions[-1]
    m = p.submission.manifest
    return Entry(
        name=name, version=m.version, description=m.description, authors=list(m.authors),
        paper=m.paper, code=m.code, trained=m.trained, trained_on=m.training_split(dataset),
        dataset=dataset, split=p.options.split, record=_relative(check.folder, root),
        records=[_relative(c.folder, root) for c in group.checks],
        training_runs=group.training_runs,
        set_aside=[f"{_relative(c.folder, root)}: the default weights' record, beside numbered "
                   "training runs" for c in group.set_aside],
        code_sha256=p.submission.code_sha256, dataset_manifest_sha256=p.dataset.manifest_sha256,
        protocol_version=p.protocol_version, package_version=p.package_version,
        git_commit=last.git_commit, libraries=last.libraries, finished=last.finished,
        conditions=conditions,
    )  # fmt: skip


def _rankings(checks: Iterable[RecordCheck], arrays: dict) -> list[Ranking]:
    """Per dataset and condition, the methods by mean steps; every comparison and interval
    draws from the condition's episodes, as the entries' do."""
    by_dataset: dict[str, list[RecordCheck]] = {}
    for c in checks:
        by_dataset.setdefault(c.provenance.options.dataset, []).append(c)
    rankings = []
    _, up, _ = METRICS[RANK_METRIC]
    for dataset, group in sorted(by_dataset.items()):
        names = [c.provenance.submission.name for c in group]
        for cond in group[0].dataset.conditions:
            scores = {n: arrays[n, dataset][cond.name][RANK_METRIC] for n in names}
            fresh = condition_rng(group[0], cond.name)
            ranked = rank_runs(names, scores, fresh, up)
            rows = []
            for rank, name, tied in ranked:
                est = runs_mean_ci(scores[name], fresh())
                rows.append(RankRow(rank=rank, name=name, tied_with_previous=tied,
                                    mean=est.mean, low=est.low, high=est.high))  # fmt: skip
            rankings.append(Ranking(dataset=dataset, condition=cond.name, metric=RANK_METRIC,
                                    rows=rows))  # fmt: skip
    return rankings


def write_scores(scores: Scores, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(scores.model_dump_json(indent=1) + "\n", encoding="utf-8")
    tmp.replace(path)


def read_scores(path: Path) -> Scores:
    try:
        return Scores.model_validate_json(path.read_bytes())
    except FileNotFoundError:
        raise RecordError(f"{path}: missing; run `mre-bench score submissions/` first") from None
    except ValidationError as exc:
        raise RecordError(format_errors(path, exc)) from None
