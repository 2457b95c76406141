"""``mre-bench leaderboard build``: a scores file and its run records in, a static site out.

The site opens from disk (``file://``), needs no server and loads nothing from the network:

- ``index.html``: per dataset and condition, the ranking of :attr:`Scores.rankings` with every
  headline metric and its interval, and the comparison figures. A click on a column header sorts
  the table (``static/sort.js``); without JavaScript the same header is a plain link to a copy of
  the page sorted by that column, ``index-by-<column>.html``.
- ``method-<name>.html``: a method's manifest and provenance, every metric per condition with its
  interval and paired difference to the reference, steps per map, its figures and replays.
- ``protocol.html``: the protocol (``docs/protocol.md``), the metrics and the statistics.

Every string that comes from a submission or a scores file reaches HTML through jinja2's
autoescaping only; the pages forbid inline scripts and remote resources (a Content Security
Policy), so even a missed escape could not run code. Submitted code runs only to replay a few
episodes for the known area of a replay, in processes of its own by default
(:class:`benchmark.harness.isolation.IsolatedRunner`), and only when its code digest is still
the one recorded and the replay reproduces the recorded trajectory; otherwise the replay shows the
approximate known area. The same scores and records always give byte-identical files.
"""

from __future__ import annotations

import dataclasses
import hashlib
import multiprocessing
import os
import re
import shutil
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from jinja2 import Environment, FileSystemLoader, StrictUndefined
from pydantic import ValidationError

from benchmark import PACKAGE_ROOT
from benchmark.dataset import Dataset, DatasetError, load_dataset
from benchmark.harness.records import (
    EpisodeLine,
    Provenance,
    RecordError,
    read_episodes,
    read_provenance,
)
from benchmark.leaderboard import markdown, plots
from benchmark.scoring.scores import (
    COVERAGE_POINTS,
    METRICS,
    RANK_METRIC,
    ConditionScores,
    Entry,
    Interval,
    Ranking,
    Scores,
    read_scores,
)
from benchmark.scoring.stats import N_BOOTSTRAP
from benchmark.sim.schedule import EpisodeKey
from benchmark.sim.trajectory import Trajectory, TrajectoryFormatError

HERE = Path(__file__).resolve().parent
TEMPLATES = HERE / "templates"
STATIC = HERE / "static"
PROTOCOL_DOC = PACKAGE_ROOT / "docs" / "protocol.md"
SITE_MARKER = ".mre-bench-leaderboard"
"""A file in every built site: a folder holding it may be replaced by the next build."""
INDEX = "index.html"
PROTOCOL_PAGE = "protocol.html"
PLOTS = "plots"
REPLAYS = "replays"
REPLAY_MAX_FRAMES = 80
REPLAY_FPS = 8

Progress = Callable[[str, int, int], None]
"""``progress(what, done, total)``, called as figures and replays are drawn."""


class LeaderboardError(Exception):
    """The site cannot be built: a bad scores file, or an output folder that is not a site."""


# ----------------------------------------------------------------------------------- names


def slug(text: str) -> str:
    """A safe file-name or id fragment: lowercase letters, digits, ``_`` and ``-``.

    Text that is not already of that form gets a digest suffix, so two names never share a slug.
    """
    clean = re.sub(r"[^a-z0-9_-]+", "_", text.lower()).strip("_-")[:64]
    if clean != text or not clean:
        clean = f"{clean or 'x'}-{hashlib.sha256(text.encode()).hexdigest()[:8]}"
    return clean


def method_page(name: str) -> str:
    return f"method-{slug(name)}.html"


def sorted_page(key: str) -> str:
    return INDEX if key == "rank" else f"index-by-{key}.html"


def web_link(value: str | None) -> dict[str, str] | None:
    """``{"text", "url"}`` of a manifest field; ``url`` only for a plain http(s) address."""
    if value is None:
        return None
    text = value.strip()
    url = text if re.fullmatch(r"https?://[^\s<>\"'`]+", text) else ""
    return {"text": value, "url": url}


