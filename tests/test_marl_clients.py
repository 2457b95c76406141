"""MARL libraries take the environment as it is, unmocked: SuperSuit's vector environments and
transforms, TorchRL's ``PettingZooWrapper`` (its spec check, seeded rollouts) and
``ParallelEnv``, BenchMARL's task and models, Stable-Baselines3's CnnPolicy. Each library's
result is compared with the plain environment played with the same seeds and actions, so a
wrapper that drops, reorders or reseeds anything fails here.
The libraries are the ``marl`` extra (``pyproject.toml``), which ``.[dev]`` installs."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import supersuit as ss
import torch
from tensordict import TensorDictBase
from torchrl.envs import Compose, ParallelEnv, PettingZooWrapper, TransformedEnv
from torchrl.envs.utils import check_env_specs

from benchmark.dataset import load_dataset
from benchmark.envs import ExplorationEnv, mre_exploration_v1

DS = load_dataset("usar-v1")
AGENTS = ["robot_0", "robot_1", "robot_2"]
CYCLES = 20  # short episodes, so that every run below crosses a reset


def _env(**kwargs: Any) -> ExplorationEnv:
    return mre_exploration_v1.parallel_env(dataset=DS, max_cycles=CYCLES, **kwargs)


def _plain_play(
    fmt: str, seed: int, moves: np.ndarray, skip: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plain env played with ``moves[t, robot]``, reset with ``seed`` first (then ``skip``
    more times) and without one after each episode (what vector environments do). Robot by
    robot for each step: the observations it acted on, those it returned (an episode's last at
    its end) and the rewards."""
    env = _env(observation_format=fmt)
    obs, _ = env.reset(seed=seed)
    for _ in range(skip):
        obs, _ = env.reset()
    before, after, rewards = [], [], []
    for step in moves:
        before.append(np.stack([obs[a] for a in AGENTS]))
        obs, rew, _, _, _ = env.step(dict(zip(AGENTS, step.tolist(), strict=True)))
        after.append(np.stack([obs[a] for a in AGENTS]))
        rewards.append([rew[a] for a in AGENTS])
        if not env.agents:
            obs, _ = env.reset()
    return np.array(before), np.array(after), np.array(rewards)


# ---------------------------------------------------------------------------------- SuperSuit


def _supersuit_play(fmt: str, seed: int, moves: np.ndarray) -> tuple[list, list]:
    vec = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(_env(observation_format=fmt)), 2, num_cpus=0,
        base_class="gymnasium",
    )  # fmt: skip
    obs, _ = vec.reset(seed=seed)
    observations, rewards = [obs], []
    for step in moves:
        obs, rew, _, _, _ = vec.step(step)
        observations.append(obs)
        rewards.append(rew)
    vec.close()
    return observations, rewards


@pytest.mark.parametrize("fmt", ["flat", "image"])
def test_supersuit_vector_env_rows_are_the_plain_envs_robots_seeded(fmt: str) -> None:
    """Two copies of the env, three robots each: six rows, row 3k + i robot i of copy k, which
    SuperSuit seeds ``seed + k``. 45 steps cross two resets of each copy."""
    moves = np.random.default_rng(7).integers(9, size=(45, 6))
    observations, rewards = _supersuit_play(fmt, 3, moves)
    space = _env(observation_format=fmt).observation_space("robot_0")
    assert observations[0].shape == (6, *space.shape) and observations[0].dtype == np.float32
    for copy in (0, 1):
        rows = slice(3 * copy, 3 * copy + 3)
        plain_obs, _, plain_rew = _plain_play(fmt, 3 + copy, moves[:, rows])
        for t, obs in enumerate(observations[:-1]):  # after an episode, the next one's first
            np.testing.assert_array_equal(obs[rows], plain_obs[t], err_msg=f"step {t}")
            assert all(space.contains(o) for o in obs[rows])
        np.testing.assert_allclose(np.array(rewards)[:, rows], plain_rew, rtol=1e-6)
    assert not np.array_equal(observations[1][:3], observations[1][3:])  # two episodes
    again, again_rew = _supersuit_play(fmt, 3, moves)
    assert all(np.array_equal(a, b) for a, b in zip(observations, again, strict=True))
    assert np.array_equal(rewards, again_rew)


