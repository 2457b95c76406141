"""A method's replays: which episodes are shown, playing them again for their exact known area,
and the GIF each one becomes."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from benchmark.dataset import Dataset, DatasetError, load_dataset
from benchmark.harness.records import (
    EpisodeLine,
    Provenance,
    RecordError,
    read_episodes,
    read_provenance,
)
from benchmark.leaderboard.text import REPLAYS, slug
from benchmark.scoring.scores import Entry
from benchmark.sim.schedule import EpisodeKey
from benchmark.sim.trajectory import Trajectory, TrajectoryFormatError

REPLAY_MAX_FRAMES = 60
REPLAY_FPS = 8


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
        from benchmark.harness.sandbox import SandboxUnavailable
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
        except SandboxUnavailable as exc:
            self.problem = f"no sandbox to replay it in ({exc})"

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


def entry_replays(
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
            view = _replay(entry, line, ds, replayer, out, gifs) if line is not None else None
            if view is not None:
                views.append(view)
    finally:
        replayer.close()
    return views, ""


def _replay(
    entry: Entry, line: EpisodeLine, ds: Dataset, replayer: _Replayer, out: Path,
    gifs: list[GifJob],
) -> ReplayView | None:  # fmt: skip
    """The replay of one recorded episode (its GIF appended to ``gifs``); None if the record or
    the dataset cannot give it."""
    try:
        traj = Trajectory.from_compact(line.trajectory.model_dump())
        key = EpisodeKey(line.split, line.map, ds.condition_index(line.condition),
                         ds.start_index(line.start), line.replicate)  # fmt: skip
        grid = ds.map(line.split, line.map)
    except (TrajectoryFormatError, DatasetError):
        return None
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
    return ReplayView(name, episode, caption, frames is not None, note)


def _dataset(cache: dict[str, Dataset | None], name: str) -> Dataset | None:
    if name not in cache:
        try:
            cache[name] = load_dataset(name)
        except DatasetError:
            cache[name] = None
    return cache[name]
