"""The environment's observation formats (dict, image, flat) and action formats (moves,
directions): PettingZoo's API test on each, the same information as the dict format, the
matching state, and directions routed to their sector's nearest frontier."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test

from benchmark.api.planning import frontier_mask
from benchmark.api.policy import Action
from benchmark.api.sectors import sector_of, sector_targets
from benchmark.dataset import load_dataset
from benchmark.envs.arrays import IMAGE_CHANNELS
from benchmark.envs.directions import to_direction_action
from benchmark.envs.exploration import ExplorationEnv

DS = load_dataset("usar-v1")
N, H, W = 3, 20, 20
C = len(IMAGE_CHANNELS)


@pytest.mark.parametrize(
    ("observation_format", "action_format"),
    list(itertools.product(("dict", "image", "flat"), ("moves", "directions"))),
)
def test_pettingzoo_parallel_api_test_passes_on_every_format(
    observation_format: str, action_format: str
) -> None:
    env = ExplorationEnv(
        DS, observation_format=observation_format, action_format=action_format, max_cycles=40
    )
    parallel_api_test(env, num_cycles=60)
    assert env.observation_space("robot_1") is env.observation_space("robot_1")
    assert env.observation_space("robot_0") is not env.observation_space("robot_1")
    assert env.state_space is env.state_space


def test_unknown_format_names_are_refused_by_name() -> None:
    with pytest.raises(ValueError, match="observation_format 'rgb' is not one of"):
        ExplorationEnv(DS, observation_format="rgb")
    with pytest.raises(ValueError, match="action_format 'sectors' is not one of"):
        ExplorationEnv(DS, action_format="sectors")


def _same_episode(steps: int, seed: int = 3) -> list[tuple]:
    """Each step's dict, image and flat observations and states, on the same moves."""
    envs = [ExplorationEnv(DS, observation_format=f) for f in ("dict", "image", "flat")]
    firsts = [env.reset(seed=seed)[0] for env in envs]
    rng = np.random.default_rng(seed)
    out = [(*firsts, *(env.state() for env in envs))]
    for _ in range(steps):
        moves = {a: int(m) for a, m in zip(envs[0].agents, rng.integers(0, 9, N), strict=True)}
        out.append((*(env.step(moves)[0] for env in envs), *(env.state() for env in envs)))
    return out


def _image_from_dict(obs: dict, robot: int) -> np.ndarray:
    """The image planes as the format documents them, from a dict observation."""
    local_map, (r, c) = obs["local_map"], obs["position"]
    planes = np.zeros((C, H, W), dtype=np.float32)
    planes[0], planes[1], planes[2] = local_map == 0, local_map == 1, local_map == -1
    planes[3, r, c] = 1
    for j in range(N):
        if j != robot and obs["teammate_seen_at"][j] >= 0:
            planes[4, obs["teammate_positions"][j][0], obs["teammate_positions"][j][1]] = 1
    return planes


def test_image_and_flat_hold_the_dict_observation_and_state_stacks_them() -> None:
    env = {f: ExplorationEnv(DS, observation_format=f) for f in ("image", "flat")}
    met = 0
    for dicts, images, flats, dict_state, image_state, flat_state in _same_episode(60):
        assert env["image"].state_space.contains(image_state)
        assert env["flat"].state_space.contains(flat_state)
        assert dict_state.shape == (2 * N, H, W)
        for i, agent in enumerate(sorted(dicts)):
            d, image, flat = dicts[agent], images[agent], flats[agent]
            assert env["image"].observation_space(agent).contains(image)
            assert env["flat"].observation_space(agent).contains(flat)
            np.testing.assert_array_equal(image, _image_from_dict(d, i))
            np.testing.assert_array_equal(flat[: C * H * W], image.ravel())
            scalars = np.concatenate(
                [d["position"], d["teammate_positions"].ravel(), d["teammate_seen_at"],
                 [d["goal_unreachable"]]]
            )  # fmt: skip
            np.testing.assert_array_equal(flat[C * H * W :], scalars)
            np.testing.assert_array_equal(image_state[i * C : (i + 1) * C], image)
            np.testing.assert_array_equal(flat_state[i * flat.size : (i + 1) * flat.size], flat)
            met += int(image[4].sum())
    assert met > 0  # teammates met, so their channel was compared non-empty