def test_supersuit_frame_skip_repeats_the_action_and_sums_the_rewards() -> None:
    skipped = ss.frame_skip_v0(_env(observation_format="flat"), 3)
    plain = _env(observation_format="flat")
    obs, _ = skipped.reset(seed=5)
    plain_obs, _ = plain.reset(seed=5)
    moves = np.random.default_rng(1).integers(9, size=(7, 3))
    steps = 0
    while skipped.agents:
        action = dict(zip(AGENTS, moves[steps].tolist(), strict=True))
        obs, rew, term, trunc, _ = skipped.step(action)
        total = dict.fromkeys(AGENTS, 0.0)
        for _ in range(3):
            if not plain.agents:
                break
            plain_obs, plain_rew, plain_term, plain_trunc, _ = plain.step(action)
            total = {a: total[a] + plain_rew[a] for a in AGENTS}
        steps += 1
        for a in AGENTS:
            np.testing.assert_array_equal(obs[a], plain_obs[a])
            assert rew[a] == pytest.approx(total[a])
            assert (term[a], trunc[a]) == (plain_term[a], plain_trunc[a])
    assert steps == 7 and not plain.agents  # 20 cycles in steps of 3: the last one cut short


def test_supersuit_frame_stack_normalize_and_agent_indicator_hold_the_plain_observation() -> None:
    plain = _env(observation_format="flat")
    space = plain.observation_space("robot_0")
    length = space.shape[0]
    stacked = ss.frame_stack_v1(_env(observation_format="flat"), 3)
    normalised = ss.normalize_obs_v0(_env(observation_format="flat"))
    # agent_indicator_v0 writes the space's largest bound (t_max, on flat) as the indicator, past
    # the bound it declares for it (the smallest): normalised first, both are 1.
    indicated = ss.agent_indicator_v0(ss.normalize_obs_v0(_env(observation_format="flat")))
    envs = (plain, stacked, normalised, indicated)
    history = []
    moves = np.random.default_rng(2).integers(9, size=(4, 3))
    for t in range(5):
        if t == 0:
            outs = [e.reset(seed=11)[0] for e in envs]
        else:
            action = dict(zip(AGENTS, moves[t - 1].tolist(), strict=True))
            outs = [e.step(action)[0] for e in envs]
        base, stack, norm, ind = outs
        history.append(base)
        for i, a in enumerate(AGENTS):
            assert stack[a].shape == (3 * length,)
            frames = [history[k][a] if k >= 0 else np.zeros(length) for k in range(t - 2, t + 1)]
            np.testing.assert_array_equal(stack[a], np.concatenate(frames))
            expected = (base[a] - space.low) / (space.high - space.low)
            np.testing.assert_allclose(norm[a], expected, rtol=1e-6)
            assert norm[a].min() >= 0 and norm[a].max() <= 1
            np.testing.assert_array_equal(ind[a][:length], norm[a])
            np.testing.assert_array_equal(ind[a][length:], np.eye(3)[i])
            assert indicated.observation_space(a).contains(ind[a])


# ---------------------------------------------------------------------------------- TorchRL


def _wrapped(seed: int | None = None, **kwargs: Any) -> PettingZooWrapper:
    return PettingZooWrapper(_env(**kwargs), categorical_actions=True, return_state=True, seed=seed)


class SeededPolicy:
    """Uniform moves from a ``torch.Generator`` of its own (or uniform over each robot's open
    directions, where the observation carries an action mask)."""

    def __init__(self, seed: int) -> None:
        self.generator = torch.Generator().manual_seed(seed)

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        batch = td.batch_size
        if ("robot", "action_mask") in td.keys(True):
            mask = td["robot", "action_mask"].reshape(-1, 8).float()
            open_or_stay = torch.where(mask.sum(-1, keepdim=True) > 0, mask, 1.0)
            action = torch.multinomial(open_or_stay, 1, generator=self.generator)
        else:
            action = torch.randint(9, (int(np.prod(batch)) * 3,), generator=self.generator)
        td["robot", "action"] = action.reshape(*batch, 3)
        return td


@pytest.mark.parametrize("action_format", ["moves", "directions"])
@pytest.mark.parametrize("fmt", ["dict", "image", "flat"])
def test_torchrl_wrapper_passes_check_env_specs(fmt: str, action_format: str) -> None:
    env = _wrapped(seed=0, observation_format=fmt, action_format=action_format)
    check_env_specs(env)
    assert env.group_map == {"robot": AGENTS}
    assert env.full_action_spec["robot", "action"].space.n == (
        8 if action_format == "directions" else 9
    )
    state = env.observation_spec["state"]
    assert state.shape == _env(observation_format=fmt).state_space.shape


