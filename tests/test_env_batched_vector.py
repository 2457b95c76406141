"""The batched env's agents as a Gymnasium vector env and an SB3 ``VecEnv``, against what they
replace: SuperSuit's ``concat_vec_envs_v1(pettingzoo_env_to_vec_env_v1(env), K)`` of seeded
ParallelEnvs, row for row and step for step (observations, rewards, ends, infos) on every
observation and action format, and K ParallelEnvs seeded s + k for what SuperSuit drops (an
ended episode's last infos) or does its own way (SB3's ``terminal_observation`` and
``TimeLimit.truncated``). Then SB3's PPO learns on the adapter, reproducibly."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import supersuit as ss
from env_comparisons import assert_same
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from benchmark.envs.arrays import FORMATS
from benchmark.envs.batched import BatchedExplorationEnv
from benchmark.envs.batched_sb3 import SB3VecEnv
from benchmark.envs.batched_vector import AgentVectorEnv, row_of
from benchmark.envs.exploration import ExplorationEnv

K, N = 2, 3
CYCLES = 12
STEPS = 2 * CYCLES + 3
"""Every slot crosses two ends and resets."""
SEED = 30


def _actions(rng: np.random.Generator, obs: Any, directions: bool) -> np.ndarray:
    """Uniform moves, or uniform open directions (0 where none is open), one per row."""
    if not directions:
        return rng.integers(0, 9, size=K * N)
    masks = obs["action_mask"]
    return np.array([rng.choice(np.flatnonzero(m)) if m.any() else 0 for m in masks])


def _plain_step(envs: list[ExplorationEnv], actions: np.ndarray) -> list[tuple]:
    """Each plain env's step (obs, rewards, terminations, infos by agent); reset after an end."""
    out = []
    for k, env in enumerate(envs):
        agents = env.possible_agents
        step = env.step({a: int(actions[k * N + i]) for i, a in enumerate(agents)})
        ended = not env.agents
        out.append((*step, env.reset() if ended else None))
    return out


