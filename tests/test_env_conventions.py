"""The environment follows the Farama conventions: PettingZoo's own tests (AEC and parallel),
the versioned module, metadata, stable spaces, rendering and Gymnasium's seeding."""

from __future__ import annotations

import functools
import itertools
import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from pettingzoo import AECEnv
from pettingzoo.test import api_test, max_cycles_test, render_test, seed_test, state_test

import benchmark.envs
from benchmark.dataset import load_dataset
from benchmark.envs import ExplorationEnv, mre_exploration_v1, mre_exploration_v2
from benchmark.envs.arrays import FORMATS
from benchmark.envs.draws import FRESH_REPLICATES
from benchmark.envs.exploration import ACTION_FORMATS
from benchmark.sim.schedule import EpisodeKey

DS = load_dataset("usar-v1")


def _env(**kwargs: object) -> AECEnv:
    return mre_exploration_v2.env(dataset=DS, **kwargs)


FORMAT_PAIRS = list(itertools.product(FORMATS, ACTION_FORMATS))
"""Every observation format (new ones included as they are registered) with every action format:
PettingZoo's tests run on each, unwrapped. Those that sample actions without a mask
(``max_cycles_test``, ``state_test``) hand ``directions`` masked ones too."""

pairs = pytest.mark.parametrize(("observation_format", "action_format"), FORMAT_PAIRS)


def _formats(observation_format: str, action_format: str) -> SimpleNamespace:
    """The module's two functions with these formats, as PettingZoo's tests take a module."""
    kwargs = {"dataset": DS, "observation_format": observation_format,
              "action_format": action_format}  # fmt: skip
    return SimpleNamespace(
        parallel_env=functools.partial(mre_exploration_v2.parallel_env, **kwargs),
        env=functools.partial(mre_exploration_v2.env, **kwargs),
    )


def test_the_versioned_modules_and_the_package_give_both_forms() -> None:
    for module in (mre_exploration_v1, mre_exploration_v2):
        par = module.parallel_env(dataset=DS)
        assert isinstance(par, ExplorationEnv)
        assert par.metadata["name"] == module.__name__.split(".")[-1] == module.metadata["name"]
        assert par.metadata["render_modes"] == ["rgb_array"] and par.metadata["render_fps"] > 0
        assert module.env(dataset=DS).metadata["name"] == module.metadata["name"]
    assert isinstance(benchmark.envs.env(dataset=DS), AECEnv)
    assert benchmark.envs.parallel_env is mre_exploration_v2.parallel_env


def test_v1_keeps_its_default_reward_and_v2_has_the_score() -> None:
    assert mre_exploration_v1.parallel_env(dataset=DS).reward.name == "explore"
    assert mre_exploration_v2.parallel_env(dataset=DS).reward.name == "score"
    # A reward or the thesis' weights given to v1 are taken as they are.
    assert mre_exploration_v1.parallel_env(dataset=DS, reward="score").reward.name == "score"
    assert mre_exploration_v1.parallel_env(dataset=DS, w_new=0.5).reward.name == "thesis"


@pairs
def test_pettingzoo_aec_api_test(observation_format: str, action_format: str) -> None:
    env = _formats(observation_format, action_format).env(max_cycles=40)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # api_test passes an option no environment knows
        api_test(env, num_cycles=60)


@pairs
def test_pettingzoo_aec_seed_test(observation_format: str, action_format: str) -> None:
    seed_test(functools.partial(_formats(observation_format, action_format).env), num_cycles=60)


def test_pettingzoo_max_cycles_test_on_the_module() -> None:
    """PettingZoo's test calls ``mod.parallel_env(max_cycles=4)`` and ``mod.env(max_cycles=4)``
    on the module itself; the dataset keyword is left at its default, ``usar-v1``."""
    max_cycles_test(mre_exploration_v1)


@pairs
def test_pettingzoo_max_cycles_test(observation_format: str, action_format: str) -> None:
    max_cycles_test(_formats(observation_format, action_format))


@pairs
def test_pettingzoo_state_test(observation_format: str, action_format: str) -> None:
    mod = _formats(observation_format, action_format)
    state_test(mod.env(max_cycles=30), mod.parallel_env(), num_cycles=30)


@pairs
def test_pettingzoo_render_test(observation_format: str, action_format: str) -> None:
    """Unwrapped: render_test builds its first env with ``render_mode="human"`` only to read
    ``metadata["render_modes"]`` (it warns and draws nothing), then tests every declared mode."""
    mod = _formats(observation_format, action_format)
    with pytest.warns(UserWarning, match="render_mode 'human' draws nothing here"):
        render_test(functools.partial(mod.env, max_cycles=10))


