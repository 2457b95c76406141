"""``mre-bench score``: run records in, a versioned scores file out.

Only complete records of the full protocol of a frozen dataset, that pass every check of
``trust`` (code digest, names, metrics recomputed from trajectories), are scored; anything else
is refused with every reason listed. Scores are per submission, dataset and condition: the mean of
each metric with its stratified bootstrap interval (seeded per submission, condition and
metric, so the same records always give the same numbers), and the paired difference to the
reference method (Nearest Frontier) over identical episodes. A method's several training runs
(``run_groups``) are scored together, with the runs' variation in every interval (``seeds``).
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from benchmark.dataset import DatasetError
from benchmark.harness.records import EPISODES_FILE, PROVENANCE_FILE, EpisodeLine, RecordError
from benchmark.harness.runner import default_options
from benchmark.harness.verify import RecordCheck, inspect_record
from benchmark.scoring.run_groups import RunGroup, group_runs, training_run_problems
from benchmark.scoring.score_models import (
    ConditionScores,
    CoverageCurve,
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
from benchmark.scoring.stats import Estimate
from benchmark.scoring.trust import (
    PROTOCOL_LIMITS,
    Digests,
    missing_provenance,
    record_problems,
)
from benchmark.sim.metrics import EpisodeMetrics, step_distances
from benchmark.sim.trajectory import Trajectory
from benchmark.validation import format_errors

SCORES_FILE = "scores.json"
REFERENCE = "nearest_frontier"
RANK_METRIC = "steps"
SEED = 20261214
COVERAGE_POINTS = 41
"""Team-distance grid of the coverage-against-distance curves (the thesis' figure 23)."""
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


def _rng(*parts: str | int) -> np.random.Generator:
    words = [zlib.crc32(p.encode()) if isinstance(p, str) else int(p) for p in parts]
    return np.random.default_rng([SEED, *words])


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


def _coverage_curve(lines: list[EpisodeLine], max_distance: float, name: str) -> CoverageCurve:
    """Mean coverage reached by each team distance, with a stratified bootstrap band."""
    grid = np.linspace(0.0, max_distance, COVERAGE_POINTS)
    curves = []
    for line in lines:
        traj = Trajectory.from_compact(line.trajectory.model_dump())
        distance = np.cumsum(step_distances(traj.positions).sum(axis=1))
        coverage = traj.known / traj.n_explorable
        # Past the episode's end the team stops: coverage stays at its last value.
        curves.append(np.interp(grid, distance, coverage, right=coverage[-1]))
    stacked = np.array(curves)  # episodes x grid
    n_maps = len({line.map for line in lines})
    shaped = stacked.reshape(n_maps, -1, COVERAGE_POINTS)  # maps x episodes x grid
    rng = _rng(name, "coverage")
    picks = rng.integers(0, shaped.shape[1], size=(500, *shaped.shape[:2]))
    boots = np.take_along_axis(shaped[None], picks[..., None], axis=2).mean(axis=(1, 2))
    low, high = np.quantile(boots, [0.025, 0.975], axis=0)
    return CoverageCurve(
        distance=grid.tolist(), mean=stacked.mean(axis=0).tolist(), low=low.tolist(),
        high=high.tolist(),
    )  # fmt: skip


def _refusals(check: RecordCheck) -> list[str]:
    reasons = list(check.problems)
    full = default_options(check.dataset, check.provenance.options.split)
    asked = check.provenance.options.model_copy(
        update={
            "isolated": False,
            # Not a subset: limits that differ are trust.limit_problems', each named.
            **{name: getattr(full, name) for name in PROTOCOL_LIMITS},
            "training_run": None,  # each run plays the full protocol
        }
    )
    if asked != full:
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


def _metric(name: str, cond: str, metric: str, values: np.ndarray,
            reference: np.ndarray | None) -> MetricScore:  # fmt: skip
    """One metric of one condition over the method's runs (``values``: runs, maps, episodes)."""
    up = METRICS[metric][1]
    vs = None
    if reference is not None and name != REFERENCE:
        pr = runs_paired(values, reference, _rng(name, cond, metric, 1), up)
        vs = PairedScore(
            difference=_interval(pr.difference), relative=pr.relative, won=pr.won,
            tied=pr.tied, distinguishable=pr.distinguishable,
        )  # fmt: skip
    n_runs = values.shape[0]
    return MetricScore(
        estimate=_interval(runs_mean_ci(values, _rng(name, cond, metric))),
        vs_reference=vs,
        per_map=(values[0].mean(axis=1) if n_runs == 1 else values.mean(axis=(0, 2))).tolist(),
        runs=RunScores(
            n_runs=n_runs,
            per_run=[float(run.mean()) for run in values],
            iqm=_interval(runs_iqm_ci(values, _rng(name, cond, metric, "iqm"))),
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
    # Every run's lines, a map's episodes together (the coverage band's strata).
    pooled = sorted((line for c in group.checks for line in c.lines), key=lambda line: line.map)
    max_distance = max(line.metrics.distance for line in pooled)
    for cond in check.dataset.conditions:
        if cond.name not in mine:
            continue
        lines = [line for line in pooled if line.condition == cond.name]
        metrics = {
            metric: _metric(name, cond.name, metric, mine[cond.name][metric],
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
                coverage_by_distance=_coverage_curve(lines, max_distance, f"{name}/{cond.name}"),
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
    by_dataset: dict[str, list[RecordCheck]] = {}
    for c in checks:
        by_dataset.setdefault(c.provenance.options.dataset, []).append(c)
    rankings = []
    _, up, _ = METRICS[RANK_METRIC]
    for dataset, group in sorted(by_dataset.items()):
        names = [c.provenance.submission.name for c in group]
        for cond in group[0].dataset.conditions:
            scores = {n: arrays[n, dataset][cond.name][RANK_METRIC] for n in names}
            ranked = rank_runs(names, scores, _rng(dataset, cond.name, "rank"), up)
            rows = []
            for rank, name, tied in ranked:
                est = runs_mean_ci(scores[name], _rng(name, cond.name, RANK_METRIC))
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