def test_a_caller_changing_an_observation_changes_no_state() -> None:
    env = ExplorationEnv(DS, observation_format="image")
    obs, _ = env.reset(seed=0)
    before = env.state().copy()
    obs["robot_0"][:] = 7
    np.testing.assert_array_equal(env.state(), before)


def _directions_env(observation_format: str = "dict") -> ExplorationEnv:
    return ExplorationEnv(DS, observation_format=observation_format, action_format="directions")


def test_a_direction_goes_to_the_nearest_frontier_in_its_sector() -> None:
    """Each unmasked direction's target is a frontier in its sector; playing directions moves
    the team exactly as the protocol goals at those targets do in the moves format."""
    env, reference = _directions_env(), ExplorationEnv(DS)
    obs, _ = env.reset(seed=5)
    reference.reset(seed=5)
    for _ in range(40):
        actions, goals = {}, {}
        for agent in env.agents:
            o = obs[agent]
            cell = (int(o["position"][0]), int(o["position"][1]))
            targets, _ = sector_targets(o["local_map"], cell)
            mask = o["action_mask"]
            np.testing.assert_array_equal(mask, [t is not None for t in targets])
            for k in np.flatnonzero(mask):
                r, c = targets[k]
                assert frontier_mask(o["local_map"])[r, c]
                assert sector_of(np.array(r - cell[0]), np.array(c - cell[1])) == k
            k = int(env.action_space(agent).sample(mask=mask))
            actions[agent] = k
            goals[agent] = Action.to(targets[k]) if mask.any() else Action(0)
        obs, *_ = env.step(actions)
        reference_obs, *_ = reference.step(goals)
        for agent in obs:
            np.testing.assert_array_equal(obs[agent]["position"], reference_obs[agent]["position"])
        if not env.agents:
            break


def test_masks_follow_pettingzoos_convention_in_every_observation_format() -> None:
    for fmt in ("image", "flat"):
        env = _directions_env(fmt)
        obs, _ = env.reset(seed=1)
        assert set(obs["robot_0"]) == {"observation", "action_mask"}
        assert obs["robot_0"]["action_mask"].dtype == np.int8
        assert env.observation_space("robot_0").contains(obs["robot_0"])
    obs, _ = _directions_env().reset(seed=1)
    assert "action_mask" in obs["robot_0"] and "local_map" in obs["robot_0"]


def test_masked_and_out_of_range_directions_are_refused_by_agent_and_sector() -> None:
    env = _directions_env()
    obs, _ = env.reset(seed=2)
    mask = obs["robot_1"]["action_mask"]
    assert mask.any() and not mask.all()  # at placement some sectors hold no frontier
    masked = int(np.flatnonzero(mask == 0)[0])
    with pytest.raises(ValueError, match=f"robot_1: direction {masked} is masked"):
        env.step({"robot_1": masked})
    with pytest.raises(ValueError, match=r"robot_2: action 8 is not a direction in 0\.\.7"):
        env.step({"robot_2": 8})
    with pytest.raises(
        ValueError, match=r"robot_0: action 2\.0 \(float\) is not a direction index"
    ):
        env.step({"robot_0": 2.0})


def test_with_no_sector_open_every_direction_stays() -> None:
    assert to_direction_action("robot_0", 3, 0, (H, W), 1, [None] * 8) == Action(0)
    targets = [None] * 8
    targets[2] = (4, 5)
    assert to_direction_action("robot_0", np.int64(2), 0, (H, W), 1, targets) == Action.to((4, 5))
