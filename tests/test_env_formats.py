"""The environment's observation formats (dict, image, flat, egocentric, in each image layout)
and action formats (moves, directions): PettingZoo's API test on each, the same information as
the dict format, the matching state, the batch encoders the batched environment calls, and
directions routed to their sector's nearest frontier. The egocentric format's planes are in
tests/test_env_egocentric.py."""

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
from benchmark.envs.actions import direction_actions
from benchmark.envs.arrays import FORMATS, IMAGE_CHANNELS
from benchmark.envs.exploration import ExplorationEnv
from benchmark.envs.team_batch import TeamBatch

DS = load_dataset("usar-v1")
N, H, W = 3, 20, 20
C = len(IMAGE_CHANNELS)
FORMAT_LAYOUTS = [(name, layout) for name, fmt in FORMATS.items() for layout in fmt.layouts]
"""Every observation format in every image layout it takes."""


@pytest.mark.parametrize(
    ("observation_format", "image_layout", "action_format"),
    [(*f, a) for f, a in itertools.product(FORMAT_LAYOUTS, ("moves", "directions"))],
)
def test_pettingzoo_parallel_api_test_passes_on_every_format(
    observation_format: str, image_layout: str, action_format: str
) -> None:
    env = ExplorationEnv(
        DS, observation_format=observation_format, action_format=action_format, max_cycles=40,
        image_layout=image_layout,
    )  # fmt: skip
    parallel_api_test(env, num_cycles=60)
    assert env.observation_space("robot_1") is env.observation_space("robot_1")
    assert env.observation_space("robot_0") is not env.observation_space("robot_1")
    assert env.state_space is env.state_space


def test_unknown_format_names_are_refused_by_name() -> None:
    with pytest.raises(ValueError, match="observation_format 'rgb' is not one of"):
        ExplorationEnv(DS, observation_format="rgb")
    with pytest.raises(ValueError, match="action_format 'sectors' is not one of"):
        ExplorationEnv(DS, action_format="sectors")
    with pytest.raises(ValueError, match=r"image_layout 'nhwc' is not one of \['chw', 'hwc'\]"):
        ExplorationEnv(DS, observation_format="image", image_layout="nhwc")
    for fmt in ("dict", "flat"):
        with pytest.raises(
            ValueError,
            match=f"image_layout 'hwc' does not apply to observation_format '{fmt}' "
            r"\(it takes \['chw'\]\)",
        ):
            ExplorationEnv(DS, observation_format=fmt, image_layout="hwc")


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


def _played(seed: int, steps: int) -> dict[tuple[str, str], tuple[dict, np.ndarray]]:
    """Each format and layout's last observations and state, the same episode and moves."""
    out = {}
    for fmt, layout in FORMAT_LAYOUTS:
        env = ExplorationEnv(DS, observation_format=fmt, image_layout=layout)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        for _ in range(steps):
            obs, *_ = env.step(dict(zip(env.agents, rng.integers(0, 9, N).tolist(), strict=True)))
        out[fmt, layout] = obs, env.state()
    return out


def test_hwc_is_the_chw_planes_channels_last_at_255() -> None:
    """Observations and states, on real steps: hwc uint8 is chw times 255 (image exactly,
    egocentric's fractions rounded), channels last, the state robot by robot on channels."""
    played = _played(seed=4, steps=25)
    for fmt in ("image", "egocentric"):
        (chw, chw_state), (hwc, hwc_state) = played[fmt, "chw"], played[fmt, "hwc"]
        assert hwc_state.dtype == np.uint8 and hwc_state.shape[-1] == chw_state.shape[0]
        np.testing.assert_allclose(hwc_state, chw_state.transpose(1, 2, 0) * 255, atol=0.5)
        for agent in chw:
            assert hwc[agent].dtype == np.uint8
            expected = chw[agent].transpose(1, 2, 0) * 255
            if fmt == "image":
                np.testing.assert_array_equal(hwc[agent], expected)
            else:
                np.testing.assert_allclose(hwc[agent], expected, atol=0.5 + 1e-4)
            between = (hwc[agent] > 0) & (hwc[agent] < 255)
            assert between.any() == (fmt == "egocentric")  # its row and col planes


def _batch_of(dict_observations: list[dict]) -> TeamBatch:
    """K teams' dict observations (all the encoders read, bar the step) as a batch."""
    rows = [[obs[agent] for agent in sorted(obs)] for obs in dict_observations]
    stack = lambda key: np.array([[robot[key] for robot in team] for team in rows])  # noqa: E731
    return TeamBatch(
        np.zeros(len(rows), dtype=np.int64), stack("local_map").astype(np.int8),
        stack("position"), stack("teammate_positions"), stack("teammate_seen_at"),
        stack("goal_unreachable").astype(bool),
    )  # fmt: skip


def test_batch_encoders_give_each_episode_what_its_parallel_env_gives() -> None:
    """Four episodes at different steps, stacked as the batched env stacks them: every format's
    batch encoder's row k (and its state's) is episode k's ParallelEnv observation exactly."""
    episodes = [_played(seed, steps) for seed, steps in enumerate((5, 12, 19, 26))]
    batch = _batch_of([played["dict", "chw"][0] for played in episodes])
    assert len(np.unique(batch.positions.reshape(4, -1), axis=0)) == 4  # four different teams
    for key in FORMAT_LAYOUTS:
        fmt, layout = FORMATS[key[0]], key[1]
        encoded, states = fmt.encode(batch, layout), fmt.state(batch, layout)
        assert len(states) == 4
        for k, played in enumerate(episodes):
            observations, state = played[key]
            np.testing.assert_array_equal(states[k], state, err_msg=str(key))
            for i, agent in enumerate(sorted(observations)):
                obs = observations[agent]
                if isinstance(obs, dict):
                    for name, value in obs.items():
                        np.testing.assert_array_equal(encoded[name][k, i], value)
                else:
                    assert encoded[k, i].dtype == obs.dtype
                    np.testing.assert_array_equal(encoded[k, i], obs, err_msg=str(key))
    dicts = episodes[0]["dict", "chw"][0]
    assert isinstance(dicts["robot_0"]["goal_unreachable"], int)
    # The dict format hands out views of one array per key, as before it was batched.
    base = dicts["robot_0"]["local_map"].base
    assert base is not None and dicts["robot_2"]["local_map"].base is base


def _directions_env(observation_format: str = "dict", strict: bool = False) -> ExplorationEnv:
    return ExplorationEnv(
        DS, observation_format=observation_format, action_format="directions", strict=strict
    )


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
    env = _directions_env(strict=True)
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


def _one_direction(value: object, targets: list) -> Action:
    """Robot 0's protocol action for direction ``value``, its sectors' targets ``targets``."""
    mask = np.array([[t is not None for t in targets]], dtype=np.int8)
    actions, _ = direction_actions(["robot_0"], {"robot_0": value}, (H, W), 1, [targets], mask,
                                   strict=True)  # fmt: skip
    return actions[0]


def test_with_no_sector_open_every_direction_stays() -> None:
    assert _one_direction(3, [None] * 8) == Action(0)
    targets = [None] * 8
    targets[2] = (4, 5)
    assert _one_direction(np.int64(2), targets) == Action.to((4, 5))
