"""The PettingZoo environment passes PettingZoo's own tests and plays protocol v1 exactly."""

from __future__ import annotations

import functools
import itertools

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test, parallel_seed_test

from benchmark.api.policy import Action, Observation, RobotContext
from benchmark.dataset import load_dataset
from benchmark.envs.arrays import FORMATS
from benchmark.envs.exploration import ACTION_FORMATS, ExplorationEnv
from benchmark.sim.episode import InProcessTeam, play
from benchmark.sim.schedule import EpisodeKey
from benchmark.sim.world import World

DS = load_dataset("usar-v1")


pairs = pytest.mark.parametrize(
    ("observation_format", "action_format"), list(itertools.product(FORMATS, ACTION_FORMATS))
)
"""Every observation format (new ones as they are registered) with every action format."""


def test_pettingzoo_parallel_api_test() -> None:
    parallel_api_test(ExplorationEnv(DS), num_cycles=400)


@pairs
def test_pettingzoo_parallel_api_test_on_every_format(
    observation_format: str, action_format: str
) -> None:
    env = ExplorationEnv(
        DS, observation_format=observation_format, action_format=action_format, max_cycles=40
    )
    parallel_api_test(env, num_cycles=60)


@pairs
def test_pettingzoo_parallel_seed_test(observation_format: str, action_format: str) -> None:
    """Unwrapped, on every format; with ``directions`` PettingZoo samples within the mask."""
    make = functools.partial(
        ExplorationEnv, DS, observation_format=observation_format, action_format=action_format
    )
    parallel_seed_test(make, num_cycles=60)


def test_a_frozen_episode_in_the_env_is_the_benchmark_episode() -> None:
    """Moves from the env match a policy run through the benchmark's own loop, step by step."""
    moves = np.random.default_rng(0).integers(0, 9, size=(300, 3))

    class Replay:
        def __init__(self, ctx: RobotContext) -> None:
            self.robot = ctx.robot

        def act(self, obs: Observation) -> Action:
            return Action(move=int(moves[obs.step - 1, self.robot]))

    key = EpisodeKey("test", 2, 1, 3, 0)
    spec = DS.episode(key)
    world = World(spec.grid, spec.starts, spec.rules, spec.schedule(), spec.sight)
    play(world, InProcessTeam(Replay, spec))
    reference = world.trajectory()

    env = ExplorationEnv(DS, split="test")
    obs, _ = env.reset(options={"map": 2, "condition": "comm-80", "start": "bottom-right",
                                "replicate": 0})  # fmt: skip
    assert env.spec is not None and env.spec.schedule_digest == DS.schedule_digest(key)
    t = 0
    while env.agents:
        obs, *_ = env.step({a: int(moves[t, i]) for i, a in enumerate(env.possible_agents)})
        t += 1
        assert tuple(obs["robot_1"]["position"]) == tuple(reference.positions[t, 1])
    assert t == reference.steps


def test_rewards_follow_the_thesis_formula_and_state_holds_no_ground_truth() -> None:
    env = ExplorationEnv(DS, w_new=0.5, w_dist=2.0)
    obs, _ = env.reset(seed=3)
    before = {a: int((o["local_map"] != -1).sum()) for a, o in obs.items()}
    pos = {a: o["position"].copy() for a, o in obs.items()}
    obs, rewards, *_ = env.step({a: 3 for a in env.agents})  # everyone tries east
    for a in env.possible_agents:
        new = int((obs[a]["local_map"] != -1).sum()) - before[a]
        moved = np.abs(obs[a]["position"] - pos[a]).sum()
        dist = {0: 0.0, 1: 1.0, 2: np.sqrt(2)}[int(moved)]
        assert rewards[a] == pytest.approx(0.5 * new - 2.0 * dist)
    state = env.state()
    assert state.shape == (6, 20, 20)
    assert (state[:3] == np.stack([obs[a]["local_map"] for a in env.possible_agents])).all()
    assert state[3:].sum() == 3


def test_training_resets_draw_fresh_schedules_from_the_seed() -> None:
    env = ExplorationEnv(DS)
    env.reset(seed=11)
    first = (env.key, env.spec.schedule().digest() if env.spec else None)
    env.reset(seed=11)
    assert (env.key, env.spec.schedule().digest() if env.spec else None) == first
    env.reset(seed=12)
    assert env.key != first[0]
    assert first[0] is not None and first[0].split == "train"
    assert first[0].replicate >= DS.manifest.replicates  # never a frozen test schedule
