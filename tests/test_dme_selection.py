"""Checkpoint selection by rule: every checkpoint kept and played on validation episodes, the
best shipped, the training itself untouched by it, and a resumed run selecting the same."""

from __future__ import annotations

import csv
import hashlib
from pathlib import Path

import pytest
import torch

from benchmark.dataset import load_dataset
from benchmark.dme_drl import selection
from benchmark.dme_drl.config import TrainingConfig
from benchmark.dme_drl.selection import LAST_WEIGHTS, Checkpoint, SelectionError
from benchmark.dme_drl.train import LOG_NAME, WEIGHTS_NAME, train
from benchmark.dme_drl.weights import load_weights

SMALL = TrainingConfig(
    dataset="usar-v2", episodes=3, warmup_episodes=1, batch_size=8, replay_capacity=300,
    update_every=2, lstm_hidden=16, critic_hidden=32, checkpoint_every=1,
)  # fmt: skip
SELECTING = SMALL.model_copy(update={"select": True})


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _same_actors(a: Path, b: Path) -> bool:
    """Equal tensors (torch names a file's archive after the file, so the bytes differ)."""
    (meta_a, actors_a), (meta_b, actors_b) = load_weights(a), load_weights(b)
    pairs = zip(actors_a, actors_b, strict=True)
    return meta_a == meta_b and all(
        x.keys() == y.keys() and all(torch.equal(x[k], y[k]) for k in x)
        for x, y in ((p.state_dict(), q.state_dict()) for p, q in pairs)
    )


@pytest.fixture
def few_keys(monkeypatch: pytest.MonkeyPatch) -> None:
    """Four validation episodes per checkpoint instead of 160: the same code, a faster test."""
    full = selection.selection_keys
    monkeypatch.setattr(selection, "selection_keys", lambda ds: full(ds)[::40])


def test_the_selection_episodes_are_every_validation_map_condition_and_start() -> None:
    ds = load_dataset("usar-v2")
    keys = selection.selection_keys(ds)
    assert len(keys) == 10 * 4 * 4 and {k.replicate for k in keys} == {0}
    assert {(k.map_index, k.condition, k.start) for k in keys} == {
        (m, c, s) for m in range(10) for c in range(4) for s in range(4)
    }
    assert {k.split for k in keys} == {"validation"}
    assert len(selection.selection_keys(load_dataset("floorplan-v2"))) == 10 * 5 * 4


def test_selection_on_a_dataset_without_validation_is_refused_before_training(
    tmp_path: Path,
) -> None:
    config = SELECTING.model_copy(update={"dataset": "usar-v1"})
    with pytest.raises(SelectionError, match="usar-v1 has no validation split"):
        train(config, tmp_path / "run", seed=0)
    assert not (tmp_path / "run" / LOG_NAME).exists()


def test_the_rule_takes_the_fewest_steps_and_the_earlier_of_a_tie() -> None:
    rows = [Checkpoint(50, 4, 90.0, 1, 1), Checkpoint(100, 4, 80.0, 1, 1),
            Checkpoint(150, 4, 80.0, 2, 1), Checkpoint(200, 4, 85.0, 1, 1)]  # fmt: skip
    assert selection.best(rows).episode == 100
    with pytest.raises(SelectionError):
        selection.best([])


@pytest.mark.slow
@pytest.mark.usefixtures("few_keys")
def test_a_selecting_run_ships_the_best_snapshot_and_trains_exactly_as_without(
    tmp_path: Path,
) -> None:
    train(SMALL, tmp_path / "plain", seed=4)
    train(SELECTING, tmp_path / "sel", seed=4)
    plain, sel = tmp_path / "plain", tmp_path / "sel"
    # Playing validation episodes draws nothing from the training's generators.
    assert (plain / LOG_NAME).read_bytes() == (sel / LOG_NAME).read_bytes()
    assert _same_actors(plain / WEIGHTS_NAME, sel / LAST_WEIGHTS)
    with (sel / selection.SELECTION_NAME).open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["episode"]) for r in rows] == [1, 2, 3]
    assert [int(r["selected"]) for r in rows].count(1) == 1
    chosen = selection.best(selection.read_selection(sel / selection.SELECTION_NAME))
    assert int(next(r for r in rows if r["selected"] == "1")["episode"]) == chosen.episode
    assert _digest(sel / WEIGHTS_NAME) == _digest(selection.snapshot_path(sel, chosen.episode))
    # A row is what the snapshot plays, again.
    ds = load_dataset("usar-v2")
    meta, actors = load_weights(selection.snapshot_path(sel, 2))
    again = selection.evaluate(actors, meta["distance_inputs"], ds, selection.selection_keys(ds), 2)
    rows_read = selection.read_selection(sel / selection.SELECTION_NAME)
    row = next(c for c in rows_read if c.episode == 2)
    assert (again.steps, again.distance) == pytest.approx((row.steps, row.distance), abs=1e-4)


@pytest.mark.slow
@pytest.mark.usefixtures("few_keys")
def test_an_interrupted_selecting_run_resumes_to_the_same_selection(tmp_path: Path) -> None:
    train(SELECTING, tmp_path / "whole", seed=2)
    train(SELECTING, tmp_path / "parts", seed=2, episodes=2)
    # A row written after the last checkpoint, as if killed mid-way: it is evaluated again.
    with (tmp_path / "parts" / selection.SELECTION_NAME).open("a") as f:
        f.write("3,4,1.0,1.0,1.0,0\n")
    train(SELECTING, tmp_path / "parts", seed=2, resume=True)
    whole, parts = tmp_path / "whole", tmp_path / "parts"
    name = selection.SELECTION_NAME
    assert (whole / name).read_bytes() == (parts / name).read_bytes()
    assert _digest(whole / WEIGHTS_NAME) == _digest(parts / WEIGHTS_NAME)
