"""The generalisation view: every learned method's weights on every test track, against the
reference (Nearest Frontier) on the same track.

One row per learned method (manifest ``trained = true``), one column per test track: the
advertised tracks with a test split of their own (usar-v1, floorplan-v1, large-v1), then any other
dataset a learned method was scored on. A cell holds the method's mean steps over the whole track
(every episode of every condition) with its 95 % interval, its paired difference to the reference
over the same episodes with the interval the scores use for differences
(:func:`benchmark.scoring.seeds.runs_paired`: its training runs' t component too), the
difference relative to the reference's mean, and the split the weights it played there learned
from (``Entry.trained_on``), marked as the track's own (``usar-v1`` <- ``usar-v2/train``: the
same family of datasets, :func:`family`) or a transfer (``large-v1`` <- ``floorplan-v2/train``).
A track without a record says so, and which weights the method's manifest names for it.

Track-level numbers pool the track's conditions: each (condition, map) is one stratum of the
bootstrap, so every condition and map keeps its weight, in arrays of the per-condition statistics'
shape, (runs, conditions x maps, episodes per map), from the run records
(:func:`benchmark.leaderboard.letters_view.step_arrays`; a failed episode at T_max, as scored).
Where a record cannot be read, or its steps do not give the scores' means, the cell shows the mean
the scores give (each condition's mean weighted by its episodes) with no interval, and says so.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from benchmark.dataset.bundled import SHARES_TEST_OF
from benchmark.harness.records import RecordError, read_provenance
from benchmark.leaderboard.csv_tables import CSV, Cell, CsvTable
from benchmark.leaderboard.letters_view import Arrays
from benchmark.leaderboard.overview import MARKS, track_order
from benchmark.leaderboard.tables import runs_text
from benchmark.leaderboard.text import interval_text, method_page, training_kind
from benchmark.scoring.draws import full_protocol_rng
from benchmark.scoring.letters import pair_rng
from benchmark.scoring.scores import RANK_METRIC, Entry, Interval, Scores
from benchmark.scoring.seeds import runs_mean_ci, runs_paired
from benchmark.scoring.stats import Fresh

GENERALISATION_CSV = f"{CSV}/generalisation.csv"
NO_SPREAD = "1 episode per condition and map, 1 run: nothing to resample"
"""A cell's note where the bootstrap had nothing to resample (the view's rule says more)."""


# ---------------------------------------------------------------------------- the statistics


def pooled_steps(arrays: Arrays, conditions: Sequence[str]) -> np.ndarray | None:
    """float[runs, conditions x maps, episodes per map]: each condition's (runs, maps, episodes)
    steps side by side, each (condition, map) a stratum; None if one is missing or the shapes
    differ."""
    try:
        return np.concatenate([arrays[c] for c in conditions], axis=1)
    except (KeyError, ValueError):
        return None


@dataclass(frozen=True)
class TrackScore:
    """A method's steps over a whole track, and its paired difference to the reference."""

    steps: Interval
    difference: Interval | None
    """Method - reference over identical episodes (None: no reference record on the track)."""
    relative: float | None
    """The difference over the reference's mean steps."""
    exact: bool
    """Intervals from the records; False: means from the scores, no interval (low = high =
    mean)."""
    spread: bool = True
    """The bootstrap had something to resample: a stratum with several episodes, or several
    training runs. Without (large-v1: one episode per condition and map, one run) every
    interval has zero width, which is no evidence of a difference."""

    @property
    def verdict(self) -> str:
        """``better``, ``worse``, ``same`` (the interval holds 0), or empty (no interval)."""
        d = self.difference
        if d is None or not self.exact or not self.spread:
            return ""
        return "same" if d.low <= 0 <= d.high else "better" if d.mean < 0 else "worse"


def track_score(
    steps: np.ndarray, reference: np.ndarray | None, seed: int, track: str, name: str,
    reference_name: str, fresh: Fresh | None = None,
) -> TrackScore:  # fmt: skip
    """From (runs, strata, episodes) steps; each interval's generator is ``fresh()``, the
    episodes' own (:func:`benchmark.scoring.draws.full_protocol_rng`), or without it one seeded
    by the scores' seed, ``"generalisation"``, the track and the names."""
    rng = fresh() if fresh else pair_rng(seed, "generalisation", track, name)
    est = runs_mean_ci(steps, rng)
    mean = Interval(mean=est.mean, low=est.low, high=est.high)
    if reference is None or name == reference_name:
        return TrackScore(mean, None, None, True, steps.shape[0] > 1 or steps.shape[2] > 1)
    rng = fresh() if fresh else pair_rng(seed, "generalisation", track, name, reference_name)
    pr = runs_paired(steps, reference, rng, higher_is_better=False)
    d = pr.difference
    diff = Interval(mean=d.mean, low=d.low, high=d.high)
    spread = steps.shape[2] > 1 or steps.shape[0] > 1 or reference.shape[0] > 1
    relative = pr.relative if math.isfinite(pr.relative) else None
    return TrackScore(mean, diff, relative, True, spread)