def test_torchrl_seeded_rollouts_are_identical_and_are_the_plain_env() -> None:
    """45 steps with ``break_when_any_done=False`` cross two resets. The wrapper's seed is the
    env's ``reset(seed)``, and the rollout's own reset draws the next episode from it; its
    actions are the robots' moves, its rewards the env's."""

    def rollout(seed: int) -> TensorDictBase:
        env = _wrapped(seed=seed, observation_format="flat")
        return env.rollout(45, policy=SeededPolicy(0), break_when_any_done=False)

    first, second = rollout(4), rollout(4)
    assert first.batch_size == (45,)
    assert (first == second).all()
    moves = first["robot", "action"].numpy()
    plain_obs, plain_next, plain_rew = _plain_play("flat", 4, moves, skip=1)
    np.testing.assert_array_equal(first["robot", "observation"].numpy(), plain_obs)
    np.testing.assert_array_equal(first["next", "robot", "observation"].numpy(), plain_next)
    np.testing.assert_allclose(
        first["next", "robot", "reward"].squeeze(-1).numpy(), plain_rew, rtol=1e-6
    )
    done = first["next", "done"].squeeze(-1).numpy()
    assert done.nonzero()[0].tolist() == [CYCLES - 1, 2 * CYCLES - 1]
    assert not (first == rollout(5)).all()


def test_torchrl_directions_carry_the_mask_and_masked_rollouts_run() -> None:
    env = _wrapped(seed=2, observation_format="image", action_format="directions")
    td = env.rollout(30, policy=SeededPolicy(1), break_when_any_done=False)
    masks, actions = td["robot", "action_mask"], td["robot", "action"]
    assert masks.shape == (30, 3, 8) and masks.dtype == torch.bool
    chosen = masks.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
    assert (chosen | ~masks.any(-1)).all()  # every action open, or none was
    assert masks.any() and not masks.all()
    # Without a policy TorchRL samples from the spec, which the wrapper masks the same way.
    env.rollout(30, break_when_any_done=False)


def _make_wrapped() -> PettingZooWrapper:
    return _wrapped(observation_format="flat")


@pytest.mark.slow
def test_torchrl_parallel_env_of_two_wrapped_envs_is_seeded() -> None:
    """Two worker processes; seeded twice, the same two trajectories, one per worker."""
    env = ParallelEnv(2, _make_wrapped)
    try:
        env.set_seed(9)
        first = env.rollout(25, policy=SeededPolicy(3), break_when_any_done=False)
        env.set_seed(9)
        second = env.rollout(25, policy=SeededPolicy(3), break_when_any_done=False)
    finally:
        env.close()
    assert first.batch_size == (2, 25)
    assert first["next", "robot", "reward"].shape == (2, 25, 3, 1)
    assert (first == second).all()
    assert not torch.equal(first[0]["robot", "observation"], first[1]["robot", "observation"])
    # Worker 0 plays the plain env seeded 9 (set_seed's reset, then the rollout's) with its moves.
    moves = first[0]["robot", "action"].numpy()
    plain_obs, _, plain_rew = _plain_play("flat", 9, moves, skip=1)
    np.testing.assert_array_equal(first[0]["robot", "observation"].numpy(), plain_obs)
    np.testing.assert_allclose(
        first[0]["next", "robot", "reward"].squeeze(-1).numpy(), plain_rew, rtol=1e-6
    )


# ---------------------------------------------------------------------------------- BenchMARL

BACKENDS = ("batched", "pettingzoo")


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("action_format", ["moves", "directions"])
def test_benchmarl_task_class_builds_the_env_and_names_its_parts(
    action_format: str, backend: str
) -> None:
    """The task class the package ships (benchmark/envs/benchmarl_task.py), on either backend;
    its training is tests/test_marl_recipes.py's."""
    from benchmark.envs.benchmarl_task import ExplorationTask

    config = {"dataset": DS, "max_cycles": 30, "observation_format": "flat", "backend": backend}
    task = ExplorationTask.EXPLORATION.get_task(config={**config, "action_format": action_format})
    env = task.get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")()
    assert task.group_map(env) == {"robot": AGENTS} and task.max_steps(env) == 30
    assert task.supports_discrete_actions() and not task.supports_continuous_actions()
    leaves = set(task.observation_spec(env).keys(True, True))
    nested = action_format == "directions"  # the Dict of observation and mask
    assert leaves == {
        ("robot", "observation", "observation") if nested else ("robot", "observation")
    }
    assert set(task.state_spec(env).keys()) == {"state"}
    assert ("robot", "info", "team_coverage") in task.info_spec(env).keys(True, True)
    mask = task.action_mask_spec(env)
    if action_format == "moves":
        assert mask is None
    else:
        assert mask is not None and mask["robot", "action_mask"].shape == (3, 8)
    assert task.action_spec(env)["robot", "action"].space.n == (8 if nested else 9)


