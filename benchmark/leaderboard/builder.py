"""``mre-bench leaderboard build``: a scores file and its run records in, a static site out.

The site opens from disk (``file://``), needs no server and loads nothing from the network:

- ``index.html``: first, per track (usar-v1 first), the overview of
  :mod:`benchmark.leaderboard.overview` (method x condition, significance against the reference,
  overall rank) and its held-out tables; the aggregate over every pooled task
  (:mod:`benchmark.leaderboard.aggregate`: performance profiles, probability of improvement), the
  claims panel (:mod:`benchmark.leaderboard.claims`) and the generalisation view
  (:mod:`benchmark.leaderboard.generalisation`: each learned method on every test track, against
  the reference, the track its weights trained on marked).
- ``track-<track>.html``: each condition's leader and every method's difference to it
  (:mod:`benchmark.leaderboard.leader_view`), the track's overview, per condition the ranking of
  :attr:`Scores.rankings` with its compact letters, every headline metric and its interval, the
  comparison figures and the compute each method used (:mod:`benchmark.leaderboard.compute_view`).
  A click on a column header sorts the table (``static/sort.js``); without JavaScript the same
  header is a plain link to a copy of the page sorted by that column,
  ``track-<track>-by-<column>.html``. Every table has its CSV under ``csv/``.
- ``method-<name>.html``: a method's manifest and provenance, every metric per condition with its
  interval and paired difference to the reference, steps per map, its figures and replays, and a
  link to ``readme-<name>.html``, its submission's README (with its learning curves).
- ``protocol.html``: each track's rules, the protocol (``docs/protocol.md``), the metrics and the
  statistics.

Every string that comes from a submission or a scores file reaches HTML through jinja2's
autoescaping only; the pages forbid inline scripts and remote resources (a Content Security
Policy), so even a missed escape could not run code. Submitted code runs only to replay a few
episodes for the known area of a replay, in processes of its own by default
(:class:`benchmark.harness.isolation.IsolatedRunner`), and only when its code digest is still
the one recorded and the replay reproduces the recorded trajectory; otherwise the replay shows the
approximate known area. The same scores and records always give byte-identical files.
"""

from __future__ import annotations

import multiprocessing
import os
import shutil
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

from benchmark.dataset import Dataset
from benchmark.harness.records import RecordError
from benchmark.leaderboard.aggregate import aggregate
from benchmark.leaderboard.aggregate_view import aggregate_csv, aggregate_view
from benchmark.leaderboard.claims import claim_views
from benchmark.leaderboard.compute_view import compute_rows
from benchmark.leaderboard.csv_tables import (
    CsvTable,
    claims_csv,
    compute_csv,
    entry_csvs,
    leader_csv,
    overview_csv,
    ranking_csv,
    write_csv,
)
from benchmark.leaderboard.figures import dataset_figures, method_figures
from benchmark.leaderboard.generalisation import generalisation, generalisation_csv
from benchmark.leaderboard.heldout_view import heldout_views
from benchmark.leaderboard.leader_view import leader_view
from benchmark.leaderboard.letters_view import Arrays, Letters, all_letters, record_steps
from benchmark.leaderboard.overview import overview, track_order
from benchmark.leaderboard.pages import (
    DatasetView,
    EntryView,
    entry_view,
    write_pages,
    write_static,
)
from benchmark.leaderboard.plot_style import MethodStyle, method_styles
from benchmark.leaderboard.plots import conditions_of
from benchmark.leaderboard.readmes import ReadmeView, method_readme
from benchmark.leaderboard.replays import GifJob, draw_gif, entry_replays, replay_choices
from benchmark.leaderboard.tables import COLUMNS, ranking_table
from benchmark.leaderboard.text import INDEX, PLOTS, REPLAYS, method_page, slug, sorted_page
from benchmark.scoring.heldout import HeldoutComparison
from benchmark.scoring.scores import Entry, Ranking, Scores, read_scores

__all__ = [
    "COLUMNS",
    "JOBS_PER_WORKER",
    "SITE_MARKER",
    "GifJob",
    "LeaderboardError",
    "Progress",
    "build",
    "build_from_scores",
    "draw_gifs",
    "method_page",
    "replay_choices",
    "slug",
    "sorted_page",
]  # some from the modules the build is made of, imported from here as before

HELDOUT_FILE = "heldout.json"
"""The held-out comparison, in a site built with one."""
SITE_MARKER = ".mre-bench-leaderboard"
"""A file in every built site: a folder holding it may be replaced by the next build."""

Progress = Callable[[str, int, int], None]
"""``progress(what, done, total)``, called as figures and replays are drawn."""


