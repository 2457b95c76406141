"""Parameter-sharing PPO on mre_exploration_v2 with Stable-Baselines3, on the batched
environment's agents laid out as SuperSuit's vector environments lay them out (docs/env.md,
"Recipes" and "Batched environment: vector env (SuperSuit/SB3)"): every robot of every episode
stepped together is one row of a vector environment, so one policy learns from all of them.

    python docs/recipes/supersuit_sb3_ppo.py --iterations 5 --out out/supersuit_sb3_ppo

Prints one JSON line per iteration (timesteps, losses, and the episodes that ended in its
rollout: how many, their mean return, steps and final coverage, null when none ended) and saves
the model to OUT/checkpoint.zip at the end. Needs the `marl` extra.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from benchmark.envs.batched import BatchedExplorationEnv
from benchmark.envs.batched_sb3 import SB3VecEnv
from benchmark.envs.batched_vector import AgentVectorEnv


class IterationLog(BaseCallback):
    """One JSON line per PPO iteration (a rollout, then its updates): the losses from SB3's
    logger, the episodes that ended in the rollout from the steps' rewards, dones and infos."""

    def __init__(self, n_robots: int) -> None:
        super().__init__()
        self.rows: list[dict[str, Any]] = []
        self.n_robots = n_robots
        self.running: np.ndarray | None = None
        """Each row's (robot's) return so far in its episode."""
        self.ended: list[tuple[float, float, float]] = []
        """(return, steps, final coverage) of each row whose episode ended in this rollout."""
        self.episodes: dict[str, Any] = {}

    def _on_step(self) -> bool:
        rewards, dones = self.locals["rewards"], self.locals["dones"]
        if self.running is None:
            self.running = np.zeros(len(rewards))
        self.running += rewards
        for row in np.flatnonzero(dones).tolist():  # a done row's info is its episode's last
            info = self.locals["infos"][row]
            self.ended.append((self.running[row], info["episode_steps"], info["episode_coverage"]))
        self.running[dones] = 0.0
        return True

    def _on_rollout_end(self) -> None:
        if not self.ended:
            self.episodes = {"episodes": 0, "episode_return": None, "episode_steps": None,
                             "episode_coverage": None}  # fmt: skip
        else:
            means = np.mean(self.ended, axis=0)
            self.episodes = {
                "episodes": len(self.ended) // self.n_robots,  # a row a robot
                "episode_return": float(means[0]),
                "episode_steps": float(means[1]),
                "episode_coverage": float(means[2]),
            }
        self.ended = []

    def _on_rollout_start(self) -> None:
        values = self.model.logger.name_to_value
        if "train/loss" in values:  # the updates of the iteration before
            self._record(values)

    def _on_training_end(self) -> None:
        self._record(self.model.logger.name_to_value)

    def _record(self, values: dict[str, float]) -> None:
        keys = ("loss", "policy_gradient_loss", "value_loss", "entropy_loss")
        row: dict[str, Any] = {"iteration": len(self.rows), "timesteps": self.num_timesteps}
        row.update({k: float(values[f"train/{k}"]) for k in keys})
        row.update(self.episodes)
        self.rows.append(row)
        print(json.dumps(row), flush=True)


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--steps-per-iteration", type=int, default=64, help="per robot and copy")
    parser.add_argument("--copies", type=int, default=2, help="episodes stepped together")
    parser.add_argument("--max-cycles", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="PyTorch's (docs/env.md)")
    parser.add_argument("--env-threads", type=int, default=1, help="the batched env's (numba)")
    parser.add_argument("--out", type=Path, default=Path("out/supersuit_sb3_ppo"))
    args = parser.parse_args(argv)
    # One thread each: on a busy 2-core machine PyTorch's default (a thread a core) ran an
    # iteration several times slower (docs/env.md, "Recipes").
    torch.set_num_threads(args.threads)
    # Row 3k + i is robot i of episode k; PPO(seed=s) seeds the networks and, at its first
    # reset, episode k with s + k (each then draws its next episodes from its own generator).
    batched = BatchedExplorationEnv(
        args.copies, observation_format="flat", max_cycles=args.max_cycles,
        threads=args.env_threads,
    )  # fmt: skip
    vec = SB3VecEnv(AgentVectorEnv(batched))
    model = PPO(
        "MlpPolicy", vec, n_steps=args.steps_per_iteration, batch_size=64, n_epochs=4,
        learning_rate=3e-4, verbose=0, device="cpu", seed=args.seed,
        policy_kwargs={"net_arch": [64, 64]},
    )  # fmt: skip
    log = IterationLog(batched.n_robots)
    model.learn(total_timesteps=args.iterations * args.steps_per_iteration * vec.num_envs,
                callback=log)  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    model.save(args.out / "checkpoint.zip")
    vec.close()
    return log.rows


if __name__ == "__main__":
    main()
