"""The batched environment against its reference: K slots seeded s, s+1, ... play step for step
what K ExplorationEnvs reset with those seeds (and reset without a seed after each episode)
play, on every observation and action format: observations, rewards, ends, infos, the state,
and the last observation of an episode that the same step's reset replaced. Bad actions and
seeds are refused naming the slot, robot and value."""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pytest
from env_comparisons import assert_same

from benchmark.envs.arrays import FORMATS
from benchmark.envs.batched import BatchedExplorationEnv
from benchmark.envs.exploration import ExplorationEnv

K = 3
CYCLES = 15
"""Short episodes, so a few dozen steps cross several ends and resets in every slot."""


def _row(obs: Any, k: int, i: int) -> Any:
    if isinstance(obs, dict):
        return {key: _row(value, k, i) for key, value in obs.items()}
    return obs[k, i]


def _actions(rng: np.random.Generator, directions: bool) -> np.ndarray:
    """Uniform moves, or uniform directions (masked ones too: they go to the nearest open
    sector, in both envs)."""
    return rng.integers(0, 8 if directions else 9, size=(K, 3))


@pytest.mark.parametrize("action_format", ["moves", "directions"])
@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_slots_play_what_seeded_parallel_envs_play(fmt: str, action_format: str) -> None:
    kwargs = {"observation_format": fmt, "action_format": action_format, "max_cycles": CYCLES}
    batched = BatchedExplorationEnv(K, **kwargs)
    plain = [ExplorationEnv(**kwargs) for _ in range(K)]
    agents = plain[0].possible_agents
    obs_b, info_b = batched.reset(seed=40)
    resets = [env.reset(seed=40 + k) for k, env in enumerate(plain)]
    obs_p = [o for o, _ in resets]
    rng = np.random.default_rng(1)
    ends = 0
    for t in range(2 * CYCLES + 5):
        assert_same(batched.state(), np.stack([env.state() for env in plain]), f"state {t}")
        for k in range(K):
            for i, agent in enumerate(agents):
                assert_same(_row(obs_b, k, i), obs_p[k][agent], f"step {t} slot {k} {agent}")
        actions = _actions(rng, action_format == "directions")
        obs_b, rewards, terminated, truncated, info_b = batched.step(actions)
        for k, env in enumerate(plain):
            o, r, te, tr, info = env.step({a: int(actions[k, i]) for i, a in enumerate(agents)})
            for i, agent in enumerate(agents):
                assert rewards[k, i] == r[agent], (t, k, agent)
                assert terminated[k] == te[agent] and truncated[k] == tr[agent], (t, k)
                for key, value in info[agent].items():
                    assert_same(info_b[key][k, i], value, f"info {key} step {t} slot {k}")
            if not env.agents:  # the batched slot was reset in the same step
                ends += 1
                final = batched.final
                assert final is not None and k in final.slots.tolist()
                row = final.slots.tolist().index(k)
                for i, agent in enumerate(agents):
                    assert_same(_row(final.observations, row, i), o[agent], f"final {t} {k}")
                o, _ = env.reset()
            obs_p[k] = o
    assert ends >= 2 * K


def test_an_int_seed_seeds_slot_k_with_seed_plus_k_and_k_seeds_are_taken() -> None:
    one = BatchedExplorationEnv(2, observation_format="flat")
    two = BatchedExplorationEnv(2, observation_format="flat")
    a, _ = one.reset(seed=7)
    b, _ = two.reset(seed=[7, 8])
    np.testing.assert_array_equal(a, b)
    assert one.keys == two.keys and one.keys[0] != one.keys[1]
    c, _ = two.reset(seed=[8, 7])
    np.testing.assert_array_equal(c[0], a[1])
    with pytest.raises(ValueError, match=r"seed must be an int or 2 ints"):
        two.reset(seed=[1, 2, 3])


def test_each_slot_takes_its_own_options_and_a_wrong_count_is_refused() -> None:
    env = BatchedExplorationEnv(3, observation_format="flat")
    wanted = [{"map": 4, "condition": "comm-0", "start": "top-left", "replicate": 0},
              {"map": 9, "condition": "comm-80", "start": "bottom-right", "replicate": 1},
              {"map": 4}]  # fmt: skip
    env.reset(seed=0, options=wanted)
    ds = env.ds
    for key, options in zip(env.keys[:2], wanted[:2], strict=True):
        assert key is not None
        assert (
            key.map_index,
            ds.conditions[key.condition].name,
            ds.manifest.start_corners[key.start],
            key.replicate,
        ) == tuple(options.values())
    assert env.keys[2] is not None and env.keys[2].map_index == 4
    single = ExplorationEnv(observation_format="flat")
    single.reset(options=wanted[1])
    np.testing.assert_array_equal(env.team().local_maps[1], np.stack(
        [single.observe_robot(i).local_map for i in range(3)]))  # fmt: skip
    with pytest.raises(ValueError, match=r"options must be one dict or 3 \(one per slot\), got 2"):
        env.reset(options=wanted[:2])


def test_bad_actions_name_the_slot_robot_and_value() -> None:
    env = BatchedExplorationEnv(2, observation_format="flat")
    env.reset(seed=0)
    actions = np.zeros((2, 3), dtype=np.int64)
    actions[1, 2] = 9
    with pytest.raises(ValueError, match=r"slot 1, robot 2: move 9 is not in 0\.\.8"):
        env.step(actions)
    with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
        env.step(np.zeros((3, 2), dtype=np.int64))
    with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
        env.step(np.full((2, 3), 0.5))
    with pytest.raises(ValueError, match=r"num_envs must be a positive"):
        BatchedExplorationEnv(0)
    with pytest.raises(ValueError, match=r"observation_format 'pixels' is not one of"):
        BatchedExplorationEnv(2, observation_format="pixels")


def test_strict_refuses_a_masked_direction_naming_slot_robot_and_mask() -> None:
    env = BatchedExplorationEnv(2, action_format="directions", strict=True)
    env.reset(seed=3)
    masks = env.action_masks()
    slot, robot = (int(v) for v in np.argwhere((masks == 0).any(-1) & (masks == 1).any(-1))[0])
    actions = masks.argmax(-1)  # open everywhere
    actions[slot, robot] = int(np.flatnonzero(masks[slot, robot] == 0)[0])
    allowed = np.flatnonzero(masks[slot, robot]).tolist()
    with pytest.raises(
        ValueError, match=rf"slot {slot}, robot {robot}: .* allows {re.escape(str(allowed))}"
    ):
        env.step(actions)
    env.step(masks.argmax(-1))  # the open ones pass