class LeaderboardError(Exception):
    """The site cannot be built: a bad scores file, or an output folder that is not a site."""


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
    replays_per_method: int = 0,
    *,
    isolated: bool = True,
    workers: int = 0,
    progress: Progress | None = None,
    heldout: HeldoutComparison | None = None,
) -> Path:
    """Build the site into ``out_dir`` (replaced whole); returns the path of ``index.html``.

    ``records_root`` is the folder the scores were made from: each entry's run record is
    ``records_root / entry.record``, read for its replays. ``isolated`` replays submitted code in
    processes of its own (in this process otherwise: trusted code only). ``workers`` draw the
    replays (0: one per core). ``heldout`` adds each track's held-out results beside its public
    ones (:func:`benchmark.scoring.heldout.compare`) and writes them to ``heldout.json``.
    """
    try:
        scores = read_scores(scores_path)
    except RecordError as exc:
        raise LeaderboardError(str(exc)) from None
    return build_from_scores(scores, out_dir, records_root, replays_per_method,
                             isolated=isolated, workers=workers, progress=progress,
                             heldout=heldout)  # fmt: skip


def build_from_scores(
    scores: Scores,
    out_dir: Path,
    records_root: Path,
    replays_per_method: int = 0,
    *,
    isolated: bool = True,
    workers: int = 0,
    progress: Progress | None = None,
    heldout: HeldoutComparison | None = None,
) -> Path:
    """:func:`build` from a :class:`Scores` object already in memory."""
    _check_out_dir(out_dir)
    work = out_dir.parent / f".{out_dir.name}.building"
    if work.exists():
        shutil.rmtree(work)
    try:
        _write_site(scores, work, records_root, replays_per_method, isolated, workers, progress,
                    heldout)  # fmt: skip
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    if out_dir.exists():
        shutil.rmtree(out_dir)
    work.rename(out_dir)
    return out_dir / INDEX


def _write_site(
    scores: Scores, work: Path, records_root: Path, replays_per_method: int, isolated: bool,
    workers: int, progress: Progress | None, heldout: HeldoutComparison | None = None,
) -> None:  # fmt: skip
    """Every file of the site, into the fresh folder ``work``."""
    (work / PLOTS).mkdir(parents=True)
    (work / REPLAYS).mkdir()
    (work / "static").mkdir()
    site = _Site.of(scores, replays_per_method, records_root)
    step = _Steps(progress, site.steps())
    # Figures, datasets first, then each method's own.
    datasets = [site.dataset_view(dataset, work, step) for dataset in site.datasets]
    methods, gifs = site.method_views(work, records_root, isolated, step)
    for view in datasets:
        view.heldout = heldout_views(heldout, view.id, site.swatches, set(methods),
                                     site.entry_map)  # fmt: skip
    if heldout is not None:
        (work / HELDOUT_FILE).write_text(heldout.model_dump_json(indent=1) + "\n", "utf-8")
    step.total = step.done + len(gifs)
    draw_gifs(gifs, workers, step)
    summary = aggregate(scores.rankings, site.arrays, scores.reference)
    pooled = aggregate_view(summary, site.styles, site.swatches, work) if summary else None
    claims = claim_views(site.entry_map, scores.reference)
    readmes = site.readmes(work, records_root)
    transfer = generalisation(scores, records_root, site.arrays, site.swatches)
    csvs = [*site.csvs, claims_csv(claims), *([aggregate_csv(pooled)] if pooled else [])]
    csvs += [generalisation_csv(transfer)] if transfer.rows else []
    write_csv(work, csvs)
    write_pages(work, scores, datasets, methods, site.swatches, claims, readmes, transfer, pooled)
    write_static(work, site.styles, site.swatches)
    (work / SITE_MARKER).write_text(
        "Built by `mre-bench leaderboard build`; the next build replaces this folder.\n",
        encoding="utf-8",
    )


