"""The batched env as TorchRL's ``EnvBase`` (benchmark/envs/batched_torchrl.py) against what it
must equal: K ParallelEnvs in TorchRL's ``PettingZooWrapper``, seeded s, s + 1, ..., fed the
same actions. Every key the wrapper hands out (observations, masks, state, rewards, done flags,
infos), before and after each step, across episode ends."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.collectors import SyncDataCollector
from torchrl.envs import PettingZooWrapper
from torchrl.envs.utils import check_env_specs

from benchmark.dataset import load_dataset
from benchmark.envs import ExplorationEnv
from benchmark.envs.batched_torchrl import GROUP, BatchedTorchRLEnv, make_env
from benchmark.perf.collectors import FAST, collector_rate, torch_threads

DS = load_dataset("usar-v1")
CYCLES = 20  # short episodes: a rollout of 45 steps ends two in every slot
FORMATS = [(f, a) for f in ("dict", "image", "flat") for a in ("moves", "directions")]


def _batched(
    k: int, seed: int, fmt: str, action_format: str, return_state: bool = True
) -> BatchedTorchRLEnv:
    return BatchedTorchRLEnv(
        k, seed=seed, dataset=DS, max_cycles=CYCLES, observation_format=fmt,
        action_format=action_format, return_state=return_state,
    )  # fmt: skip


def _wrapped(
    seed: int, fmt: str, action_format: str, return_state: bool = True
) -> PettingZooWrapper:
    env = ExplorationEnv(DS, max_cycles=CYCLES, observation_format=fmt, action_format=action_format)
    return PettingZooWrapper(env, categorical_actions=True, return_state=return_state, seed=seed)


class SeededPolicy:
    """Uniform actions from a ``torch.Generator`` of its own: over each robot's open directions
    where there is a mask (all eight where none is open), over the 9 moves otherwise."""

    def __init__(self, seed: int) -> None:
        self.generator = torch.Generator().manual_seed(seed)

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        shape = td[GROUP].batch_size
        if (GROUP, "action_mask") in td.keys(True):
            mask = td[GROUP, "action_mask"].reshape(-1, 8).float()
            weights = torch.where(mask.sum(-1, keepdim=True) > 0, mask, 1.0)
            action = torch.multinomial(weights, 1, generator=self.generator)
        else:
            action = torch.randint(9, (shape.numel(),), generator=self.generator)
        td[GROUP, "action"] = action.reshape(shape)
        return td


class Replay:
    """The actions of one slot of a batched rollout, step by step."""

    def __init__(self, actions: torch.Tensor) -> None:
        self.actions, self.t = actions, 0

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        td[GROUP, "action"] = self.actions[self.t].clone()
        self.t += 1
        return td


def _assert_same(ours: TensorDictBase, theirs: TensorDictBase, what: str) -> None:
    assert set(ours.keys(True, True)) == set(theirs.keys(True, True)), what
    for key in theirs.keys(True, True):
        a, b = ours[key], theirs[key]
        assert a.dtype == b.dtype and a.shape == b.shape, (what, key, a.dtype, b.dtype)
        assert torch.equal(a, b), (what, key)


@pytest.mark.parametrize(("fmt", "action_format"), FORMATS)
def test_specs_pass_torchrls_check_and_are_the_wrapped_envs_with_k_in_front(
    fmt: str, action_format: str
) -> None:
    env, one = _batched(4, 0, fmt, action_format), _wrapped(0, fmt, action_format)
    check_env_specs(env)
    assert env.batch_size == (4,) and env.group_map == one.group_map == {
        GROUP: ["robot_0", "robot_1", "robot_2"]
    }
    for name in ("full_observation_spec", "full_action_spec", "full_reward_spec"):
        ours, theirs = getattr(env, name), getattr(one, name)
        assert set(ours.keys(True, True)) == set(theirs.keys(True, True)), name
        for key in theirs.keys(True, True):
            assert ours[key].shape == (4, *theirs[key].shape), (name, key)
            if "info" not in key:  # infos are Unbounded of their shape, both
                assert ours[key][0] == theirs[key], (name, key)
    ours, theirs = env.full_done_spec, one.full_done_spec
    assert set(ours.keys(True, True)) == set(theirs.keys(True, True))
    assert all(ours[key][0] == theirs[key] for key in theirs.keys(True, True))
    if action_format == "directions":
        assert env.full_observation_spec[GROUP, "action_mask"].dtype == torch.bool


@pytest.mark.parametrize(("fmt", "action_format"), FORMATS)
def test_a_seeded_rollout_is_k_wrapped_parallel_envs_seeded_s_plus_k(
    fmt: str, action_format: str
) -> None:
    """45 steps of 3 slots seeded 5, 6, 7 with ``break_when_any_done=False``: two episode ends in
    each, where "next" holds the last observation (and state, infos) and the following step the
    new episode's first, as each wrapped env seeded 5 + k gives them."""
    env = _batched(3, 5, fmt, action_format)
    ours = env.rollout(45, policy=SeededPolicy(0), break_when_any_done=False)
    assert ours.batch_size == (3, 45)
    done = ours["next", "done"].squeeze(-1)
    assert done.sum(1).tolist() == [2, 2, 2]
    for k in range(3):
        one = _wrapped(5 + k, fmt, action_format)
        theirs = one.rollout(45, policy=Replay(ours[k][GROUP, "action"]), break_when_any_done=False)
        _assert_same(ours[k], theirs, f"slot {k}")
    if action_format == "directions":
        masks = ours[GROUP, "action_mask"]
        assert masks.any() and not masks.all()
    again = _batched(3, 5, fmt, action_format).rollout(
        45, policy=SeededPolicy(0), break_when_any_done=False
    )
    assert (again == ours).all()