def scores_mean(entry: Entry) -> float:
    """The mean steps over every episode of the entry, from its conditions' means."""
    conds = [c for c in entry.conditions if RANK_METRIC in c.metrics]
    weights = [c.episodes for c in conds]
    return float(np.average([c.metrics[RANK_METRIC].estimate.mean for c in conds],
                            weights=weights))  # fmt: skip


def approximate_score(entry: Entry, reference: Entry | None) -> TrackScore:
    """The means the scores give, without intervals (a record could not be read)."""
    mean = scores_mean(entry)
    steps = Interval(mean=mean, low=mean, high=mean)
    if reference is None or reference.name == entry.name:
        return TrackScore(steps, None, None, False)
    ref = scores_mean(reference)
    diff = Interval(mean=mean - ref, low=mean - ref, high=mean - ref)
    return TrackScore(steps, diff, (mean - ref) / ref if ref else None, False)


def score_of(entry: Entry, reference: Entry | None, arrays: dict[tuple[str, str], Arrays | None],
             seed: int) -> TrackScore:  # fmt: skip
    """The entry's :class:`TrackScore`, exact where both records give the scores' means."""
    conditions = [c.condition for c in entry.conditions]

    def steps_of(e: Entry | None) -> np.ndarray | None:
        found = None if e is None else arrays.get((e.name, e.dataset))
        pooled = None if found is None else pooled_steps(found, conditions)
        if e is None or pooled is None:
            return None
        return pooled if math.isclose(float(pooled.mean()), scores_mean(e), abs_tol=1e-9) else None

    mine, ref = steps_of(entry), steps_of(reference)
    if mine is None or (reference is not None and (ref is None or ref.shape[1:] != mine.shape[1:])):
        return approximate_score(entry, reference)
    name = reference.name if reference else ""

    def fresh() -> np.random.Generator:  # the track's episodes, as `score` would draw them
        return full_protocol_rng(entry.dataset, entry.split, conditions)

    return track_score(mine, ref, seed, entry.dataset, entry.name, name, fresh)


# ---------------------------------------------------------------------------------- the view


@dataclass
class GeneralisationCell:
    track: str
    trained_on: str
    """The split the weights played on this track learned from; empty if unknown or none."""
    kind: str
    """``own``, ``transfer`` (:func:`benchmark.leaderboard.text.training_kind`), or empty (not
    a learned method, or no weights known)."""
    score: TrackScore | None
    """None: no record of the method on this track."""
    steps: tuple[str, str] = ("", "")
    difference: tuple[str, str] | None = None
    relative: str = ""
    verdict: str = ""
    mark: str = ""
    runs: str = ""
    version: str = ""
    note: str = ""
    """Why a number is missing (no record, no reference record, no interval)."""


@dataclass
class GeneralisationRow:
    name: str
    href: str
    swatch: str
    reference: bool
    cells: list[GeneralisationCell]


@dataclass
class Generalisation:
    tracks: list[str]
    rows: list[GeneralisationRow]
    """Every learned method, by name, then the reference."""
    reference: str

    @property
    def learned(self) -> list[GeneralisationRow]:
        return [r for r in self.rows if not r.reference]


def shown_tracks(entries: Sequence[Entry]) -> list[str]:
    """The advertised tracks with a test split of their own, then any other dataset scored."""
    scored = {e.dataset for e in entries}
    return [t for t in track_order(scored) if t not in SHARES_TEST_OF or t in scored]


def manifest_split(entries: Sequence[Entry], track: str, records_root: Path) -> str | None:
    """The split the method's manifest (in the provenance of one of its records) names for
    ``track``'s weights: empty if it names none, None if no record can be read."""
    for entry in entries:
        try:
            manifest = read_provenance(records_root / entry.record).submission.manifest
        except (RecordError, OSError, ValidationError):
            continue
        return manifest.training_split(track) or ""
    return None


