"""The pages: what the index shows per dataset and a method's page per condition, and every page
and asset written from its template."""

from __future__ import annotations

import dataclasses
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from jinja2 import Environment, FileSystemLoader, StrictUndefined

from benchmark import PACKAGE_ROOT
from benchmark.dataset import SPECS
from benchmark.leaderboard import markdown
from benchmark.leaderboard.aggregate_view import AggregateView
from benchmark.leaderboard.claims import ClaimView
from benchmark.leaderboard.claims_text import claim_sentences
from benchmark.leaderboard.compute_view import ComputeRow
from benchmark.leaderboard.conditions_text import condition_words
from benchmark.leaderboard.csv_tables import CSV
from benchmark.leaderboard.figures import FigureView
from benchmark.leaderboard.generalisation import GENERALISATION_CSV, Generalisation
from benchmark.leaderboard.heldout_view import HeldoutView
from benchmark.leaderboard.leader_view import LeaderView
from benchmark.leaderboard.overview import MARKS, OVERALL_RULE, Overview
from benchmark.leaderboard.plot_style import MethodStyle
from benchmark.leaderboard.readmes import ReadmeView
from benchmark.leaderboard.replays import ReplayView
from benchmark.leaderboard.tables import COLUMNS, Table, runs_text
from benchmark.leaderboard.text import (
    INDEX,
    KIND_TEXT,
    PROTOCOL_PAGE,
    entry_trained,
    interval_text,
    method_page,
    number,
    percent,
    slug,
    sorted_page,
    track_page,
    training_kind,
    web_link,
)
from benchmark.scoring.scores import COVERAGE_POINTS, RANK_METRIC, ConditionScores, Entry, Scores
from benchmark.scoring.stats import N_BOOTSTRAP

HERE = Path(__file__).resolve().parent
TEMPLATES = HERE / "templates"
STATIC = HERE / "static"
PROTOCOL_DOC = PACKAGE_ROOT / "docs" / "protocol.md"


@dataclass
class DatasetView:
    id: str
    anchor: str
    tables: list[Table]
    figures: list[FigureView]
    entries: list[Entry]
    overview: Overview
    heldout: list[HeldoutView] = field(default_factory=list)
    """Held-out results beside the public ones (none: the page is as without held-out sets)."""
    leader: LeaderView | None = None
    """Each condition's leader and every method's difference to it."""
    compute: list[ComputeRow] = field(default_factory=list)
    """The time each method took per episode."""

    @property
    def has_page(self) -> bool:
        """Whether the track has a page of its own (anything scored to show)."""
        return bool(self.tables or self.figures or self.entries)


@dataclass
class MetricCell:
    estimate: tuple[str, str]
    difference: tuple[str, str] | None
    relative: str
    won: str
    tied: str
    distinguishable: bool


@dataclass
class MetricRow:
    name: str
    meaning: str
    cells: list[MetricCell | None]
    """One per condition of the entry, in its order (None where the metric is missing)."""


@dataclass
class ConditionView:
    condition: str
    p_comm: float
    episodes: int
    failed: int
    short: str = ""
    words: str = ""
    """What the condition is (:mod:`benchmark.leaderboard.conditions_text`)."""


@dataclass
class EntryView:
    entry: Entry
    anchor: str
    paper: dict[str, str] | None
    code: dict[str, str] | None
    conditions: list[ConditionView]
    metrics: list[MetricRow]
    paired: bool
    """Whether any metric has a paired difference to the reference (not the reference itself)."""
    per_map: list[tuple[int, list[str]]]
    figures: list[FigureView]
    replays: list[ReplayView] = field(default_factory=list)
    replay_note: str = ""
    runs: str = ""
    """How many training runs its scores are over, and what that means for the intervals."""
    per_run: list[tuple[str, list[str], str]] = field(default_factory=list)
    """With several runs: each condition's mean steps of every run, and the IQM over them."""

    @property
    def csv_base(self) -> str:
        """The stem of this entry's CSV files under ``csv/``."""
        e = self.entry
        return f"{slug(e.name)}-{slug(e.dataset)}-{slug(e.split)}"

    @property
    def csv_metrics(self) -> str:
        return f"{CSV}/{self.csv_base}-metrics.csv"

    @property
    def csv_per_map(self) -> str:
        return f"{CSV}/{self.csv_base}-per-map.csv"