@pytest.mark.parametrize("action_format", ["moves", "directions"])
@pytest.mark.parametrize("fmt", sorted(FORMATS))
def test_rows_are_supersuits_concat_of_seeded_parallel_envs(fmt: str, action_format: str) -> None:
    kwargs: dict[str, Any] = {
        "observation_format": fmt,
        "action_format": action_format,
        "max_cycles": CYCLES,
    }
    ours = AgentVectorEnv(BatchedExplorationEnv(K, **kwargs))
    theirs = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(ExplorationEnv(**kwargs)), K, num_cpus=0,
        base_class="gymnasium",
    )  # fmt: skip
    plain = [ExplorationEnv(**kwargs) for _ in range(K)]
    agents = plain[0].possible_agents
    obs, infos = ours.reset(seed=SEED)
    ss_obs, ss_infos = theirs.reset(seed=SEED)
    for k, env in enumerate(plain):
        env.reset(seed=SEED + k)
    assert_same(obs, ss_obs, "reset")
    assert all(ours.single_observation_space.contains(row_of(obs, r)) for r in range(K * N))
    rng = np.random.default_rng(4)
    ends = np.zeros(K * N, dtype=int)
    for t in range(STEPS):
        actions = _actions(rng, obs, action_format == "directions")
        obs, rewards, terminated, truncated, infos = ours.step(actions)
        ss_obs, ss_rew, ss_term, ss_trunc, ss_infos = theirs.step(actions)
        steps = _plain_step(plain, actions)
        assert_same(obs, ss_obs, f"step {t}")  # an ended row: its next episode's first
        assert rewards.dtype == np.float64 and np.array_equal(rewards.astype(np.float32), ss_rew)
        exact = [s[1][a] for s in steps for a in agents]
        assert rewards.tolist() == exact, t
        assert_same(terminated, ss_term.astype(bool), f"terminated {t}")
        assert_same(truncated, ss_trunc.astype(bool), f"truncated {t}")
        ended = terminated | truncated
        for r, info in enumerate(ss_infos):  # SuperSuit's: the new episode's, where one ended
            assert ended[r] == ("terminal_observation" in info), (t, r)
            for key, value in info.items():
                if key == "terminal_observation":
                    assert_same(infos["final_obs"][r], value, f"final obs step {t} row {r}")
                else:
                    assert infos[f"_{key}"][r], (t, r, key)
                    assert_same(infos[key][r], np.asarray(value), f"info {key} step {t} row {r}")
        if not ended.any():
            assert "final_obs" not in infos and "final_info" not in infos, t
            continue
        ends += ended
        assert_same(infos["_final_obs"], ended, f"final obs mask {t}")
        assert all(infos["final_obs"][r] is None for r in np.flatnonzero(~ended))
        final_info = infos["final_info"]
        for r in np.flatnonzero(ended):  # the episode's last infos, which SuperSuit drops
            last = steps[r // N][4][agents[r % N]]
            for key, value in last.items():
                assert final_info[f"_{key}"][r], (t, r, key)
                assert_same(final_info[key][r], np.asarray(value), f"final {key} step {t} row {r}")
        assert not any(final_info[f"_{key}"][~ended].any() for key in last), t
    assert (ends == 2).all(), ends
    # An unseeded reset goes on drawing from each slot's generator, as SuperSuit's copies do.
    assert_same(ours.reset()[0], theirs.reset()[0], "unseeded reset")


def test_vector_env_declares_its_rows_spaces_and_same_step_autoreset() -> None:
    vector = AgentVectorEnv(BatchedExplorationEnv(K, observation_format="flat"))
    single = ExplorationEnv(observation_format="flat").observation_space("robot_0")
    assert vector.num_envs == K * N
    assert vector.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert vector.single_observation_space == single
    assert vector.observation_space == batch_space(single, K * N)
    assert vector.action_space == batch_space(vector.single_action_space, K * N)
    obs, _ = vector.reset(seed=[7, 3])  # one seed per slot
    again, _ = AgentVectorEnv(BatchedExplorationEnv(K, observation_format="flat")).reset(seed=3)
    np.testing.assert_array_equal(obs[N:], again[:N])  # slot 1 seeded 3 = slot 0 seeded 3


def test_vector_env_refuses_bad_inputs_by_name() -> None:
    vector = AgentVectorEnv(BatchedExplorationEnv(K, observation_format="flat"))
    with pytest.raises(TypeError, match="env must be a BatchedExplorationEnv, got ExplorationEnv"):
        AgentVectorEnv(ExplorationEnv())  # type: ignore[arg-type]
    vector.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(6,\) \(row k \* 3 \+ i.*got shape \(2, 3\)"):
        vector.step(np.zeros((K, N), dtype=int))
    with pytest.raises(ValueError, match=r"move 9 is not in 0\.\.8"):
        vector.step(np.full(K * N, 9))
    with pytest.raises(ValueError, match="reset_mask"):
        vector.reset(options={"reset_mask": np.ones(K * N, dtype=bool)})
    with pytest.raises(ValueError, match="seed must be an int or 2 ints"):
        vector.reset(seed=list(range(K * N)))


# ------------------------------------------------------------------------------- SB3 adapter


@pytest.mark.parametrize(("fmt", "action_format"), [("flat", "moves"), ("dict", "directions")])
def test_sb3_rows_are_the_plain_envs_in_dummy_vec_envs_terms(fmt: str, action_format: str) -> None:
    """SB3's DummyVecEnv: a done row's info is the episode's last, with its last observation
    and ``TimeLimit.truncated``; its new episode's infos go to ``reset_infos``."""
    kwargs: dict[str, Any] = {
        "observation_format": fmt,
        "action_format": action_format,
        "max_cycles": CYCLES,
    }
    venv = SB3VecEnv(AgentVectorEnv(BatchedExplorationEnv(K, **kwargs)))
    plain = [ExplorationEnv(**kwargs) for _ in range(K)]
    agents = plain[0].possible_agents
    assert venv.seed(SEED) == [SEED, SEED, SEED, SEED + 1, SEED + 1, SEED + 1]
    obs = venv.reset()
    resets = [env.reset(seed=SEED + k) for k, env in enumerate(plain)]
    for r in range(K * N):
        k, a = r // N, agents[r % N]
        assert_same(row_of(obs, r), resets[k][0][a], f"reset row {r}")
        assert_same(venv.reset_infos[r], resets[k][1][a], f"reset info row {r}")
    rng = np.random.default_rng(5)
    done_rows = 0
    for t in range(STEPS):
        actions = _actions(rng, obs, action_format == "directions")
        obs, rewards, dones, infos = venv.step(actions)
        steps = _plain_step(plain, actions)
        assert rewards.dtype == np.float32 and dones.dtype == np.bool_
        for r in range(K * N):
            k, a = r // N, agents[r % N]
            plain_obs, plain_rew, plain_term, plain_trunc, plain_info, fresh = steps[k]
            assert rewards[r] == np.float32(plain_rew[a]) and dones[r] == (fresh is not None)
            info = dict(infos[r])
            assert info.pop("TimeLimit.truncated") == (plain_trunc[a] and not plain_term[a])
            if fresh is None:
                assert_same(row_of(obs, r), plain_obs[a], f"step {t} row {r}")
                assert "terminal_observation" not in info
            else:
                done_rows += 1
                assert_same(info.pop("terminal_observation"), plain_obs[a], f"last obs {t} row {r}")
                assert_same(row_of(obs, r), fresh[0][a], f"next episode's first {t} row {r}")
                assert_same(venv.reset_infos[r], fresh[1][a], f"reset info {t} row {r}")
            assert_same(info, plain_info[a], f"info step {t} row {r}")
    assert done_rows == 2 * K * N


def test_sb3_adapter_is_honest_about_its_shared_env() -> None:
    venv = SB3VecEnv(AgentVectorEnv(BatchedExplorationEnv(K, observation_format="flat")))
    assert venv.get_attr("num_slots") == [K] * (K * N)  # the vector env's, per row
    assert venv.get_attr("max_cycles", indices=[0, 4]) == [300, 300]  # the batched env's
    assert venv.env_is_wrapped(object) == [False] * (K * N)
    assert venv.seed(None) == [None] * (K * N)
    venv.set_attr("max_cycles", 9)
    assert venv.vector.env.max_cycles == 9
    with pytest.raises(ValueError, match=r"set_attr with indices=\[1\]: the 6 rows share one"):
        venv.set_attr("max_cycles", 5, indices=[1])
    with pytest.raises(ValueError, match="env_method with indices=0"):
        venv.env_method("action_masks", indices=0)
    with pytest.raises(ValueError, match=r"seed must be an int or None, got 1\.5"):
        venv.seed(1.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="options must be the same for every row"):
        venv.set_options([{"start": 0}] + [{"start": 1}] * (K * N - 1))


def _ppo_weights(seed: int) -> tuple[int, list[np.ndarray]]:
    from stable_baselines3 import PPO

    batched = BatchedExplorationEnv(K, observation_format="flat", max_cycles=CYCLES)
    model = PPO(
        "MlpPolicy", SB3VecEnv(AgentVectorEnv(batched)), n_steps=8, batch_size=24, n_epochs=2,
        seed=seed, device="cpu", policy_kwargs={"net_arch": [16]},
    )  # fmt: skip
    model.learn(total_timesteps=2 * 8 * K * N)
    return model.num_timesteps, [p.detach().numpy().copy() for p in model.policy.parameters()]


@pytest.mark.slow
def test_sb3_ppo_learns_on_the_adapter_reproducibly() -> None:
    steps, weights = _ppo_weights(1)
    assert steps == 2 * 8 * K * N  # two rollouts of 8 steps of the 6 rows, across an end
    assert all(np.isfinite(w).all() for w in weights)
    again = _ppo_weights(1)[1]
    assert all(np.array_equal(a, b) for a, b in zip(weights, again, strict=True))