def test_benchmarl_task_backend_is_batched_by_default_and_checked() -> None:
    from benchmark.envs.batched_torchrl import BatchedTorchRLEnv
    from benchmark.envs.benchmarl_task import ExplorationTask

    task = ExplorationTask.EXPLORATION.get_task(config={"dataset": DS, "max_cycles": 30})
    env = task.get_env_fun(num_envs=4, continuous_actions=False, seed=0, device="cpu")()
    assert isinstance(env, BatchedTorchRLEnv) and env.batch_size == (4,)
    assert env.core.reward.name == "explore"  # v1's default, as the pettingzoo backend's
    bad = ExplorationTask.EXPLORATION.get_task(config={"dataset": DS, "backend": "vmas"})
    with pytest.raises(ValueError, match=r"'backend' is 'vmas', not one of"):
        bad.get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")


def _task_env(**config: Any) -> tuple[Any, TransformedEnv]:
    """The task and its env as BenchMARL builds it: the task's transforms on its env (one
    slot of the batched backend, or the wrapped ParallelEnv)."""
    from benchmark.envs.benchmarl_task import ExplorationTask

    task = ExplorationTask.EXPLORATION.get_task(
        config={"dataset": DS, "max_cycles": CYCLES, **config}
    )
    env = task.get_env_fun(num_envs=1, continuous_actions=False, seed=3, device="cpu")()
    return task, TransformedEnv(env, Compose(*task.get_env_transforms(env)))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(("fmt", "layout"), [("dict", "chw"), ("image", "hwc"),
                                             ("egocentric", "hwc")])  # fmt: skip
def test_benchmarl_task_hands_its_models_float_leaves_they_take(
    fmt: str, layout: str, backend: str
) -> None:
    """BenchMARL's MLP takes [agents, features] leaves, its CNN [agents, X, Y, C], as floats:
    the task's transforms flatten the dict (and its state) and scale hwc planes to 0 .. 1, the
    values the plain env's (the env seeded 3, then the rollout's reset: the next episode), on
    both backends (the batched one's first slot)."""
    task, env = _task_env(observation_format=fmt, image_layout=layout, backend=backend)
    rollout = env.rollout(3, policy=SeededPolicy(0), break_when_any_done=False)
    first = rollout[0, 0] if backend == "batched" else rollout[0]
    check_env_specs(env)
    specs = task.observation_spec(env)
    state = task.state_spec(env)["state"]
    assert state.dtype == torch.float32
    for key in specs.keys(True, True):
        assert specs[key].dtype == torch.float32
        assert len(specs[key].shape) == (2 if fmt == "dict" else 4)
    plain = _env(observation_format=fmt, image_layout=layout)
    plain.reset(seed=3)
    obs, _ = plain.reset()
    if fmt == "dict":
        assert len(state.shape) == 1
        maps = np.stack([obs[a]["local_map"] for a in AGENTS]).reshape(3, -1)
        np.testing.assert_array_equal(first["robot", "observation", "local_map"], maps)
        np.testing.assert_array_equal(first["state"], plain.state().ravel())
        unreachable = first["robot", "observation", "goal_unreachable"]
        assert unreachable.shape == (3, 2)  # TorchRL's one-hot of Discrete(2)
    else:
        images = np.stack([obs[a] for a in AGENTS]).astype(np.float32) / 255
        np.testing.assert_allclose(first["robot", "observation"], images, rtol=1e-6)
        np.testing.assert_allclose(first["state"], plain.state() / 255, rtol=1e-6)
        assert 0 < images.max() <= 1


def _small(config: Any) -> Any:
    """A BenchMARL model config made small enough to train in a test."""
    if hasattr(config, "cnn_num_cells"):
        config.cnn_num_cells, config.cnn_strides, config.mlp_num_cells = [8, 8], 2, [16]
    else:
        config.num_cells = [32]
    return config


@pytest.mark.slow
@pytest.mark.parametrize(("fmt", "layout", "model"), [("dict", "chw", "mlp"),
                         ("image", "hwc", "cnn"), ("egocentric", "hwc", "cnn")])  # fmt: skip