def _metric_cell(cond: ConditionScores, metric: str) -> MetricCell | None:
    score = cond.metrics.get(metric)
    if score is None:
        return None
    vs = score.vs_reference
    if vs is None:
        return MetricCell(interval_text(score.estimate, metric), None, "", "", "", False)
    relative = f"{100 * vs.relative:+.1f} %" if np.isfinite(vs.relative) else "–"
    return MetricCell(
        interval_text(score.estimate, metric), interval_text(vs.difference, metric, True),
        relative, percent(vs.won), percent(vs.tied), vs.distinguishable,
    )  # fmt: skip


def entry_view(entry: Entry, scores: Scores) -> EntryView:
    """What a method's page shows of one entry, its figures and replays still to be added."""
    said = [condition_words(entry.dataset, c.condition, c.p_comm) for c in entry.conditions]
    conditions = [ConditionView(c.condition, c.p_comm, c.episodes, c.failed, w.short, w.long)
                  for c, w in zip(entry.conditions, said, strict=True)]  # fmt: skip
    names = list(dict.fromkeys(m for c in entry.conditions for m in c.metrics))
    metrics = [
        MetricRow(name, scores.metrics.get(name, ""),
                  [_metric_cell(c, name) for c in entry.conditions])
        for name in names
    ]  # fmt: skip
    n_maps = max((len(c.metrics[RANK_METRIC].per_map) for c in entry.conditions
                  if RANK_METRIC in c.metrics), default=0)  # fmt: skip
    per_map = []
    for i in range(n_maps):
        values = []
        for cond in entry.conditions:
            pm = cond.metrics[RANK_METRIC].per_map if RANK_METRIC in cond.metrics else []
            values.append(number(pm[i], RANK_METRIC) if i < len(pm) else "–")
        per_map.append((i, values))
    return EntryView(
        entry=entry, anchor=f"{slug(entry.dataset)}--{slug(entry.split)}",
        paper=web_link(entry.paper), code=web_link(entry.code), conditions=conditions,
        metrics=metrics, paired=any(c and c.difference for m in metrics for c in m.cells),
        per_map=per_map, figures=[], runs=runs_note(entry), per_run=_per_run(entry),
    )  # fmt: skip


def runs_note(entry: Entry) -> str:
    seeds = [r for r in entry.training_runs if r is not None]
    if len(entry.training_runs) == 1:
        which = f"seed {seeds[0]}" if seeds else "the default weights"
        return f"1 run ({which}): its intervals cover the episodes' variation only, not the seed's"
    return (
        f"{runs_text(len(seeds))}, seeds {', '.join(map(str, seeds))}: every interval takes "
        "the runs' variation in (a t component over the runs beside the episodes' bootstrap)"
    )


def _per_run(entry: Entry) -> list[tuple[str, list[str], str]]:
    out = []
    for cond in entry.conditions:
        score = cond.metrics.get(RANK_METRIC)
        if score is None or score.runs is None or score.runs.n_runs < 2:
            continue
        values = [number(v, RANK_METRIC) for v in score.runs.per_run]
        out.append((cond.condition, values, number(score.runs.iqm.mean, RANK_METRIC)))
    return out


def _environment() -> Environment:
    env = Environment(
        loader=FileSystemLoader(TEMPLATES),
        autoescape=True,  # every template, whatever its name
        undefined=StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )
    env.globals.update(COLUMNS=COLUMNS, sorted_page=sorted_page, method_page=method_page, slug=slug,
                       training_kind=training_kind, KIND_TEXT=KIND_TEXT,
                       claim_sentences=claim_sentences, track_page=track_page)  # fmt: skip
    return env


