"""Every table of the site as a CSV file under ``csv/``, linked beside the table it holds.

Numbers are written in full (``repr`` of the float), intervals as two columns. A text cell that a
spreadsheet would read as a formula (starting with ``=``, ``+``, ``-``, ``@``, a tab or a carriage
return) is prefixed with ``'``, so a method's name can never run in the reader's spreadsheet.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from benchmark.leaderboard.claims import ClaimView
from benchmark.leaderboard.compute_view import ComputeRow
from benchmark.leaderboard.leader_view import LeaderView
from benchmark.leaderboard.overview import Overview
from benchmark.leaderboard.text import slug
from benchmark.scoring.scores import Entry, Ranking

CSV = "csv"
Cell = str | int | float | None


@dataclass
class CsvTable:
    file: str
    """Relative to the site folder: ``csv/<name>.csv``."""
    header: list[str]
    rows: list[list[Cell]]


def _text(value: Cell) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    text = str(value)
    return "'" + text if text[:1] in ("=", "+", "-", "@", "\t", "\r") else text


def write_csv(work: Path, tables: Sequence[CsvTable]) -> None:
    (work / CSV).mkdir(exist_ok=True)
    for table in tables:
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(table.header)
        writer.writerows([_text(v) for v in row] for row in table.rows)
        (work / table.file).write_text(out.getvalue(), encoding="utf-8")


def ranking_csv(ranking: Ranking, entries: dict[tuple[str, str], Entry],
                letters: dict[str, tuple[str, ...]]) -> CsvTable:  # fmt: skip
    """One condition's ranking, every headline metric with its interval."""
    metrics = ("steps", "distance", "objective", "local_interactions", "completion")
    header = ["position", "letters", "method"]
    header += [f"{m}_{part}" for m in metrics for part in ("mean", "low", "high")]
    header += ["diff_steps_mean", "diff_steps_low", "diff_steps_high", "won", "tied", "failed"]
    header += ["runs", "trained_on"]
    rows: list[list[Cell]] = []
    for position, rr in enumerate(ranking.rows, start=1):
        entry = entries.get((rr.name, ranking.dataset))
        cond = next((c for c in entry.conditions if c.condition == ranking.condition), None) \
            if entry else None  # fmt: skip
        row: list[Cell] = [position, "".join(letters.get(rr.name, ())), rr.name]
        for m in metrics:
            est = cond.metrics[m].estimate if cond and m in cond.metrics else None
            row += [est.mean, est.low, est.high] if est else [None] * 3
        vs = cond.metrics["steps"].vs_reference if cond and "steps" in cond.metrics else None
        d = vs.difference if vs else None
        row += [d.mean, d.low, d.high, vs.won, vs.tied] if vs and d else [None] * 5
        runs = len(entry.training_runs) if entry else None
        trained = entry.trained_on if entry and entry.trained else None
        rows.append([*row, cond.failed if cond else None, runs, trained])
    return CsvTable(f"{CSV}/{slug(ranking.dataset)}--{slug(ranking.condition)}.csv", header, rows)


def overview_csv(view: Overview) -> CsvTable:
    """A track's overview: overall rank, then each condition's mean steps and verdict."""
    header = ["position", "method", "mean_rank", "mean_normalised_steps", "trained_on"]
    for c, _ in view.conditions:
        header += [f"{c}_steps", f"{c}_low", f"{c}_high", f"{c}_vs_reference", f"{c}_letters"]
    rows: list[list[Cell]] = []
    for r in view.rows:
        row: list[Cell] = [r.position, r.name, r.mean_rank, r.normalised, r.trained_on]
        for cell in r.cells:
            if cell is None:
                row += [None] * 5
                continue
            iv = cell.interval
            row += [iv.mean, iv.low, iv.high, cell.verdict, cell.letters]
        rows.append(row)
    return CsvTable(f"{CSV}/{slug(view.track)}-overview.csv", header, rows)


def claims_csv(views: Sequence[ClaimView]) -> CsvTable:
    header = ["claim", "method", "dataset", "condition", "condition_words", "claimed_relative",
              "diff_steps_mean", "diff_steps_low", "diff_steps_high", "relative", "relative_low",
              "relative_high", "state", "answer"]  # fmt: skip
    rows: list[list[Cell]] = []
    for v in views:
        c = v.claim
        for r in v.rows:
            d = r.interval
            rows.append([c.id, c.method, c.dataset, r.condition, r.words, c.claimed, d.mean,
                         d.low, d.high, r.relative_value, r.relative_low, r.relative_high, r.state,
                         r.answer])  # fmt: skip
    return CsvTable(f"{CSV}/claims.csv", header, rows)


def entry_csvs(entry: Entry, base: str) -> tuple[CsvTable, CsvTable]:
    """A method's page: every metric per condition, and steps per map."""
    header = ["condition", "metric", "mean", "low", "high", "diff_mean", "diff_low", "diff_high",
              "relative", "won", "tied"]  # fmt: skip
    rows: list[list[Cell]] = []
    for cond in entry.conditions:
        for name, score in cond.metrics.items():
            e, vs = score.estimate, score.vs_reference
            paired = ([vs.difference.mean, vs.difference.low, vs.difference.high, vs.relative,
                       vs.won, vs.tied] if vs else [None] * 6)  # fmt: skip
            rows.append([cond.condition, name, e.mean, e.low, e.high, *paired])
    metrics = CsvTable(f"{CSV}/{base}-metrics.csv", header, rows)
    per_map: list[list[Cell]] = [
        [cond.condition, i, value]
        for cond in entry.conditions if "steps" in cond.metrics
        for i, value in enumerate(cond.metrics["steps"].per_map)
    ]  # fmt: skip
    return metrics, CsvTable(f"{CSV}/{base}-per-map.csv", ["condition", "map", "mean_steps"],
                             per_map)  # fmt: skip


def leader_csv(view: LeaderView) -> CsvTable:
    """A track's differences to each condition's leader."""
    header = ["method", "condition", "leader", "diff_steps_mean", "diff_steps_low",
              "diff_steps_high", "distinguishable"]  # fmt: skip
    rows: list[list[Cell]] = []
    for row in view.rows:
        for w, (lead, _), cell in zip(view.words, view.leaders, row.cells, strict=True):
            if cell is None:
                continue
            iv = cell.interval
            mean = 0.0 if cell.leader else (iv.mean if iv else None)
            rows.append([row.name, w.name, lead, mean,
                         iv.low if iv else None, iv.high if iv else None,
                         str(cell.distinguishable).lower()])  # fmt: skip
    return CsvTable(f"{CSV}/{slug(view.track)}-leader.csv", header, rows)


def compute_csv(track: str, rows: Sequence[ComputeRow]) -> CsvTable:
    """A track's compute table."""
    header = ["method", "runs", "episodes", "wall_s_mean", "wall_median", "wall_total", "cpu",
              "machines"]  # fmt: skip
    out: list[list[Cell]] = [[r.name, r.runs, r.episodes, r.mean_s, r.wall_median, r.wall_total,
                              r.cpu, r.machines] for r in rows]  # fmt: skip
    return CsvTable(f"{CSV}/{slug(track)}-compute.csv", header, out)
