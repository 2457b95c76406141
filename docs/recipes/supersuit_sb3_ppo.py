"""Parameter-sharing PPO on mre_exploration_v1 with Stable-Baselines3, on the batched
environment's agents laid out as SuperSuit's vector environments lay them out (docs/env.md,
"Recipes" and "Batched environment: vector env (SuperSuit/SB3)"): every robot of every episode
stepped together is one row of a vector environment, so one policy learns from all of them.

    python docs/recipes/supersuit_sb3_ppo.py --iterations 5 --out out/supersuit_sb3_ppo

Prints one JSON line per iteration (timesteps, losses) and saves the model to
OUT/checkpoint.zip at the end. Needs the `marl` extra.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from benchmark.envs.batched import BatchedExplorationEnv
from benchmark.envs.batched_sb3 import SB3VecEnv
from benchmark.envs.batched_vector import AgentVectorEnv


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
    parser.add_argument("--copies", type=int, default=2, help="episodes stepped together")
    parser.add_argument("--max-cycles", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("out/supersuit_sb3_ppo"))
    args = parser.parse_args(argv)
    # Row 3k + i is robot i of episode k; PPO(seed=s) seeds the networks and, at its first
    # reset, episode k with s + k (each then draws its next episodes from its own generator).
    batched = BatchedExplorationEnv(
        args.copies, observation_format="flat", max_cycles=args.max_cycles
    )
    vec = SB3VecEnv(AgentVectorEnv(batched))
    model = PPO(
        "MlpPolicy", vec, n_steps=args.steps_per_iteration, batch_size=64, n_epochs=4,
        learning_rate=3e-4, verbose=0, device="cpu", seed=args.seed,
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