@dataclass
class _Site:
    """The scores grouped as the site shows them: per dataset, each method with its style."""

    scores: Scores
    by_dataset: dict[str, list[Entry]]
    rankings: dict[str, list[Ranking]]
    datasets: list[str]
    styles: dict[str, MethodStyle]
    swatches: dict[str, str]
    entry_map: dict[tuple[str, str], Entry]
    choices: dict[str, list[tuple[str, int]]]
    """Per dataset, the replays of every method: :func:`replay_choices`."""
    letters: dict[tuple[str, str], Letters]
    """(dataset, condition) -> its ranking's compact letters."""
    arrays: dict[tuple[str, str], Arrays | None]
    """(name, dataset) -> the steps of its records (:func:`record_steps`)."""
    csvs: list[CsvTable]
    """The CSV files of the tables made so far."""
    records_root: Path

    @classmethod
    def of(cls, scores: Scores, replays_per_method: int, records_root: Path) -> _Site:
        by_dataset: dict[str, list[Entry]] = {}
        for entry in scores.entries:
            by_dataset.setdefault(entry.dataset, []).append(entry)
        rankings: dict[str, list[Ranking]] = {}
        for ranking in scores.rankings:
            rankings.setdefault(ranking.dataset, []).append(ranking)
        datasets = track_order(set(by_dataset) | set(rankings))
        names = sorted({e.name for e in scores.entries} | {r.name for rk in scores.rankings
                                                            for r in rk.rows})  # fmt: skip
        styles = method_styles(names)
        swatches = {name: f"sw-{slug(name)}" for name in styles}
        # One entry per (name, dataset) for the rankings: the test split's where there are
        # several (later entries overwrite earlier ones, and the test split sorts last).
        entry_map = {
            (e.name, e.dataset): e for e in sorted(scores.entries, key=lambda e: e.split == "test")
        }
        choices = {}
        for dataset in datasets:
            conditions = [c for c, _ in conditions_of(by_dataset.get(dataset, []))]
            choices[dataset] = replay_choices(conditions, replays_per_method)
        arrays = record_steps(scores, records_root)
        letters = all_letters(scores, records_root, arrays)
        return cls(scores, by_dataset, rankings, datasets, styles, swatches, entry_map, choices,
                   letters, arrays, [], records_root)  # fmt: skip

    def steps(self) -> int:
        """How much there is to draw, for the progress bar."""
        total = sum(5 for d in self.datasets if self.by_dataset.get(d))
        total += 2 * len(self.scores.entries)
        # Each replay is two steps: playing the episode again, drawing its GIF.
        return total + 2 * sum(len(self.choices[e.dataset]) for e in self.scores.entries)

    def dataset_view(self, dataset: str, work: Path, step: Callable[[str], None]) -> DatasetView:
        """A dataset's part of the index: its overview, tables and figures (drawn)."""
        rankings = self.rankings.get(dataset, [])
        entries = _plot_order(self.by_dataset.get(dataset, []), rankings)
        ref = self.scores.reference
        tables = [ranking_table(r, self.entry_map, self.swatches, ref,
                                self.letters[r.dataset, r.condition].letters)
                  for r in rankings]  # fmt: skip
        for ranking, table in zip(rankings, tables, strict=True):
            csv = ranking_csv(ranking, self.entry_map,
                              self.letters[ranking.dataset, ranking.condition].letters)  # fmt: skip
            table.csv = csv.file
            self.csvs.append(csv)
        summary = overview(dataset, slug(dataset), rankings, self.entry_map, self.letters,
                           self.swatches, ref)  # fmt: skip
        if summary.rows:
            self.csvs.append(overview_csv(summary))
        figures = dataset_figures(dataset, entries, self.styles, work, step) if entries else []
        leader = leader_view(dataset, slug(dataset), rankings, self.arrays, self.scores,
                             self.swatches)  # fmt: skip
        mine = [e for (_, d), e in self.entry_map.items() if d == dataset]
        compute = compute_rows(mine, self.records_root, self.swatches)
        self.csvs += [leader_csv(leader)] if leader.rows else []
        self.csvs += [compute_csv(dataset, compute)] if compute else []
        return DatasetView(dataset, slug(dataset), tables, figures, entries, summary, [], leader,
                           compute)  # fmt: skip

    def readmes(self, work: Path, records_root: Path) -> dict[str, ReadmeView]:
        """Each method's README page, where its submission folder has one."""
        out = {}
        for name in sorted({e.name for e in self.scores.entries}):
            mine = [e for e in self.scores.entries if e.name == name]
            view = method_readme(name, mine, records_root, work)
            if view is not None:
                out[name] = view
        return out

    def method_views(
        self, work: Path, records_root: Path, isolated: bool, step: Callable[[str], None]
    ) -> tuple[dict[str, list[EntryView]], list[GifJob]]:
        """Every method's page data, its figures drawn, and the GIFs of its replays to draw."""
        ds_cache: dict[str, Dataset | None] = {}
        methods: dict[str, list[EntryView]] = {}
        gifs: list[GifJob] = []
        for entry in sorted(self.scores.entries, key=lambda e: (e.name, e.dataset, e.split)):
            view = entry_view(entry, self.scores)
            metrics_csv, per_map_csv = entry_csvs(entry, view.csv_base)
            self.csvs += [metrics_csv, per_map_csv]
            view.figures.extend(method_figures(entry, self.styles[entry.name], work, step))
            view.replays, view.replay_note = entry_replays(
                entry, records_root, self.choices.get(entry.dataset, []), work, ds_cache,
                isolated, step, gifs,
            )  # fmt: skip
            methods.setdefault(entry.name, []).append(view)
        return methods, gifs


class _Steps:
    """``step(what)``: one more step of the build done, told to ``progress``."""

    def __init__(self, progress: Progress | None, total: int) -> None:
        self.progress = progress
        self.done = 0
        self.total = total

    def __call__(self, what: str) -> None:
        self.done += 1
        if self.progress is not None:
            self.progress(what, self.done, self.total)


def _plot_order(entries: list[Entry], rankings: list[Ranking]) -> list[Entry]:
    """A dataset's entries in the order of its first ranking (best first), the rest after."""
    order = {r.name: i for i, r in enumerate(rankings[0].rows)} if rankings else {}
    return sorted(entries, key=lambda e: (order.get(e.name, len(order)), e.name, e.split))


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