def _cell(track: str, entry: Entry, score: TrackScore, reference: str) -> GeneralisationCell:
    split = (entry.trained_on or "") if entry.trained else ""
    cell = GeneralisationCell(track, split, training_kind(track, split), score,
                              version=entry.version)  # fmt: skip
    cell.runs = runs_text(len(entry.training_runs))
    shown = score.exact and score.spread
    text, detail = interval_text(score.steps, RANK_METRIC)
    cell.steps = (text, detail if shown else "no interval")
    if not score.spread:
        cell.note = NO_SPREAD
    if score.difference is None:
        if entry.name != reference:
            cell.note = f"no {reference} record on {track}: no difference"
        return cell
    d_text, d_detail = interval_text(score.difference, RANK_METRIC, signed=True)
    cell.difference = (d_text, d_detail if shown else "no interval")
    cell.relative = "–" if score.relative is None else f"{100 * score.relative:+.1f} %"
    cell.verdict = score.verdict
    cell.mark = MARKS.get(score.verdict, "")
    if not score.exact:
        cell.note = "a run record could not be read: the scores' means, no interval"
    return cell


def _row(
    name: str, mine: dict[str, Entry], gen: Generalisation, swatches: dict[str, str],
    scores_of: dict[tuple[str, str], TrackScore], records_root: Path,
) -> GeneralisationRow:  # fmt: skip
    cells = []
    for track in gen.tracks:
        entry = mine.get(track)
        if entry is not None:
            cells.append(_cell(track, entry, scores_of[name, track], gen.reference))
            continue
        split = None if name == gen.reference else manifest_split(list(mine.values()), track,
                                                                  records_root)  # fmt: skip
        note = "no record" + (" (its manifest names no weights for this track)"
                              if split == "" else "")  # fmt: skip
        cells.append(GeneralisationCell(track, split or "", training_kind(track, split), None,
                                        note=note))  # fmt: skip
    return GeneralisationRow(name, method_page(name), swatches.get(name, ""),
                             name == gen.reference, cells)  # fmt: skip


def generalisation(
    scores: Scores, records_root: Path, arrays: dict[tuple[str, str], Arrays | None],
    swatches: dict[str, str],
) -> Generalisation:  # fmt: skip
    """The view from the scores' test-split entries; ``arrays`` per (method, dataset), the
    steps of its records (:func:`benchmark.leaderboard.letters_view.record_steps`)."""
    tests = {(e.name, e.dataset): e for e in scores.entries if e.split == "test"}
    learned = sorted({n for (n, _), e in tests.items() if e.trained and n != scores.reference})
    tracks = shown_tracks([e for (n, _), e in tests.items() if n in learned])
    gen = Generalisation(tracks, [], scores.reference)
    if not learned:
        return gen
    scores_of = {
        (name, track): score_of(e, tests.get((scores.reference, track)), arrays, scores.seed)
        for (name, track), e in tests.items()
        if track in tracks and (name in learned or name == scores.reference)
    }
    for name in [*learned, scores.reference]:
        mine = {t: e for (n, t), e in tests.items() if n == name}
        if mine or name != scores.reference:
            gen.rows.append(_row(name, mine, gen, swatches, scores_of, records_root))
    return gen


def _intervals(score: TrackScore | None) -> str:
    if score is None:
        return ""
    if not score.exact:
        return "none: the scores' means (a run record could not be read)"
    return "bootstrap" if score.spread else "zero width: nothing to resample"


def generalisation_csv(gen: Generalisation) -> CsvTable:
    """One line per (method, track): its steps and difference, the weights' split and kind;
    an interval only where the bootstrap gave one (column ``intervals`` says which)."""
    header = ["method", "track", "record", "trained_on", "training", "steps_mean", "steps_low",
              "steps_high", "diff_steps_mean", "diff_steps_low", "diff_steps_high", "relative",
              "vs_reference", "intervals"]  # fmt: skip
    rows: list[list[Cell]] = []
    for row in gen.rows:
        for c in row.cells:
            s = c.score
            line: list[Cell] = [row.name, c.track, "yes" if s else "no", c.trained_on, c.kind]
            for iv in (s.steps if s else None, s.difference if s else None):
                if iv is None:
                    line += [None, None, None]
                    continue
                exact = s is not None and s.exact
                line += [iv.mean, iv.low if exact else None, iv.high if exact else None]
            line += [s.relative if s else None, c.verdict, _intervals(s)]
            rows.append(line)
    return CsvTable(GENERALISATION_CSV, header, rows)
