"""IPPO with AgileRL on mre_exploration_v2: the robots share one policy (AgileRL groups
robot_0 .. robot_2 by their common prefix), each acting on its own flat observation; AgileRL's
vectorised PettingZoo environment runs two copies in subprocesses (it takes no batched env;
docs/env.md, "Recipes").

    python docs/recipes/agilerl_ippo.py --iterations 5 --out out/agilerl_ippo

Prints one JSON line per iteration (steps, mean reward, loss, and the episodes that ended in
it: how many, their mean return, steps and final coverage, null when none ended) and saves
AgileRL's checkpoint to OUT/checkpoint.pt at the end. Needs the `agilerl` extra, in a venv of
its own: AgileRL 2.58 pins pettingzoo and tensordict to versions the `marl` extra cannot share
(pyproject.toml).
"""

from __future__ import annotations

import argparse
import functools
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from agilerl.algorithms import IPPO
from agilerl.vector.pz_async_vec_env import AsyncPettingZooVecEnv

from benchmark.envs import mre_exploration_v2


def make_env(max_cycles: int) -> mre_exploration_v2.ExplorationEnv:
    return mre_exploration_v2.parallel_env(observation_format="flat", max_cycles=max_cycles)


class EndedEpisodes:
    """The episodes each copy ends, from the steps' rewards and done flags. AgileRL's copies
    reset in the step that ends an episode and hand out the new episode's infos, so the final
    coverage comes from the ``score`` reward: the coverage an episode began with (its reset's
    infos) plus its return and steps over 100 (a return is coverage gained in percent - steps).
    """

    def __init__(self, infos: dict[str, Any], num_envs: int) -> None:
        self.running, self.steps = np.zeros(num_envs), np.zeros(num_envs)
        self.start = self._team_coverage(infos)
        self.ended: list[np.ndarray] = []
        """[3, D] arrays of return, steps and final coverage, a column an ended episode."""

    @staticmethod
    def _team_coverage(infos: dict[str, Any]) -> np.ndarray:
        return np.asarray(next(iter(infos.values()))["team_coverage"], dtype=np.float64)

    def step(self, rewards: dict, terminations: dict, truncations: dict, infos: dict) -> None:
        self.running += np.mean([rewards[a] for a in rewards], axis=0)  # over robots
        self.steps += 1
        first = next(iter(terminations))  # a team's robots end together
        ended = np.logical_or(terminations[first], truncations[first]).astype(bool)
        if ended.any():
            r, n = self.running[ended], self.steps[ended]
            self.ended.append(np.stack([r, n, self.start[ended] + (r + n) / 100]))
            self.running[ended], self.steps[ended] = 0.0, 0.0
            self.start[ended] = self._team_coverage(infos)[ended]  # the new episodes'

    def take(self) -> dict[str, Any]:
        """How many ended since the last call, their means (None when none ended)."""
        if not self.ended:
            return {"episodes": 0, "episode_return": None, "episode_steps": None,
                    "episode_coverage": None}  # fmt: skip
        r, n, coverage = np.concatenate(self.ended, axis=1).mean(axis=1)
        count = sum(e.shape[1] for e in self.ended)
        self.ended = []
        return {"episodes": count, "episode_return": float(r), "episode_steps": float(n),
                "episode_coverage": float(coverage)}  # fmt: skip


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--steps-per-iteration", type=int, default=128, help="per environment")
    parser.add_argument("--num-envs", type=int, default=2)
    parser.add_argument("--max-cycles", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="PyTorch's (docs/env.md)")
    parser.add_argument("--out", type=Path, default=Path("out/agilerl_ippo"))
    args = parser.parse_args(argv)
    # One thread: on a busy 2-core machine PyTorch's default (a thread a core) ran an iteration
    # slower (docs/env.md, "Recipes"); the copies' subprocesses run no PyTorch.
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    env = AsyncPettingZooVecEnv(
        [functools.partial(make_env, args.max_cycles) for _ in range(args.num_envs)]
    )
    agent = IPPO(
        observation_spaces=[env.single_observation_space(a) for a in env.agents],
        action_spaces=[env.single_action_space(a) for a in env.agents],
        agent_ids=list(env.agents),
        batch_size=64,
        lr=3e-4,
        learn_step=args.steps_per_iteration * args.num_envs,
        update_epochs=4,
    )
    obs, info = env.reset(seed=args.seed)
    episodes = EndedEpisodes(info, args.num_envs)
    log: list[dict[str, Any]] = []
    for iteration in range(args.iterations):
        fields: dict[str, dict[str, list]] = {
            name: {a: [] for a in agent.agent_ids}
            for name in ("states", "actions", "log_probs", "rewards", "dones", "values")
        }
        done = {a: np.zeros(args.num_envs) for a in agent.agent_ids}
        for _ in range(args.steps_per_iteration):
            action, log_prob, _entropy, value = agent.get_action(obs=obs, infos=info)
            next_obs, reward, termination, truncation, info = env.step(action)
            episodes.step(reward, termination, truncation, info)
            for a in obs:
                for name, item in (
                    ("states", obs), ("actions", action), ("log_probs", log_prob),
                    ("rewards", reward), ("values", value), ("dones", done),
                ):  # fmt: skip
                    fields[name][a].append(item[a])
            done = {a: np.logical_or(termination[a], truncation[a]) * 1.0 for a in termination}
            obs = next_obs
        experiences = (
            fields["states"], fields["actions"], fields["log_probs"], fields["rewards"],
            fields["dones"], fields["values"], next_obs, done,
        )  # fmt: skip
        losses = agent.learn(experiences)
        row = {
            "iteration": iteration,
            "steps": (iteration + 1) * args.steps_per_iteration * args.num_envs,
            "mean_reward": float(np.mean([np.mean(r) for r in fields["rewards"].values()])),
            **{f"loss_{group}": float(loss) for group, loss in losses.items()},
            **episodes.take(),
        }
        log.append(row)
        print(json.dumps(row), flush=True)
    env.close()
    args.out.mkdir(parents=True, exist_ok=True)
    agent.save_checkpoint(str(args.out / "checkpoint.pt"))
    return log


if __name__ == "__main__":
    main()
