"""Checkpoint selection by rule, for any learned method: every checkpoint's policy is kept and
played on a fixed set of validation episodes, and the weights a run ships are the best by
:data:`RULE`, chosen by the command, not by a person reading a curve.

The episodes (:func:`selection_keys`) are the dataset's frozen validation episodes: every
validation map, condition and start corner, replicate 0 (160 on usar-v2, 200 on floorplan-v2),
played exactly as a benchmark run plays them (the episode's own frozen schedule and policy
seeds), so nothing the training draws is consumed. ``selection.csv`` holds one row per
checkpoint; ``snapshots/episode-NNNNN.pt`` the weights of each. A method gives what is its own:
how to save its weights and how to play a weights file (``benchmark.dme_drl.selection``).
"""

from __future__ import annotations

import csv
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmark.api.policy import PolicyFactory
from benchmark.dataset import Dataset
from benchmark.learning.tracks import WEIGHTS_NAME
from benchmark.sim.episode import run_episode
from benchmark.sim.metrics import episode_metrics
from benchmark.sim.schedule import EpisodeKey

SELECTION_NAME = "selection.csv"
SNAPSHOTS = "snapshots"
LAST_WEIGHTS = "weights-last.pt"
"""With selection, the weights at the end of the run (``weights.pt`` is the chosen snapshot)."""
SELECTION_FIELDS = ("episode", "episodes", "steps", "distance", "completed", "selected")
RULE = (
    "lowest mean steps on the validation episodes (an episode not completed counts T_max); "
    "ties go to the earlier checkpoint"
)


class SelectionError(Exception):
    """A run that asks for selection on a dataset without a validation split, or a selection
    log that does not read; the message names the dataset or file."""


@dataclass(frozen=True)
class Checkpoint:
    """One row of ``selection.csv``."""

    episode: int
    """Training episodes done when the weights were kept."""
    episodes: int
    """Validation episodes played."""
    steps: float
    distance: float
    completed: float
    """Share of the validation episodes completed."""

    def row(self, selected: bool = False) -> dict[str, object]:
        return {
            "episode": self.episode, "episodes": self.episodes, "steps": f"{self.steps:.4f}",
            "distance": f"{self.distance:.4f}", "completed": f"{self.completed:.4f}",
            "selected": int(selected),
        }  # fmt: skip


def selection_keys(ds: Dataset) -> list[EpisodeKey]:
    """Every validation map, condition and start corner, replicate 0."""
    if ds.split_size("validation") == 0:
        raise SelectionError(
            f"dataset {ds.id} has no validation split to select checkpoints on; train on its "
            "version with one (usar-v2, floorplan-v2), or set select = false"
        )
    return [k for k in ds.episode_keys("validation") if k.replicate == 0]


def snapshot_path(out: Path, episode: int) -> Path:
    return out / SNAPSHOTS / f"episode-{episode:05d}.pt"


def play(factory: PolicyFactory, ds: Dataset, keys: list[EpisodeKey], episode: int) -> Checkpoint:
    """Play ``keys`` with ``factory``'s robots, as a benchmark run does: checkpoint ``episode``'s
    row."""
    steps, distance, completed = [], [], []
    for key in keys:
        spec = ds.episode(key)
        m = episode_metrics(run_episode(factory, spec).trajectory, spec.rules)
        steps.append(m.steps if m.completed else spec.rules.t_max)
        distance.append(m.distance)
        completed.append(m.completed)
    return Checkpoint(episode, len(keys), float(np.mean(steps)), float(np.mean(distance)),
                      float(np.mean(completed)))  # fmt: skip


def read_selection(path: Path) -> list[Checkpoint]:
    """The rows of a selection log (without their ``selected`` mark)."""
    try:
        with path.open(newline="") as f:
            rows = list(csv.DictReader(f))
        return [_checkpoint(r) for r in rows]
    except (KeyError, TypeError, ValueError) as exc:
        raise SelectionError(f"{path}: not a selection log ({exc})") from None


def _checkpoint(r: dict[str, str]) -> Checkpoint:
    numbers = (float(r["steps"]), float(r["distance"]), float(r["completed"]))
    return Checkpoint(int(r["episode"]), int(r["episodes"]), *numbers)


def append(path: Path, checkpoint: Checkpoint) -> None:
    new = not path.exists()
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, SELECTION_FIELDS, lineterminator="\n")
        if new:
            writer.writeheader()
        writer.writerow(checkpoint.row())


def best(checkpoints: list[Checkpoint]) -> Checkpoint:
    """The checkpoint :data:`RULE` picks."""
    if not checkpoints:
        raise SelectionError("no checkpoint was evaluated")
    return min(checkpoints, key=lambda c: (c.steps, c.episode))


def mark(path: Path, chosen: Checkpoint) -> None:
    """Rewrite the log with the chosen row marked ``selected = 1``."""
    rows = read_selection(path)
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, SELECTION_FIELDS, lineterminator="\n")
        writer.writeheader()
        for c in rows:
            writer.writerow(c.row(c.episode == chosen.episode))
    tmp.replace(path)


def keep(out: Path, episode: int, save: Callable[[Path], None], ds: Dataset,
         keys: list[EpisodeKey], shipped: Callable[[Path], PolicyFactory]) -> None:  # fmt: skip
    """Save a checkpoint's weights (``save(path)``) as a snapshot, play it on ``keys`` from the
    file as it would be shipped (``shipped(path)``: the robots of a weights file), and log the
    result."""
    path = snapshot_path(out, episode)
    path.parent.mkdir(exist_ok=True)
    save(path)
    append(out / SELECTION_NAME, play(shipped(path), ds, keys, episode))


def ship(out: Path, save: Callable[[Path], None]) -> Checkpoint:
    """weights.pt: the snapshot the rule picks, marked in the log; weights-last.pt: the last
    weights (``save(path)``)."""
    log = out / SELECTION_NAME
    chosen = best(read_selection(log))
    save(out / LAST_WEIGHTS)
    shutil.copyfile(snapshot_path(out, chosen.episode), out / WEIGHTS_NAME)
    mark(log, chosen)
    return chosen