# ------------------------------------------------------------------------------ formatting


DIGITS = {"objective": 0, "completion": 0}
"""Decimals shown per metric (1 where not listed); completion is shown in percent."""


def _num(value: float, metric: str, signed: bool = False) -> str:
    scale = 100.0 if metric == "completion" else 1.0
    digits = DIGITS.get(metric, 1)
    v = value * scale
    if abs(v) < 0.5 * 10.0**-digits:
        v = 0.0  # no "-0.0"
    text = f"{v:+.{digits}f}" if signed else f"{v:.{digits}f}"
    return f"{text} %" if metric == "completion" else text


def interval_text(iv: Interval, metric: str, signed: bool = False) -> tuple[str, str]:
    """(mean, "[low, high]") as shown."""
    low, high = _num(iv.low, metric, signed), _num(iv.high, metric, signed)
    if metric == "completion":
        low, high = low.removesuffix(" %"), high.removesuffix(" %")
    return _num(iv.mean, metric, signed), f"[{low}, {high}]"


def _percent(share: float) -> str:
    return f"{100 * share:.0f} %"


def _sort_value(value: float | None) -> str:
    return "" if value is None else repr(float(value))


# ------------------------------------------------------------------------------ the tables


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
    Column("rank", "rank", "Rank by mean steps; '=' shares the rank of the row above", "asc"),
    Column("method", "method", "Method name", "asc"),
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
    name: str
    href: str
    swatch: str
    reference: bool
    failed: int
    cells: list[Cell]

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
                     sorted(self.rows, key=order), key, column.order)  # fmt: skip


def _ranking_table(
    ranking: Ranking, entries: dict[tuple[str, str], Entry], swatches: dict[str, str],
    reference: str,
) -> Table:  # fmt: skip
    rows = []
    p_comm = episodes = None
    for position, rr in enumerate(ranking.rows):
        entry = entries.get((rr.name, ranking.dataset))
        cond = _condition(entry, ranking.condition) if entry else None
        if cond is not None:
            p_comm, episodes = cond.p_comm, cond.episodes
        cells = []
        for metric in HEADLINE:
            if cond is None or metric not in cond.metrics:
                cells.append(Cell(metric, "–"))
                continue
            est = cond.metrics[metric].estimate
            text, detail = interval_text(est, metric)
            cells.append(Cell(metric, text, detail, _sort_value(est.mean)))
        vs = (
            cond.metrics[RANK_METRIC].vs_reference if cond and RANK_METRIC in cond.metrics else None
        )
        if vs is None:
            note = "reference" if rr.name == reference else "–"
            cells += [Cell("diff_steps", note), Cell("won", "–")]
        else:
            text, detail = interval_text(vs.difference, RANK_METRIC, signed=True)
            cells.append(Cell("diff_steps", text, detail, _sort_value(vs.difference.mean)))
            cells.append(Cell("won", _percent(vs.won), f"tied {_percent(vs.tied)}",
                              _sort_value(vs.won)))  # fmt: skip
        rows.append(
            Row(position=position, rank_text=f"{'=' if rr.tied_with_previous else ''}{rr.rank}",
                name=rr.name, href=method_page(rr.name) if entry else "",
                swatch=swatches.get(rr.name, ""), reference=rr.name == reference,
                failed=cond.failed if cond else 0, cells=cells)
        )  # fmt: skip
    return Table(f"{slug(ranking.dataset)}--{slug(ranking.condition)}", ranking.dataset,
                 ranking.condition, p_comm, episodes, rows)  # fmt: skip


def _condition(entry: Entry, name: str) -> ConditionScores | None:
    return next((c for c in entry.conditions if c.condition == name), None)


@dataclass
class DatasetView:
    id: str
    anchor: str
    tables: list[Table]
    figures: list[FigureView]
    entries: list[Entry]


# ------------------------------------------------------------------------------ the figures


