"""MAPPO's shipped policy (baselines/mappo) without TorchRL: its weights match the manifest's
sha256 and load into the plain-PyTorch actor; its input, built from a protocol observation, is
exactly the env's ``flat`` observation and ``directions`` mask; and played by the benchmark it
moves the robots exactly as the env does under the same actor's directions."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import torch

pytest.importorskip("pettingzoo")

from benchmark import PACKAGE_ROOT
from benchmark.api.policy import RobotContext
from benchmark.api.sectors import sector_targets
from benchmark.dataset import load_dataset
from benchmark.envs.exploration import ExplorationEnv
from benchmark.harness.submission import load_submission, read_manifest
from benchmark.mappo.acting import actor_factory, greedy_factory, shipped_factory
from benchmark.mappo.compare import untrained_actor
from benchmark.mappo.inputs import decision_input
from benchmark.mappo.model import (
    Actor,
    best_direction,
    input_scale,
    open_mask,
    sample_direction,
)
from benchmark.mappo.weights import WeightsError, load_weights, save_weights
from benchmark.sim.episode import run_episode
from benchmark.sim.schedule import EpisodeKey

FOLDER = PACKAGE_ROOT / "baselines" / "mappo"
WEIGHTS = FOLDER / "usar-v1" / "weights.pt"
DS = load_dataset("usar-v1")


def _meta(hidden: int = 32, depth: int = 2) -> dict:
    return {"shape": [20, 20], "n_robots": 3, "t_max": 300, "hidden": hidden, "depth": depth,
            "dataset": "usar-v1"}  # fmt: skip


def test_shipped_weights_match_the_manifest_and_load_without_torchrl() -> None:
    manifest = read_manifest(FOLDER)
    digest = hashlib.sha256(WEIGHTS.read_bytes()).hexdigest()
    assert manifest.files["usar-v1/weights.pt"] == digest
    assert manifest.trained and manifest.trained_on == {"usar-v1": "usar-v1/train"}
    meta, actor = load_weights(WEIGHTS)
    assert (meta["dataset"], meta["shape"], meta["n_robots"]) == ("usar-v1", [20, 20], 3)
    assert (meta["observation_format"], meta["action_format"]) == ("flat", "directions")
    assert not actor.training
    assert all(type(m).__module__.startswith("torch.") for m in actor.modules() if m is not actor)


def test_the_policy_input_is_the_envs_observation_for_the_same_state() -> None:
    env = ExplorationEnv(DS, observation_format="flat", action_format="directions")
    rng = np.random.default_rng(5)
    steps = 0
    for seed in (0, 1):
        observations, _ = env.reset(seed=seed)
        while env.agents and steps < 400:
            for i, agent in enumerate(env.possible_agents):
                protocol = env.observe_robot(i)
                got = decision_input(protocol)
                np.testing.assert_array_equal(got.observation, observations[agent]["observation"])
                assert got.observation.dtype == np.float32
                np.testing.assert_array_equal(got.mask, observations[agent]["action_mask"])
                assert got.targets == sector_targets(protocol.local_map, protocol.position)[0]
            actions = {a: _random_open(o["action_mask"], rng) for a, o in observations.items()}
            observations, *_ = env.step(actions)
            steps += 1
    assert steps == 400


def test_the_benchmark_plays_the_actor_exactly_as_the_env_routes_its_directions() -> None:
    actor = untrained_actor(_meta(), seed=3)
    env = ExplorationEnv(DS, observation_format="flat", action_format="directions")
    start = DS.manifest.start_corners.index("bottom-left")
    key = EpisodeKey("train", 17, DS.condition_index("comm-50"), start, 0)
    observations, _ = env.reset(options={"map": 17, "condition": "comm-50", "start": "bottom-left",
                                         "replicate": 0})  # fmt: skip
    while env.agents:
        actions = {}
        for agent, obs in observations.items():
            if obs["action_mask"].any():
                actions[agent] = best_direction(actor, obs["observation"], obs["action_mask"])
            else:
                actions[agent] = 0
        observations, *_ = env.step(actions)
    played = env._require_world().trajectory()
    result = run_episode(greedy_factory(actor), DS.episode(key))
    assert result.error is None
    np.testing.assert_array_equal(result.trajectory.positions, played.positions)
    assert result.trajectory.steps == played.steps > 20


def test_best_direction_is_the_argmax_over_open_sectors_only() -> None:
    actor = untrained_actor(_meta(), seed=0)
    with torch.no_grad():
        actor.net[-1].bias.copy_(torch.arange(8, dtype=torch.float32) * 10)  # prefers 7, then 6
    obs = np.zeros(len(input_scale((20, 20), 3, 300)), dtype=np.float32)
    assert best_direction(actor, obs, np.ones(8, dtype=np.int8)) == 7
    assert best_direction(actor, obs, np.array([1, 1, 0, 0, 0, 1, 0, 0], dtype=np.int8)) == 5
    assert best_direction(actor, obs, np.zeros(8, dtype=np.int8)) == 0
    np.testing.assert_array_equal(open_mask(torch.zeros(2, 8))[:, 0], [True, True])


def test_weights_round_trip_and_bad_files_name_the_file(tmp_path) -> None:
    actor = untrained_actor(_meta(hidden=16, depth=1), seed=1)
    path = tmp_path / "weights.pt"
    save_weights(path, actor, _meta(hidden=16, depth=1))
    _, loaded = load_weights(path)
    for (k, a), (_, b) in zip(actor.state_dict().items(), loaded.state_dict().items(), strict=True):
        assert torch.equal(a, b), k
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(WeightsError, match=r"bad\.pt: not a MAPPO weights file"):
        load_weights(bad)
    with pytest.raises(WeightsError, match=r"missing\.pt: missing"):
        load_weights(tmp_path / "missing.pt")


def test_the_submission_refuses_a_dataset_it_has_no_weights_for() -> None:
    factory = shipped_factory(FOLDER)
    ctx = RobotContext(0, 3, (40, 40), 4, 5, 600, np.random.default_rng(0), "floorplan-v1")
    with pytest.raises(ValueError, match="field 'trained_on' has no weights for dataset"):
        factory(ctx)


def test_the_shipped_policy_plays_a_training_episode() -> None:
    submission = load_submission(FOLDER)
    key = DS.episode_keys("train")[5]
    result = run_episode(submission.factory, DS.episode(key))
    assert result.error is None
    assert result.trajectory.known[-1] > result.trajectory.known[0]


def test_an_actor_of_another_size_does_not_load_silently(tmp_path) -> None:
    save_weights(tmp_path / "w.pt", Actor(input_scale((20, 20), 3, 300), 8, 1), _meta(hidden=16))
    with pytest.raises(WeightsError, match="not a MAPPO weights file"):
        load_weights(tmp_path / "w.pt")


def _random_open(mask: np.ndarray, rng: np.random.Generator) -> int:
    """A uniform choice among the open sectors (0, which stays, where none is)."""
    return int(rng.choice(np.flatnonzero(mask))) if mask.any() else 0


def test_sampled_directions_are_open_follow_the_actor_and_replay_from_the_seed() -> None:
    actor = untrained_actor(_meta(), seed=0)
    with torch.no_grad():
        actor.net[-1].bias.copy_(torch.tensor([0, 0, 0, 3, 0, 0, 0, 0], dtype=torch.float32))
    obs = np.zeros(len(input_scale((20, 20), 3, 300)), dtype=np.float32)
    mask = np.array([1, 0, 1, 1, 0, 0, 0, 0], dtype=np.int8)
    draws = [sample_direction(actor, obs, mask, np.random.default_rng(s)) for s in range(400)]
    counts = np.bincount(draws, minlength=8)
    assert counts[[1, 4, 5, 6, 7]].sum() == 0  # closed sectors never drawn
    assert counts[3] > 300 and counts[0] > 0 and counts[2] > 0  # e^3 : 1 : 1
    rng_a, rng_b = np.random.default_rng(9), np.random.default_rng(9)
    assert [sample_direction(actor, obs, mask, rng_a) for _ in range(20)] == [
        sample_direction(actor, obs, mask, rng_b) for _ in range(20)
    ]
    key = DS.episode_keys("train")[3]
    first, again = (run_episode(actor_factory(actor), DS.episode(key)) for _ in range(2))
    np.testing.assert_array_equal(first.trajectory.positions, again.trajectory.positions)
