"""Parameter-sharing PPO on mre_exploration_v1 through SuperSuit's vector environments and
Stable-Baselines3 (docs/env.md, "Recipes"): every robot of every copy of the environment is one
row of a vector environment, so one policy learns from all of them.

    python docs/recipes/supersuit_sb3_ppo.py --iterations 5 --out out/supersuit_sb3_ppo

Prints one JSON line per iteration (timesteps, losses) and saves the model to
OUT/checkpoint.zip at the end. Needs the `marl` extra.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import supersuit as ss
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import set_random_seed

from benchmark.envs import mre_exploration_v1


class IterationLog(BaseCallback):
    """One JSON line per PPO iteration (a rollout, then its updates), read from SB3's logger."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[dict[str, float]] = []

    def _on_rollout_start(self) -> None:
        values = self.model.logger.name_to_value
        if "train/loss" in values:  # the updates of the iteration before
            self._record(values)

    def _on_training_end(self) -> None:
        self._record(self.model.logger.name_to_value)

    def _record(self, values: dict[str, float]) -> None:
        keys = ("loss", "policy_gradient_loss", "value_loss", "entropy_loss")
        row = {"iteration": len(self.rows), "timesteps": self.num_timesteps}
        row.update({k: float(values[f"train/{k}"]) for k in keys})
        self.rows.append(row)
        print(json.dumps(row), flush=True)

    def _on_step(self) -> bool:
        return True


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--steps-per-iteration", type=int, default=64, help="per robot and copy")
    parser.add_argument("--copies", type=int, default=2, help="copies of the environment")
    parser.add_argument("--max-cycles", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("out/supersuit_sb3_ppo"))
    args = parser.parse_args(argv)
    env = mre_exploration_v1.parallel_env(observation_format="flat", max_cycles=args.max_cycles)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(vec, args.copies, num_cpus=0, base_class="stable_baselines3")
    # SuperSuit 3.11's SB3 wrapper has no seed(), which PPO(seed=...) calls, and its reset()
    # passes no seed on: seed the copies below it (copy i with seed + i), the networks apart.
    vec.venv.reset(seed=args.seed)
    set_random_seed(args.seed)
    model = PPO(
        "MlpPolicy", vec, n_steps=args.steps_per_iteration, batch_size=64, n_epochs=4,
        learning_rate=3e-4, verbose=0, device="cpu",
        policy_kwargs={"net_arch": [64, 64]},
    )  # fmt: skip
    log = IterationLog()
    model.learn(total_timesteps=args.iterations * args.steps_per_iteration * vec.num_envs,
                callback=log)  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    model.save(args.out / "checkpoint.zip")
    vec.close()
    return log.rows


if __name__ == "__main__":
    main()