FIGURE_SCALE = 1.3
"""CSS pixels per figure pixel (96 per inch): figures are drawn at paper size, shown larger."""


@dataclass
class FigureView:
    file: str
    title: str
    caption: str
    size: tuple[float, float]
    """Inches, as drawn."""

    @property
    def width(self) -> int:
        return round(self.size[0] * 96 * FIGURE_SCALE)

    @property
    def height(self) -> int:
        return round(self.size[1] * 96 * FIGURE_SCALE)


def _dataset_figures(
    dataset: str, entries: list[Entry], styles: dict[str, plots.MethodStyle], plot_dir: Path,
    step: Callable[[str], None],
) -> list[FigureView]:  # fmt: skip
    base = slug(dataset)
    directions = {m: "higher" if up else "lower" for m, (_, up, _) in METRICS.items()}
    views = []

    def figure(
        name: str, title: str, caption: str, draw: Callable[[Path], tuple[float, float]]
    ) -> None:
        step(f"figure {name} ({dataset})")
        file = f"{PLOTS}/{base}-{name}.svg"
        views.append(FigureView(file, title, caption, draw(plot_dir / Path(file).name)))

    figure(
        "steps-distance", "Steps and distance per condition",
        "Mean steps to full coverage (T_max where never reached) and mean team distance per "
        "condition, with 95 % intervals; lower is better (the thesis' figure 17).",
        lambda p: plots.metric_bars(entries, ["steps", "distance"], styles, p, directions),
    )  # fmt: skip
    figure(
        "local-interactions", "Local interactions per condition",
        "Mean number of times a pair of robots came into communication range, with 95 % "
        "intervals (the thesis' figure 21).",
        lambda p: plots.metric_bars(entries, ["local_interactions"], styles, p, directions),
    )  # fmt: skip
    figure(
        "objective", "Objective per condition",
        "Mean objective (the thesis' equation 4: coverage per team distance, summed over 9000 "
        "points of the episode), with 95 % intervals; higher is better (the thesis' figure 22).",
        lambda p: plots.metric_bars(entries, ["objective"], styles, p, directions),
    )  # fmt: skip
    figure(
        "coverage", "Coverage against team distance",
        "Mean coverage reached by each team distance, one panel per condition, with a 95 % "
        "stratified bootstrap band; after its episode ends a team keeps its last coverage (the "
        "thesis' figure 23).",
        lambda p: plots.coverage_by_distance(entries, styles, p),
    )  # fmt: skip
    figure(
        "degradation", "Degradation as communication fails",
        "Each metric relative to its value in the condition with the least communication "
        "failure, as p_comm grows; bars are that condition's 95 % interval divided by the same "
        "value. A method whose value there is 0 has no ratio and is not drawn in that panel.",
        lambda p: plots.degradation(entries, styles, p),
    )  # fmt: skip
    return views


# ------------------------------------------------------------------------------ the replays


@dataclass
class ReplayView:
    file: str
    episode: str
    """Which episode: ``split/map/condition/start/replicate``."""
    caption: str
    exact: bool
    note: str