def track_rules() -> list[dict[str, Any]]:
    """Each advertised track's own rules, for the protocol page."""
    return [
        {"id": track, "description": spec.description, "rules": spec.rules,
         "conditions": [c.name for c in spec.conditions], "starts": list(spec.start_corners),
         "replicates": spec.replicates}
        for track, spec in SPECS.items()
    ]  # fmt: skip


def write_pages(
    work: Path, scores: Scores, datasets: list[DatasetView], methods: dict[str, list[EntryView]],
    swatches: dict[str, str], claims: list[ClaimView], readmes: dict[str, ReadmeView],
    transfer: Generalisation | None = None, aggregate: AggregateView | None = None,
) -> None:  # fmt: skip
    """Every page into ``work``: the index (with the generalisation view ``transfer`` and the
    ``aggregate`` view), each track's once per sort column, each method's and its README's, the
    protocol."""
    env = _environment()
    common = {
        "scores": scores,
        "methods": sorted(methods),
        "swatches": swatches,
        "n_bootstrap": N_BOOTSTRAP,
        "rank_metric": RANK_METRIC,
        "readmes": readmes,
        "track_pages": [v.id for v in datasets if v.has_page],
    }

    def write(page: str, template: str, **context: Any) -> None:
        html = env.get_template(template).render(**common, page=page, **context)
        (work / page).write_text(html, encoding="utf-8")

    write(INDEX, "index.html.j2", datasets=datasets, claims=claims, overall_rule=OVERALL_RULE,
          marks=MARKS, entries=_methods_once(datasets), transfer=transfer,
          transfer_csv=GENERALISATION_CSV, aggregate=aggregate)  # fmt: skip
    for view in (v for v in datasets if v.has_page):
        spec = SPECS.get(view.id)
        for column in COLUMNS:
            copy = dataclasses.replace(view, tables=[t.sorted_by(column.key) for t in view.tables])
            write(sorted_page(column.key, view.id), "track.html.j2", ds=copy, sort_column=column,
                  description=spec.description if spec else "", overall_rule=OVERALL_RULE,
                  marks=MARKS)  # fmt: skip
    for name, views in methods.items():
        write(method_page(name), "method.html.j2", name=name, views=views,
              swatch=swatches.get(name, ""), reference=scores.reference)  # fmt: skip
    for name, readme in readmes.items():
        write(readme.page, "readme.html.j2", name=name, readme=readme,
              swatch=swatches.get(name, ""))  # fmt: skip
    doc = None
    if PROTOCOL_DOC.is_file():
        doc = markdown.render(PROTOCOL_DOC.read_text(encoding="utf-8"), shift=1, drop_title=True)
    write(PROTOCOL_PAGE, "protocol.html.j2", doc=doc, coverage_points=COVERAGE_POINTS,
          tracks=track_rules())  # fmt: skip


def _methods_once(datasets: list[DatasetView]) -> list[tuple[Entry, list[str]]]:
    """Each method once, in the order of the tracks, with every track it was scored on (and,
    for a learned method, the split its weights there learned from)."""
    out: dict[str, tuple[Entry, list[str]]] = {}
    for view in datasets:
        for entry in view.entries:
            _, tracks = out.setdefault(entry.name, (entry, []))
            trained = entry_trained(entry)
            tracks.append(f"{entry.dataset} {entry.split}" + (f", {trained}" if trained else ""))
    return list(out.values())


def _colours_css(styles: dict[str, MethodStyle], swatches: dict[str, str]) -> str:
    lines = ["/* Generated by mre-bench leaderboard build: one swatch colour per method. */"]
    for name, cls in swatches.items():
        lines.append(f".{cls} {{ background: {styles[name].colour}; }}")
    return "\n".join(lines) + "\n"


def write_static(work: Path, styles: dict[str, MethodStyle], swatches: dict[str, str]) -> None:
    """The pages' style sheets and scripts into ``work/static``, with each method's colour."""
    for path in sorted(STATIC.iterdir()):
        if path.is_file():
            shutil.copyfile(path, work / "static" / path.name)
    (work / "static" / "colours.css").write_text(_colours_css(styles, swatches), encoding="utf-8")
