"""MAPPO's shipped policy (baselines/mappo): its weights match the manifest and load into the
plain-PyTorch actor; played by the benchmark it moves the robots exactly as the validation that
chose the weights plays the same actor in the batched environment (MLP and GRU actors); it
takes the most likely open direction; one set of weights plays every map size."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import torch

from benchmark import PACKAGE_ROOT
from benchmark.api.policy import RobotContext
from benchmark.dataset import load_dataset
from benchmark.harness.submission import load_submission, read_manifest
from benchmark.learning.selection import selection_keys
from benchmark.mappo.acting import (
    greedy_factory,
    random_direction_factory,
    sampling_factory,
    shipped_factory,
)
from benchmark.mappo.config import MappoConfig
from benchmark.mappo.features import input_size
from benchmark.mappo.model import Actor
from benchmark.mappo.validation import validate
from benchmark.mappo.weights import WeightsError, load_weights, save_weights
from benchmark.sim.episode import run_episode
from benchmark.sim.metrics import episode_metrics

FOLDER = PACKAGE_ROOT / "baselines" / "mappo"
USAR = load_dataset("usar-v2")


def _actor(seed: int, recurrent: bool = False, hidden: int = 32) -> Actor:
    """An untrained actor whose head is scaled up, so that its directions differ by clear
    margins (no argmax decided by a rounding difference between batch sizes)."""
    actor = Actor(input_size(6), hidden, 2, recurrent, torch.Generator().manual_seed(seed))
    with torch.no_grad():
        actor.head.weight.mul_(300)
    return actor.eval()


def _meta(hidden: int = 32, recurrent: bool = False) -> dict:
    return {"algorithm": "mappo", "dataset": "usar-v2", "n_robots": 3, "radius": 6,
            "hidden": hidden, "layers": 2, "recurrent": recurrent}  # fmt: skip


@pytest.mark.parametrize(("recurrent", "test_policy"),
                         [(False, "sample"), (False, "greedy"), (True, "sample")])  # fmt: skip
def test_the_benchmark_plays_the_actor_as_the_validation_does(
    recurrent: bool, test_policy: str
) -> None:
    # The shipped actor finishes episodes in about 100 steps (an untrained one plays T_max);
    # the recurrent case has no shipped weights and plays two episodes.
    actor = _actor(4, recurrent) if recurrent else load_weights(FOLDER / "usar-v2/weights.pt")[1]
    keys = selection_keys(USAR)[::37][: 2 if recurrent else 4]
    config = MappoConfig(hidden=32, recurrent=recurrent, test_policy=test_policy)
    batched = validate(actor, config, keys)
    factory = sampling_factory if test_policy == "sample" else greedy_factory
    played = []
    for key in keys:
        result = run_episode(factory(actor), USAR.episode(key))
        assert result.error is None
        m = episode_metrics(result.trajectory, USAR.rules)
        played.append((float(m.steps if m.completed else USAR.rules.t_max), m.distance,
                       m.completed))  # fmt: skip
    assert batched.episodes == len(keys)
    assert list(batched.each) == played
    assert len({d for _, d, _ in played}) == len(keys)  # distinct episodes: equality says much


def test_greedy_takes_the_most_likely_open_direction_and_sampling_stays_open() -> None:
    actor = _actor(0)
    with torch.no_grad():
        actor.head.weight.zero_()
        actor.head.bias.copy_(torch.arange(8, dtype=torch.float32))  # prefers 7, then 6, ...
    key = USAR.episode_keys("train")[2]
    greedy = run_episode(greedy_factory(actor), USAR.episode(key), record_maps=True)
    sampled = run_episode(sampling_factory(actor), USAR.episode(key))
    uniform = run_episode(random_direction_factory(actor), USAR.episode(key))
    for result in (greedy, sampled, uniform):
        assert result.error is None
        assert result.trajectory.known[-1] > result.trajectory.known[0]
    again = run_episode(sampling_factory(actor), USAR.episode(key))
    np.testing.assert_array_equal(sampled.trajectory.positions, again.trajectory.positions)
    assert not np.array_equal(greedy.trajectory.positions, uniform.trajectory.positions)


def test_weights_round_trip_and_bad_files_name_the_file(tmp_path) -> None:
    for recurrent in (False, True):
        actor = _actor(1, recurrent, hidden=16)
        path = tmp_path / f"weights-{recurrent}.pt"
        save_weights(path, actor, _meta(16, recurrent))
        meta, loaded = load_weights(path)
        assert meta["recurrent"] is recurrent and not loaded.training
        for (k, a), (_, b) in zip(actor.state_dict().items(), loaded.state_dict().items(),
                                  strict=True):  # fmt: skip
            assert torch.equal(a, b), k
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(WeightsError, match=r"bad\.pt: not a MAPPO weights file"):
        load_weights(bad)
    with pytest.raises(WeightsError, match=r"missing\.pt: missing"):
        load_weights(tmp_path / "missing.pt")
    save_weights(tmp_path / "w.pt", _actor(1, hidden=8), _meta(hidden=16))
    with pytest.raises(WeightsError, match="not a MAPPO weights file"):
        load_weights(tmp_path / "w.pt")


def test_the_shipped_weights_match_the_manifest_and_play_every_track() -> None:
    manifest = read_manifest(FOLDER)
    assert manifest.trained and set(manifest.trained_on) >= {"usar-v1", "floorplan-v1",
                                                             "large-v1"}  # fmt: skip
    for path, digest in manifest.files.items():
        assert hashlib.sha256((FOLDER / path).read_bytes()).hexdigest() == digest, path
    submission = load_submission(FOLDER)
    for dataset in ("usar-v1", "floorplan-v1"):
        ds = load_dataset(dataset)
        result = run_episode(submission.factory, ds.episode(ds.episode_keys("test")[5]))
        assert result.error is None
        assert result.trajectory.known[-1] > result.trajectory.known[0]


def test_the_submission_refuses_a_dataset_it_has_no_weights_for() -> None:
    factory = shipped_factory(FOLDER)
    ctx = RobotContext(0, 3, (40, 40), 4, 5, 600, np.random.default_rng(0), "nowhere-v1")
    with pytest.raises(ValueError, match="field 'trained_on' has no weights for dataset"):
        factory(ctx)