def replay_choices(conditions: Sequence[str], count: int) -> list[tuple[str, int]]:
    """(condition, ordinal of the map) of ``count`` replays, identical for every method.

    Conditions spread evenly over the dataset's list (two of comm-100, comm-80, comm-50, comm-0
    are comm-100 and comm-50), on the first map; past one per condition, the next maps.
    """
    n = len(conditions)
    if n == 0 or count <= 0:
        return []
    if count <= n:
        return [(conditions[i * n // count], 0) for i in range(count)]
    return [(conditions[i % n], i // n) for i in range(count)]


class _Replayer:
    """Plays recorded episodes again, for exact known areas; one per entry, closed after."""

    def __init__(self, provenance: Provenance, isolated: bool) -> None:
        from benchmark.harness.records import code_digest
        from benchmark.harness.submission import SubmissionError, load_submission, read_manifest
        from benchmark.harness.verify import resolve_submission

        self.problem = ""
        self.runner: Any = None
        self.factory: Any = None
        try:
            folder = resolve_submission(provenance, None)
            manifest = read_manifest(folder)
            if code_digest(folder) != provenance.submission.code_sha256:
                self.problem = "the submission's code changed since the run"
            elif isolated:
                from benchmark.harness.isolation import IsolatedRunner

                memory = provenance.options.memory_mb
                self.runner = IsolatedRunner(
                    folder, manifest.entry_point, provenance.options.decision_timeout,
                    memory << 20 if memory else 4 << 30,
                )  # fmt: skip
            else:
                self.factory = load_submission(folder).factory
        except (SubmissionError, OSError) as exc:
            self.problem = f"the submission cannot be loaded ({exc})"

    def known_frames(self, ds: Dataset, key: EpisodeKey, line: EpisodeLine) -> np.ndarray | None:
        if self.problem:
            return None
        try:
            spec = ds.episode(key)
            if self.runner is not None:
                result = self.runner.run(spec, record_maps=True)
            else:
                from benchmark.sim.episode import run_episode

                result = run_episode(self.factory, spec, record_maps=True)
        except Exception as exc:  # a replay is a nicety: the recorded trajectory is the truth
            self.problem = f"replaying it raised {exc!r}"
            return None
        if result.trajectory.digest() != line.trajectory_sha256:
            self.problem = "replaying it did not reproduce the recorded trajectory"
            return None
        return result.known_frames

    def close(self) -> None:
        if self.runner is not None:
            self.runner.close()


@dataclass(frozen=True, eq=False)
class GifJob:
    """One replay to draw: what :func:`benchmark.render.save_episode_gif` needs."""

    grid: np.ndarray
    trajectory: Trajectory
    path: Path
    known_frames: np.ndarray | None
    label: str


def draw_gif(job: GifJob) -> None:
    from benchmark.render import save_episode_gif

    save_episode_gif(job.grid, job.trajectory, job.path, fps=REPLAY_FPS,
                     max_frames=REPLAY_MAX_FRAMES, known_frames=job.known_frames)  # fmt: skip


JOBS_PER_WORKER = 3
"""A process draws at least this many replays, or starting it (a second or so) is not worth it."""


def draw_gifs(jobs: Sequence[GifJob], workers: int, step: Callable[[str], None]) -> None:
    """Draw every replay, on up to ``workers`` processes (0: one per core; 1: in this one).

    Each file depends only on its job, so the result is the same however many draw them.
    """
    n = min(workers or os.cpu_count() or 1, len(jobs) // JOBS_PER_WORKER)
    left = list(jobs)
    if n > 1:
        try:
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(n, mp_context=ctx) as pool:
                futures = {pool.submit(draw_gif, job): job for job in jobs}
                for future in as_completed(futures):
                    future.result()
                    left.remove(futures[future])
                    step(f"replay {futures[future].label}")
        except BrokenProcessPool:
            pass  # no worker could start (e.g. __main__ cannot be re-imported): draw them here
    for job in left:
        draw_gif(job)
        step(f"replay {job.label}")


def _replays(
    entry: Entry, records_root: Path, choices: list[tuple[str, int]], out: Path,
    datasets: dict[str, Dataset | None], isolated: bool, step: Callable[[str], None],
    gifs: list[GifJob],
) -> tuple[list[ReplayView], str]:  # fmt: skip
    """The replays of the chosen episodes of one entry (their GIFs appended to ``gifs``, to be
    drawn), and a note if none could be made."""
    if not choices:
        return [], ""
    folder = records_root / entry.record
    try:
        provenance = read_provenance(folder)
        lines, _ = read_episodes(folder)
    except (RecordError, OSError, ValidationError) as exc:
        return [], f"No replays: the run record cannot be read ({exc})."
    ds = _dataset(datasets, entry.dataset)
    if ds is None or ds.manifest_sha256() != entry.dataset_manifest_sha256:
        return [], f"No replays: dataset {entry.dataset} is not the one these scores were made on."
    maps = sorted({line.map for line in lines})
    views: list[ReplayView] = []
    replayer = _Replayer(provenance, isolated)
    try:
        for condition, ordinal in choices:
            step(f"replaying {entry.name} {condition}")
            line = next(
                (ln for ln in lines if ordinal < len(maps) and ln.map == maps[ordinal]
                 and ln.condition == condition), None,
            )  # fmt: skip
            if line is None:
                continue
            try:
                traj = Trajectory.from_compact(line.trajectory.model_dump())
                key = EpisodeKey(line.split, line.map, ds.condition_index(line.condition),
                                 ds.start_index(line.start), line.replicate)  # fmt: skip
                grid = ds.map(line.split, line.map)
            except (TrajectoryFormatError, DatasetError):
                continue
            frames = replayer.known_frames(ds, key, line)
            name = (f"{REPLAYS}/{slug(entry.name)}-{slug(entry.dataset)}-{slug(line.condition)}"
                    f"-m{line.map}-{slug(line.start)}-r{line.replicate}.gif")  # fmt: skip
            gifs.append(GifJob(grid, traj, out / name, frames, f"{entry.name} {line.condition}"))
            m = line.metrics
            status = "completed" if m.completed else "not completed"
            caption = (f"{line.condition}, {line.split} map {line.map}, start {line.start}, "
                       f"replicate {line.replicate}: {m.steps} steps, {status}, team distance "
                       f"{m.distance:.1f}, {m.local_interactions} local interactions")  # fmt: skip
            if line.error:
                caption += f"; the episode failed: {line.error}"
            note = (
                "Known area exact (the episode replayed identically)." if frames is not None
                else "Known area approximate: line of sight from the recorded positions, scan "
                f"failures not shown ({replayer.problem})."
            )  # fmt: skip
            episode = "/".join(map(str, line.key))
            views.append(ReplayView(name, episode, caption, frames is not None, note))
    finally:
        replayer.close()
    return views, ""


def _dataset(cache: dict[str, Dataset | None], name: str) -> Dataset | None:
    if name not in cache:
        try:
            cache[name] = load_dataset(name)
        except DatasetError:
            cache[name] = None
    return cache[name]


# ------------------------------------------------------------------------------- the pages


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
        relative, _percent(vs.won), _percent(vs.tied), vs.distinguishable,
    )  # fmt: skip


def _entry_view(entry: Entry, scores: Scores) -> EntryView:
    conditions = [ConditionView(c.condition, c.p_comm, c.episodes, c.failed)
                  for c in entry.conditions]  # fmt: skip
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
            values.append(_num(pm[i], RANK_METRIC) if i < len(pm) else "–")
        per_map.append((i, values))
    return EntryView(
        entry=entry, anchor=f"{slug(entry.dataset)}--{slug(entry.split)}",
        paper=web_link(entry.paper), code=web_link(entry.code), conditions=conditions,
        metrics=metrics, paired=any(c and c.difference for m in metrics for c in m.cells),
        per_map=per_map, figures=[],
    )  # fmt: skip


def _environment() -> Environment:
    env = Environment(
        loader=FileSystemLoader(TEMPLATES),
        autoescape=True,  # every template, whatever its name
        undefined=StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )
    env.globals.update(COLUMNS=COLUMNS, sorted_page=sorted_page, method_page=method_page, slug=slug)
    return env


def _colours_css(styles: dict[str, plots.MethodStyle], swatches: dict[str, str]) -> str:
    lines = ["/* Generated by mre-bench leaderboard build: one swatch colour per method. */"]
    for name, cls in swatches.items():
        lines.append(f".{cls} {{ background: {styles[name].colour}; }}")
    return "\n".join(lines) + "\n"


def _check_out_dir(out_dir: Path) -> None:
    if out_dir.exists():
        if not out_dir.is_dir():
            raise LeaderboardError(f"{out_dir}: exists and is not a folder")
        if any(out_dir.iterdir()) and not (out_dir / SITE_MARKER).is_file():
            raise LeaderboardError(
                f"{out_dir}: not empty and not a site built here (no {SITE_MARKER}); "
                "choose another --out or empty it"
            )


def build(
    scores_path: Path,
    out_dir: Path,
    records_root: Path,
    replays_per_method: int = 2,
    *,
    isolated: bool = True,
    workers: int = 0,
    progress: Progress | None = None,
) -> Path:
    """Build the site into ``out_dir`` (replaced whole); returns the path of ``index.html``.

    ``records_root`` is the folder the scores were made from: each entry's run record is
    ``records_root / entry.record``, read for its replays. ``isolated`` replays submitted code in
    processes of its own (in this process otherwise: trusted code only). ``workers`` draw the
    replays (0: one per core).
    """
    try:
        scores = read_scores(scores_path)
    except RecordError as exc:
        raise LeaderboardError(str(exc)) from None
    return build_from_scores(scores, out_dir, records_root, replays_per_method,
                             isolated=isolated, workers=workers, progress=progress)  # fmt: skip


def build_from_scores(
    scores: Scores,
    out_dir: Path,
    records_root: Path,
    replays_per_method: int = 2,
    *,
    isolated: bool = True,
    workers: int = 0,
    progress: Progress | None = None,
) -> Path:
    """:func:`build` from a :class:`Scores` object already in memory."""
    _check_out_dir(out_dir)
    work = out_dir.parent / f".{out_dir.name}.building"
    if work.exists():
        shutil.rmtree(work)
    try:
        _write_site(scores, work, records_root, replays_per_method, isolated, workers, progress)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    if out_dir.exists():
        shutil.rmtree(out_dir)
    work.rename(out_dir)
    return out_dir / INDEX


def _write_site(
    scores: Scores, work: Path, records_root: Path, replays_per_method: int, isolated: bool,
    workers: int, progress: Progress | None,
) -> None:  # fmt: skip
    """Every file of the site, into the fresh folder ``work``."""
    (work / PLOTS).mkdir(parents=True)
    (work / REPLAYS).mkdir()
    (work / "static").mkdir()

    by_dataset: dict[str, list[Entry]] = {}
    for entry in scores.entries:
        by_dataset.setdefault(entry.dataset, []).append(entry)
    rankings: dict[str, list[Ranking]] = {}
    for ranking in scores.rankings:
        rankings.setdefault(ranking.dataset, []).append(ranking)
    datasets = sorted(set(by_dataset) | set(rankings))
    names = sorted({e.name for e in scores.entries} | {r.name for rk in scores.rankings
                                                        for r in rk.rows})  # fmt: skip
    styles = plots.method_styles(names, scores.reference)
    swatches = {name: f"swatch-{i}" for i, name in enumerate(styles)}
    # One entry per (name, dataset) for the rankings: the test split's where there are several
    # (later entries overwrite earlier ones, and the test split sorts last).
    entry_map = {
        (e.name, e.dataset): e for e in sorted(scores.entries, key=lambda e: e.split == "test")
    }

    # How much there is to draw, for the progress bar.
    choices_by_dataset = {}
    for dataset in datasets:
        conditions = [c for c, _ in plots.conditions_of(by_dataset.get(dataset, []))]
        choices_by_dataset[dataset] = replay_choices(conditions, replays_per_method)
    # Each replay is two steps: playing the episode again, drawing its GIF.
    total = sum(5 for d in datasets if by_dataset.get(d)) + 2 * len(scores.entries)
    total += 2 * sum(len(choices_by_dataset[e.dataset]) for e in scores.entries)
    done, todo = [0], [total]

    def step(what: str) -> None:
        done[0] += 1
        if progress is not None:
            progress(what, done[0], todo[0])

    # Figures, datasets first, then each method's own.
    dataset_views = []
    for dataset in datasets:
        entries = _plot_order(by_dataset.get(dataset, []), rankings.get(dataset, []))
        tables = [_ranking_table(r, entry_map, swatches, scores.reference)
                  for r in rankings.get(dataset, [])]  # fmt: skip
        figures = (_dataset_figures(dataset, entries, styles, work / PLOTS, step)
                   if entries else [])  # fmt: skip
        dataset_views.append(DatasetView(dataset, slug(dataset), tables, figures, entries))

    ds_cache: dict[str, Dataset | None] = {}
    methods: dict[str, list[EntryView]] = {}
    gifs: list[GifJob] = []
    for entry in sorted(scores.entries, key=lambda e: (e.name, e.dataset, e.split)):
        view = _entry_view(entry, scores)
        base = f"{PLOTS}/{slug(entry.name)}-{slug(entry.dataset)}-{slug(entry.split)}"
        step(f"figures of {entry.name}")
        size = plots.method_coverage(entry, styles[entry.name], work / f"{base}-coverage.svg")
        view.figures.append(FigureView(
            f"{base}-coverage.svg", "Coverage against team distance",
            "Mean coverage reached by each team distance in every condition, with 95 % bands.",
            size,
        ))  # fmt: skip
        step(f"figures of {entry.name}")
        size = plots.method_per_map(entry, styles[entry.name], work / f"{base}-per-map.svg")
        view.figures.append(FigureView(
            f"{base}-per-map.svg", "Steps per map",
            "Mean steps to full coverage on each map (over its starts and replicates), one "
            "marker per condition.",
            size,
        ))  # fmt: skip
        view.replays, view.replay_note = _replays(
            entry, records_root, choices_by_dataset.get(entry.dataset, []), work, ds_cache,
            isolated, step, gifs,
        )  # fmt: skip
        methods.setdefault(entry.name, []).append(view)
    todo[0] = done[0] + len(gifs)
    draw_gifs(gifs, workers, step)

    env = _environment()
    common = {
        "scores": scores,
        "methods": sorted(methods),
        "swatches": swatches,
        "n_bootstrap": N_BOOTSTRAP,
        "rank_metric": RANK_METRIC,
    }

    def write(page: str, template: str, **context: Any) -> None:
        html = env.get_template(template).render(**common, page=page, **context)
        (work / page).write_text(html, encoding="utf-8")

    for column in COLUMNS:
        page = sorted_page(column.key)
        copies = [
            dataclasses.replace(v, tables=[t.sorted_by(column.key) for t in v.tables])
            for v in dataset_views
        ]
        write(page, "index.html.j2", datasets=copies, sort_column=column)
    for name, views in methods.items():
        write(method_page(name), "method.html.j2", name=name, views=views,
              swatch=swatches.get(name, ""), reference=scores.reference)  # fmt: skip
    doc = None
    if PROTOCOL_DOC.is_file():
        doc = markdown.render(PROTOCOL_DOC.read_text(encoding="utf-8"), shift=1, drop_title=True)
    write(PROTOCOL_PAGE, "protocol.html.j2", doc=doc, coverage_points=COVERAGE_POINTS)

    for path in sorted(STATIC.iterdir()):
        if path.is_file():
            shutil.copyfile(path, work / "static" / path.name)
    (work / "static" / "colours.css").write_text(_colours_css(styles, swatches), encoding="utf-8")
    (work / SITE_MARKER).write_text(
        "Built by `mre-bench leaderboard build`; the next build replaces this folder.\n",
        encoding="utf-8",
    )


def _plot_order(entries: list[Entry], rankings: list[Ranking]) -> list[Entry]:
    """A dataset's entries in the order of its first ranking (best first), the rest after."""
    order = {r.name: i for i, r in enumerate(rankings[0].rows)} if rankings else {}
    return sorted(entries, key=lambda e: (order.get(e.name, len(order)), e.name, e.split))
