"""MAPPO's input built from a protocol observation with the public interface alone is exactly
the environment's: the egocentric image (on a 20x20, a 40x40 and a 100x100 map, where the
pooled map is scaled up, pooled and pooled in uneven blocks), the sector distances of the
batched env's search, and the whole network input the trainer reads."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from benchmark.api.sectors import sector_targets
from benchmark.dataset import load_dataset
from benchmark.envs.batched import BatchedExplorationEnv
from benchmark.envs.exploration import ExplorationEnv
from benchmark.mappo.features import (
    NO_DIRECTION,
    SECTOR_FEATURES,
    decision_input,
    egocentric_image,
    input_size,
    radius_of,
    sector_features,
)
from benchmark.mappo.rollout import env_inputs


def _random_open(mask: np.ndarray, rng: np.random.Generator) -> int:
    return int(rng.choice(np.flatnonzero(mask))) if mask.any() else 0


@pytest.mark.parametrize(("dataset", "radius", "steps"),
                         [("usar-v1", 6, 120), ("usar-v1", 18, 40), ("floorplan-v1", 6, 80),
                          ("large-v1", 6, 25)])  # fmt: skip
def test_the_image_is_the_envs_egocentric_observation(
    dataset: str, radius: int, steps: int
) -> None:
    env = ExplorationEnv(dataset, observation_format="egocentric", egocentric_radius=radius,
                         action_format="directions")  # fmt: skip
    rng = np.random.default_rng(3)
    observations, _ = env.reset(seed=1)
    checked = 0
    for _ in range(steps):
        for i, agent in enumerate(env.possible_agents):
            got = egocentric_image(env.observe_robot(i), radius)
            np.testing.assert_array_equal(got, observations[agent]["observation"])
            checked += 1
        actions = {a: _random_open(o["action_mask"], rng) for a, o in observations.items()}
        observations, *_ = env.step(actions)
        if not env.agents:
            break
    assert checked >= 3 * min(steps, 20)


def test_the_batched_envs_sector_distances_are_the_interfaces() -> None:
    env = BatchedExplorationEnv(3, "usar-v1", observation_format="egocentric",
                                egocentric_radius=6, action_format="directions")  # fmt: skip
    rng = np.random.default_rng(0)
    observations, _ = env.reset(seed=7)
    open_seen = 0
    for _ in range(60):
        team, distances = env.team(), env.sector_distances()
        for k in range(3):
            for i in range(3):
                _, expected = sector_targets(team.local_maps[k, i],
                                                   tuple(team.positions[k, i]))  # fmt: skip
                np.testing.assert_array_equal(distances[k, i], expected)
                np.testing.assert_array_equal(observations["action_mask"][k, i],
                                              np.isfinite(expected).astype(np.int8))  # fmt: skip
                open_seen += int(np.isfinite(expected).sum())
        masks = observations["action_mask"]
        actions = np.array([[_random_open(m, rng) for m in row] for row in masks])
        observations, *_ = env.step(actions)
    assert open_seen > 100


def test_the_trainers_input_is_the_policys_for_the_same_state() -> None:
    """The batched env (K = 1) and an ExplorationEnv seeded alike play the same episode; the
    trainer's input from the first equals the policy's from the second's protocol view."""
    batched = BatchedExplorationEnv(1, "usar-v1", observation_format="egocentric",
                                    egocentric_radius=6, action_format="directions")  # fmt: skip
    single = ExplorationEnv("usar-v1", observation_format="egocentric", egocentric_radius=6,
                            action_format="directions")  # fmt: skip
    b_obs, _ = batched.reset(seed=11)
    single.reset(seed=11)
    rng = np.random.default_rng(1)
    last = [NO_DIRECTION] * 3
    for _ in range(50):
        trainer_in = env_inputs(batched, b_obs)[0]
        for i in range(3):
            policy_in = decision_input(single.observe_robot(i), last[i], 6)
            np.testing.assert_array_equal(policy_in.values, trainer_in[i])
        actions = np.array([[_random_open(m, rng) for m in b_obs["action_mask"][0]]])
        b_obs, _, terminated, truncated, infos = batched.step(actions)
        single.step({a: int(actions[0, i]) for i, a in enumerate(single.possible_agents)})
        last = [int(v) for v in infos["direction_taken"][0]]
        if terminated[0] or truncated[0]:
            break
    assert any(v != NO_DIRECTION for v in last)


def test_sector_features_hold_mask_closeness_and_the_last_direction() -> None:
    mask = np.array([1, 0, 1, 0, 0, 0, 0, 1], dtype=np.int8)
    distances = np.array([0.0, np.inf, 10.0, np.inf, np.inf, np.inf, np.inf, 30.0])
    got = sector_features(mask, distances, np.array(2))
    assert got.shape == (SECTOR_FEATURES,) and got.dtype == np.float32
    np.testing.assert_array_equal(got[:8], mask)
    np.testing.assert_allclose(got[8:16], [1, 0, 0.5, 0, 0, 0, 0, 0.25])
    np.testing.assert_array_equal(got[16:], np.eye(8)[2])
    assert not sector_features(mask, distances, np.array(NO_DIRECTION))[16:].any()


def test_the_radius_is_read_back_from_the_input_size() -> None:
    for radius in (1, 6, 18):
        assert radius_of(input_size(radius)) == radius
    with pytest.raises(ValueError, match="no egocentric input"):
        radius_of(input_size(6) + 1)


def test_the_input_has_one_size_on_every_map_size() -> None:
    ds = load_dataset("large-v1")
    env = ExplorationEnv(ds, observation_format="egocentric", egocentric_radius=6,
                         action_format="directions")  # fmt: skip
    sizes = set()
    for index in range(ds.split_size("train")):
        env.reset(seed=0, options={"map": index})
        obs = env.observe_robot(0)
        sizes.add(obs.local_map.shape)
        assert decision_input(obs, NO_DIRECTION).values.shape == (input_size(6),)
    assert {(100, 100), (200, 200)} <= sizes