@pytest.mark.parametrize("action_format", ["moves", "directions"])
def test_a_sync_data_collector_runs_it_with_its_random_policy(action_format: str) -> None:
    """TorchRL's collector resets the slots that end through ``step_and_maybe_reset``: each
    batch is K slots x T steps, and a slot's next step starts where its last one ended unless
    that one ended the episode. Its random policy ignores the mask (it samples from a copy of
    the action spec, as with PettingZooWrapper): a masked direction goes to an open sector."""
    env = _batched(3, 1, "flat", action_format)
    collector = SyncDataCollector(env, None, frames_per_batch=3 * 15, total_frames=3 * 45)
    batches = list(collector)
    collector.shutdown()
    assert [b.batch_size for b in batches] == [torch.Size([3, 15])] * 3
    data = torch.cat(batches, dim=1)
    done = data["next", "done"].squeeze(-1)
    assert done.nonzero()[:, 1].tolist() == [CYCLES - 1, 2 * CYCLES - 1] * 3
    obs, after = data[GROUP, "observation"], data["next", GROUP, "observation"]
    if action_format == "directions":
        obs, after = obs["observation"], after["observation"]
        mask, taken = data[GROUP, "action_mask"], data["next", GROUP, "info", "direction_taken"]
        chosen = mask.gather(-1, data[GROUP, "action"].unsqueeze(-1)).squeeze(-1)
        assert not chosen[mask.any(-1)].all()  # some sampled directions were masked
        none_open = taken == -1
        assert torch.equal(none_open, ~mask.any(-1))
        assert mask.gather(-1, taken.long().clamp(min=0).unsqueeze(-1))[~none_open].all()
    went_on = ~done[:, :-1]
    assert torch.equal(obs[:, 1:][went_on], after[:, :-1][went_on])
    assert not torch.equal(obs[:, 1:][~went_on], after[:, :-1][~went_on])  # new episodes


@pytest.mark.parametrize(("fmt", "action_format"), [("flat", "directions"), ("dict", "moves")])
def test_without_the_state_a_rollout_is_the_wrapped_envs_without_it(
    fmt: str, action_format: str
) -> None:
    """``return_state=False`` as PettingZooWrapper's: no ``state`` in the specs or the data,
    every other key as before, step for step, across episode ends."""
    check_env_specs(_batched(2, 5, fmt, action_format, return_state=False))
    env = _batched(2, 5, fmt, action_format, return_state=False)
    assert "state" not in env.observation_spec
    ours = env.rollout(45, policy=SeededPolicy(0), break_when_any_done=False)
    assert "state" not in ours and "state" not in ours["next"]
    for k in range(2):
        one = _wrapped(5 + k, fmt, action_format, return_state=False)
        theirs = one.rollout(45, policy=Replay(ours[k][GROUP, "action"]), break_when_any_done=False)
        _assert_same(ours[k], theirs, f"slot {k}")
    with_state = _batched(2, 5, fmt, action_format).rollout(
        45, policy=SeededPolicy(0), break_when_any_done=False
    )
    assert (with_state.exclude("state", ("next", "state")) == ours).all()
    with pytest.raises(ValueError, match="return_state must be True or False, got 'no'"):
        BatchedTorchRLEnv(2, dataset=DS, return_state="no")  # type: ignore[arg-type]