def test_benchmarl_mappo_trains_an_iteration(
    tmp_path: Any, fmt: str, layout: str, model: str
) -> None:
    """BenchMARL's own MAPPO with its MLP on ``dict`` (its MLP refused the dict's leaves) and
    its CNN on hwc planes (it refused ``image``'s chw: negative dimension -448): one
    iteration collects its frames and changes the policy's weights."""
    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.cnn import Cnn, CnnConfig
    from benchmarl.models.mlp import Mlp, MlpConfig

    from benchmark.envs.benchmarl_task import ExplorationTask

    task = ExplorationTask.EXPLORATION.get_task(
        config={"dataset": DS, "max_cycles": CYCLES, "observation_format": fmt,
                "image_layout": layout}
    )  # fmt: skip
    config = ExperimentConfig.get_from_yaml()
    config.sampling_device = config.train_device = config.buffer_device = "cpu"
    config.max_n_iters, config.max_n_frames = 1, None
    config.on_policy_collected_frames_per_batch = 40
    config.on_policy_n_envs_per_worker, config.on_policy_minibatch_size = 1, 20
    config.on_policy_n_minibatch_iters = 1
    config.evaluation = config.render = config.create_json = config.checkpoint_at_end = False
    config.loggers, config.save_folder = [], str(tmp_path)
    model_config = CnnConfig if model == "cnn" else MlpConfig
    experiment = Experiment(
        task=task, algorithm_config=MappoConfig.get_from_yaml(),
        model_config=_small(model_config.get_from_yaml()),
        critic_model_config=_small(model_config.get_from_yaml()), seed=0, config=config,
    )  # fmt: skip
    kind = Cnn if model == "cnn" else Mlp
    assert any(isinstance(m, kind) for m in experiment.policy.modules())
    before = [p.detach().clone() for p in experiment.policy.parameters()]
    experiment.run()
    assert experiment.n_iters_performed == 1 and experiment.total_frames == 40
    after = list(experiment.policy.parameters())
    assert all(torch.isfinite(p).all() for p in after)
    assert any(not torch.equal(b, a) for b, a in zip(before, after, strict=True))


# ---------------------------------------------------------------------------------- SB3


def test_sb3_takes_hwc_planes_as_images_and_chw_only_as_normalised_ones() -> None:
    """SB3's CnnPolicy asks ``is_image_space``: uint8, 0 .. 255 (hwc), or, with
    ``normalize_images=False``, any 3-d Box (chw's float32 0 .. 1)."""
    from stable_baselines3.common.preprocessing import is_image_space

    for fmt in ("image", "egocentric"):
        assert is_image_space(_env(observation_format=fmt, image_layout="hwc").observation_space(
            "robot_0"))  # fmt: skip
        chw = _env(observation_format=fmt).observation_space("robot_0")
        assert not is_image_space(chw) and is_image_space(chw, normalized_image=True)


def _sb3_vec(dataset: Any) -> Any:
    """Robots of one egocentric hwc env as an SB3 vector env, through SuperSuit."""
    env = mre_exploration_v1.parallel_env(
        dataset=dataset, max_cycles=CYCLES, observation_format="egocentric", image_layout="hwc"
    )
    return ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(env), 1, num_cpus=0, base_class="stable_baselines3"
    )


@pytest.mark.slow
def test_sb3_cnn_policy_learns_on_egocentric_and_plays_another_tracks_maps() -> None:
    """PPO's CnnPolicy (NatureCNN, 36 px at least: egocentric is 37) learns a few steps on
    usar-v1's 20x20 maps, then the same network acts on floorplan-v1's 40x40 ones and on
    large-v1's 100x100 and 200x200 ones."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.torch_layers import NatureCNN
    from stable_baselines3.common.utils import set_random_seed

    train = _sb3_vec(DS)
    # SuperSuit's SB3 wrapper has no seed() for PPO(seed=...): seed the copies and networks.
    train.venv.reset(seed=0)
    set_random_seed(0)
    model = PPO("CnnPolicy", train, n_steps=16, batch_size=24, n_epochs=1, device="cpu")
    assert isinstance(model.policy.features_extractor, NatureCNN)
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=48)
    after = list(model.policy.parameters())
    assert any(not torch.equal(b, a) for b, a in zip(before, after, strict=True))
    for track in ("floorplan-v1", "large-v1"):  # 40x40; 100x100 and 200x200 in one env
        other = _sb3_vec(load_dataset(track))
        assert other.observation_space == train.observation_space
        obs = other.reset()
        actions, _ = model.predict(obs, deterministic=True)
        assert actions.shape == (3,) and all(0 <= a < 9 for a in actions)
        other.step(actions)
        other.close()
    train.close()
