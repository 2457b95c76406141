"""The index's ranking tables: their columns, one row per ranked method, and the copies sorted
by each column."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from benchmark.leaderboard.conditions_text import condition_words
from benchmark.leaderboard.plots import condition
from benchmark.leaderboard.text import (
    entry_trained,
    interval_text,
    method_page,
    percent,
    slug,
    sort_value,
)
from benchmark.scoring.scores import METRICS, RANK_METRIC, Entry, Ranking


@dataclass(frozen=True)
class Column:
    key: str
    label: str
    title: str
    order: str
    """``asc`` or ``desc``: the direction that puts the best first."""


def _direction(metric: str) -> str:
    return "desc" if METRICS[metric][1] else "asc"


HEADLINE = ("steps", "distance", "objective", "local_interactions", "completion")
"""The metrics of the index's tables, in column order."""

COLUMNS: tuple[Column, ...] = (
    Column("rank", "rank", "Position by mean steps, then the compact letters: methods sharing a "
           "letter are not distinguishable at 95 % (paired bootstrap)", "asc"),
    Column("method", "method", "Method name", "asc"),
    Column("runs", "runs", "Independent training runs scored (seeds): a method with several has "
           "the runs' variation in every interval; with one, intervals cover episodes only",
           "desc"),
    Column("steps", "steps", "Mean steps to full coverage (T_max if never), 95 % interval",
           _direction("steps")),
    Column("distance", "distance", "Mean team distance, 95 % interval", _direction("distance")),
    Column("objective", "objective", "Mean objective (thesis eq. 4, higher is better)",
           _direction("objective")),
    Column("local_interactions", "local interactions",
           "Mean times a pair came into range, 95 % interval", _direction("local_interactions")),
    Column("completion", "completion", "Share of episodes completed, 95 % interval",
           _direction("completion")),
    Column("diff_steps", "Δ steps vs reference",
           "Mean paired difference in steps to the reference over identical episodes", "asc"),
    Column("won", "won", "Share of episodes with strictly fewer steps than the reference",
           "desc"),
)  # fmt: skip


def runs_text(n_runs: int) -> str:
    return f"{n_runs} run{'' if n_runs == 1 else 's'}"


@dataclass
class Cell:
    key: str
    text: str
    detail: str = ""
    sort: str = ""


@dataclass
class Row:
    position: int
    rank_text: str
    letters: str
    """Its compact letters (:mod:`benchmark.scoring.letters`)."""
    tied_with: list[str]
    """The methods that share a letter with it."""
    name: str
    href: str
    swatch: str
    reference: bool
    failed: int
    cells: list[Cell]
    trained: str = ""
    """The split a learned method's weights on this track came from (:func:`entry_trained`)."""

    def value(self, key: str) -> str:
        if key == "rank":
            return str(self.position)
        if key == "method":
            return self.name
        return next(c.sort for c in self.cells if c.key == key)


@dataclass
class Table:
    id: str
    dataset: str
    condition: str
    p_comm: float | None
    episodes: int | None
    rows: list[Row]
    sort_key: str = "rank"
    sort_dir: str = "asc"
    csv: str = ""
    """The table's CSV file, relative to the site."""
    words: str = ""
    """What the condition is (:mod:`benchmark.leaderboard.conditions_text`)."""

    def sorted_by(self, key: str) -> Table:
        """A copy with its rows in the order a click on column ``key`` gives (best first)."""
        column = next(c for c in COLUMNS if c.key == key)
        sign = -1.0 if column.order == "desc" else 1.0

        def order(row: Row) -> tuple[Any, ...]:
            raw = row.value(key)
            if key == "method":
                return (0, raw, row.position)
            if raw == "":
                return (1, 0.0, row.position)  # no value: always last
            return (0, sign * float(raw), row.position)

        return Table(self.id, self.dataset, self.condition, self.p_comm, self.episodes,
                     sorted(self.rows, key=order), key, column.order, self.csv,
                     self.words)  # fmt: skip


def runs_cell(entry: Entry | None) -> Cell:
    """How many training runs the method's scores are over, and which seeds."""
    if entry is None:
        return Cell("runs", "–")
    runs = entry.training_runs
    seeds = [r for r in runs if r is not None]
    return Cell("runs", runs_text(len(runs)), seeds_text(seeds), sort_value(float(len(runs))))


def seeds_text(seeds: list[int]) -> str:
    """``seeds 0–4`` for consecutive seeds, else ``seeds 2, 10``; empty for none (the default
    weights): kept short, the column must not crowd the method's name."""
    if not seeds:
        return ""
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"seeds {seeds[0]}–{seeds[-1]}"
    return f"seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}"


def ranking_table(
    ranking: Ranking, entries: dict[tuple[str, str], Entry], swatches: dict[str, str],
    reference: str, letters: dict[str, tuple[str, ...]] | None = None,
) -> Table:  # fmt: skip
    """One ranking as a table: a row per ranked method, its cells from ``entries`` where the
    method has one on the ranking's dataset; ``letters``, its compact letters."""
    letters = letters or {}
    rows = []
    p_comm = episodes = None
    for position, rr in enumerate(ranking.rows):
        entry = entries.get((rr.name, ranking.dataset))
        cond = condition(entry, ranking.condition) if entry else None
        n_runs = len(entry.training_runs) if entry else 0
        if cond is not None:
            p_comm, episodes = cond.p_comm, cond.episodes // max(n_runs, 1)
        cells = [runs_cell(entry)]
        for metric in HEADLINE:
            if cond is None or metric not in cond.metrics:
                cells.append(Cell(metric, "–"))
                continue
            est = cond.metrics[metric].estimate
            text, detail = interval_text(est, metric)
            cells.append(Cell(metric, text, detail, sort_value(est.mean)))
        vs = (
            cond.metrics[RANK_METRIC].vs_reference if cond and RANK_METRIC in cond.metrics else None
        )
        if vs is None:
            note = "reference" if rr.name == reference else "–"
            cells += [Cell("diff_steps", note), Cell("won", "–")]
        else:
            text, detail = interval_text(vs.difference, RANK_METRIC, signed=True)
            cells.append(Cell("diff_steps", text, detail, sort_value(vs.difference.mean)))
            cells.append(Cell("won", percent(vs.won), f"tied {percent(vs.tied)}",
                              sort_value(vs.won)))  # fmt: skip
        rows.append(
            Row(position=position, rank_text=str(position + 1),
                letters="".join(letters.get(rr.name, ())),
                tied_with=[r.name for r in ranking.rows if r.name != rr.name
                           and set(letters.get(r.name, ())) & set(letters.get(rr.name, ()))],
                name=rr.name, href=method_page(rr.name) if entry else "",
                swatch=swatches.get(rr.name, ""), reference=rr.name == reference,
                failed=cond.failed if cond else 0, cells=cells, trained=entry_trained(entry))
        )  # fmt: skip
    words = condition_words(ranking.dataset, ranking.condition, p_comm).long
    return Table(f"{slug(ranking.dataset)}--{slug(ranking.condition)}", ranking.dataset,
                 ranking.condition, p_comm, episodes, rows, words=words)  # fmt: skip
