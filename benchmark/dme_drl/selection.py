"""DME-DRL's checkpoint selection: the rule every learned method shares
(``benchmark.learning.selection``: the validation episodes, ``selection.csv``, the best row),
played with DME-DRL's actors as a benchmark run plays them (the same controller and inference).

The shared names the trainer and its tests use are re-exported here, so they read one module;
only playing a checkpoint (:func:`evaluate`, :func:`shipped`, :func:`keep`) is DME-DRL's own.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from benchmark.api.policy import PolicyFactory
from benchmark.dataset import Dataset
from benchmark.dme_drl.acting import actor_factory
from benchmark.dme_drl.model import Actor
from benchmark.dme_drl.weights import load_weights
from benchmark.learning import selection
from benchmark.learning.selection import (
    LAST_WEIGHTS,
    RULE,
    SELECTION_NAME,
    SNAPSHOTS,
    Checkpoint,
    SelectionError,
    append,
    best,
    read_selection,
    selection_keys,
    ship,
    snapshot_path,
)
from benchmark.sim.schedule import EpisodeKey

__all__ = [
    "LAST_WEIGHTS",
    "RULE",
    "SELECTION_NAME",
    "SNAPSHOTS",
    "Checkpoint",
    "SelectionError",
    "append",
    "best",
    "evaluate",
    "keep",
    "read_selection",
    "selection_keys",
    "ship",
    "shipped",
    "snapshot_path",
]


def evaluate(actors: list[Actor], distance_inputs: bool, ds: Dataset,
             keys: list[EpisodeKey], episode: int) -> Checkpoint:  # fmt: skip
    """Play ``keys`` with the actors' best allowed directions, as a benchmark run does."""
    return selection.play(actor_factory(actors, distance_inputs), ds, keys, episode)


def shipped(path: Path) -> PolicyFactory:
    """The robots of a weights file: fresh actors in evaluation mode, as a submission ships
    them."""
    meta, actors = load_weights(path)
    return actor_factory(actors, bool(meta["distance_inputs"]))


def keep(out: Path, episode: int, save: Callable[[Path], None], ds: Dataset,
         keys: list[EpisodeKey]) -> None:  # fmt: skip
    """Save a checkpoint's actors (``save(path)``) as a snapshot, play it on ``keys`` from the
    file, as it would be shipped, and log the result."""
    selection.keep(out, episode, save, ds, keys, shipped)