@pytest.mark.parametrize("action_format", ["moves", "directions"])
def test_outputs_are_tensordicts_of_the_specs_shapes_and_device_and_keep_their_values(
    action_format: str,
) -> None:
    """The step builds its tensordicts unchecked, from views of the batched env's arrays: each
    level has the batch size and device of its spec (a reset, a step, the episode's first
    observations a partial reset hands out), and what one step handed out is not overwritten
    by the next ones (the arrays are fresh every step)."""
    env = _batched(3, 2, "dict", action_format)
    spec, cpu = env.full_observation_spec, torch.device("cpu")

    def check(td: TensorDictBase) -> None:
        assert td.batch_size == (3,) and td.device == cpu
        assert td[GROUP].batch_size == spec[GROUP].shape == (3, 3) and td[GROUP].device == cpu
        observation = td[GROUP, "observation"]
        assert observation.batch_size == (3, 3) and observation.device == cpu
        assert td[GROUP, "info"].batch_size == (3, 3)

    td, kept = env.reset(), []
    check(td)
    policy = SeededPolicy(1)
    for _ in range(CYCLES):
        out, td = env.step_and_maybe_reset(policy(td))
        check(out["next"])
        check(td)
        kept.append((out, out.clone()))
    assert bool(out["next", "done"].all())  # the last step ended every episode: td is a reset
    for out, copy in kept:
        assert (out == copy).all()


def test_set_seed_reseeds_every_slot_as_the_constructor_does() -> None:
    env = _batched(2, 0, "flat", "moves")
    env.set_seed(3)
    first = env.rollout(25, policy=SeededPolicy(2), break_when_any_done=False)
    fresh = _batched(2, 3, "flat", "moves").rollout(
        25, policy=SeededPolicy(2), break_when_any_done=False
    )
    assert (first == fresh).all()
    assert not torch.equal(first[0][GROUP, "observation"], first[1][GROUP, "observation"])


def test_a_reset_of_a_slot_mid_episode_is_refused_with_its_index() -> None:
    env = _batched(3, 0, "flat", "moves")
    td = env.reset()
    env.rand_step(td)
    partial = TensorDict({"_reset": torch.tensor([[False], [True], [False]])}, batch_size=[3])
    with pytest.raises(ValueError, match=r"slots \[1\] are mid-episode"):
        env.reset(partial)


def test_make_env_builds_the_batched_env_from_a_task_config() -> None:
    env = make_env(2, "cpu", seed=0, dataset=DS, max_cycles=30, observation_format="flat")
    assert env.batch_size == (2,) and env.max_cycles == 30
    with pytest.raises(ValueError, match="does not render"):
        make_env(2, "cpu", dataset=DS, render_mode="rgb_array")


def test_the_collector_rate_counts_a_frame_a_team_step_and_the_episode_ends() -> None:
    """After one untimed batch of 10 steps, 4 batches of 10: steps 11 to 50 of each slot, whose
    episodes end at steps 20 and 40."""
    for settings in ({}, FAST):
        rate = collector_rate(
            "batched", lambda: _batched(3, 0, "flat", "moves"), 3 * 10, batches=4, **settings
        )
        assert (rate.team_steps, rate.episodes) == (3 * 40, 3 * 2)
        assert rate.seconds > 0


def test_torch_threads_sets_the_count_inside_and_restores_it_after() -> None:
    before = torch.get_num_threads()
    with torch_threads(1):
        assert torch.get_num_threads() == 1
    with pytest.raises(RuntimeError, match="inside"), torch_threads(None):
        torch.set_num_threads(1)
        raise RuntimeError("inside")
    assert torch.get_num_threads() == before
    refused = pytest.raises(ValueError, match="threads must be a positive number of threads, got 0")
    with refused, torch_threads(0):
        pass


def test_rand_action_keeps_to_the_mask_and_lets_a_robot_with_none_open_take_any() -> None:
    """Seed 6, slot 1: robot 2 has no sector open at step 5 (TorchRL's sampling fails on an
    all-closed mask; every direction stays there)."""
    env, policy = _batched(3, 6, "flat", "directions"), SeededPolicy(0)
    td = env.reset()
    for _ in range(5):
        _, td = env.step_and_maybe_reset(policy(td))
    mask = td[GROUP, "action_mask"]
    assert (~mask.any(-1)).nonzero().tolist() == [[1, 2]]
    for _ in range(20):
        action = env.rand_action(td)[GROUP, "action"]
        assert mask.gather(-1, action.unsqueeze(-1)).squeeze(-1)[mask.any(-1)].all()