def test_render_draws_the_team_s_episode_so_far() -> None:
    env = ExplorationEnv(DS, render_mode="rgb_array")
    env.reset(seed=2)
    first = env.render()
    for _ in range(15):
        env.step({a: 3 for a in env.agents})
    later = env.render()
    assert isinstance(first, np.ndarray) and isinstance(later, np.ndarray)
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    assert first.shape == later.shape and not np.array_equal(first, later)
    plain = ExplorationEnv(DS)
    plain.reset(seed=2)
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert plain.render() is None


def test_an_unknown_render_mode_or_max_cycles_is_refused_with_its_value() -> None:
    with pytest.raises(
        ValueError, match=r"render_mode 'ansi' is not None or one of \['rgb_array'\]"
    ):
        ExplorationEnv(DS, render_mode="ansi")
    with pytest.warns(UserWarning, match="render_mode 'human' draws nothing here: use 'rgb_array'"):
        assert ExplorationEnv(DS, render_mode="human").render_mode is None
    with pytest.raises(ValueError, match="max_cycles must be a positive number of steps, got 0"):
        ExplorationEnv(DS, max_cycles=0)


def test_max_cycles_truncates_and_t_max_bounds_it() -> None:
    env = ExplorationEnv(DS, max_cycles=5)
    env.reset(seed=0)
    for step in range(1, 6):
        *_, truncations, _ = env.step({})
        assert all(truncations.values()) == (step == 5)
    assert env.agents == []
    assert ExplorationEnv(DS, max_cycles=10**6).max_cycles == DS.rules.t_max


def test_space_objects_are_stable_and_each_agent_has_its_own() -> None:
    env = ExplorationEnv(DS)
    a, b = env.possible_agents[:2]
    assert env.observation_space(a) is env.observation_space(a)
    assert env.action_space(a) is env.action_space(a)
    assert env.state_space is env.state_space
    assert env.observation_space(a) is not env.observation_space(b)
    assert env.action_space(a) is not env.action_space(b)
    obs, _ = env.reset(seed=0)
    assert env.observation_space(a) is env.observation_spaces[a]
    assert env.observation_space(a).contains(obs[a])


def _keys(env: ExplorationEnv, seeds: list[int | None]) -> list[EpisodeKey | None]:
    out = []
    for seed in seeds:
        env.reset(seed=seed)
        out.append(env.key)
    return out


def test_a_seed_fixes_the_whole_sequence_of_episodes_after_it() -> None:
    """Gymnasium's seeding: ``reset(seed=s)`` seeds ``np_random``, ``reset()`` goes on with it."""
    seeds: list[int | None] = [7, None, None, None]
    first = _keys(ExplorationEnv(DS), seeds)
    assert first == _keys(ExplorationEnv(DS), seeds)
    assert len(set(first)) == 4  # reset() draws on, never the seeded episode again
    env = ExplorationEnv(DS)
    assert _keys(env, [3, None, 7, None, None, None])[2:] == first  # a reseed starts afresh
    assert isinstance(env.np_random, np.random.Generator) and env.np_random_seed == 7


def test_rollouts_after_unseeded_resets_repeat_with_the_seed() -> None:
    def rollout(env: ExplorationEnv) -> list:
        out = []
        for seed in (11, None, None):
            obs, _ = env.reset(seed=seed)
            for t in range(20):
                obs, rewards, *_ = env.step({a: (t + i) % 9 for i, a in enumerate(env.agents)})
            out.append((obs, rewards))
        return out

    assert data_equivalence(rollout(ExplorationEnv(DS)), rollout(ExplorationEnv(DS)))


def test_an_explicit_seed_draws_what_it_always_drew() -> None:
    """``reset(seed=s)`` is the map, condition, start and replicate of ``default_rng(s)`` drawn
    in that order, as before the generator persisted (DME-DRL's training relies on it)."""
    env = ExplorationEnv(DS)
    for seed in (0, 5, 2**40):
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        expected = EpisodeKey(
            "train",
            int(rng.integers(DS.split_size("train"))),
            int(rng.choice(env.condition_indices)),
            int(rng.integers(4)),
            int(FRESH_REPLICATES + rng.integers(1 << 30)),
        )
        assert env.key == expected


def test_before_any_seed_one_entropy_generator_is_made_and_continued() -> None:
    env = ExplorationEnv(DS)
    env.reset()
    generator = env.np_random
    env.reset()
    assert env.np_random is generator and env.np_random_seed >= 0
    env.np_random = np.random.default_rng(1)
    assert env.np_random_seed == -1
