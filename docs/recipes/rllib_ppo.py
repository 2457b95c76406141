"""PPO with RLlib on mre_exploration_v2: the robots share one policy (each acting on its own flat
observation), the ParallelEnv through RLlib's own ``ParallelPettingZooEnv`` (docs/env.md,
"Recipes"; RLlib's multi-agent env runner steps one episode at a time, so there is no batched
env to give it).

    python docs/recipes/rllib_ppo.py --iterations 5 --out out/rllib_ppo

Prints one JSON line per iteration (env steps, losses, and the episodes that ended in it: how
many, their mean return, steps and final coverage, null when none ended) and saves RLlib's
checkpoint to OUT/checkpoint at the end. Needs ``ray[rllib]``, which holds gymnasium at 1.2.2
(the ``marl`` set otherwise takes 1.4.0; docs/env.md, "RLlib").
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import ray
import torch
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.callbacks.callbacks import RLlibCallback
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.tune.registry import register_env

from benchmark.envs import mre_exploration_v2

ENDED = "mre_ended"
"""Where the callback sums the ended episodes' figures in each iteration's results."""


class EndedEpisodes(RLlibCallback):
    """Sums, per iteration, the episodes that ended: how many, their return (mean over robots),
    steps and final coverage (the episode_ infos of their last step)."""

    def on_episode_end(self, *, episode: Any, prev_episode_chunks: Any = None,
                       metrics_logger: Any = None, **kwargs: Any) -> None:  # fmt: skip
        # An episode that began in an earlier iteration arrives here in chunks.
        chunks = [*(prev_episode_chunks or []), episode]
        team_return = sum(chunk.get_return() for chunk in chunks)
        info = next(iter(episode.get_infos(-1).values()))  # every robot's holds the metrics
        for key, value in (
            ("episodes", 1.0), ("return", team_return / len(episode.agent_ids)),
            ("steps", info["episode_steps"]), ("coverage", info["episode_coverage"]),
        ):  # fmt: skip
            metrics_logger.log_value((ENDED, key), float(value), reduce="sum")


def ended_episodes(sums: dict[str, float] | None) -> dict[str, Any]:
    """The iteration's ended episodes from the callback's sums, None when none ended."""
    n = int(sums["episodes"]) if sums else 0
    if not sums or n == 0:
        return {"episodes": 0, "episode_return": None, "episode_steps": None,
                "episode_coverage": None}  # fmt: skip
    return {
        "episodes": n,
        "episode_return": sums["return"] / n,
        "episode_steps": sums["steps"] / n,
        "episode_coverage": sums["coverage"] / n,
    }


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--steps-per-iteration", type=int, default=400, help="team-steps")
    parser.add_argument("--max-cycles", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="PyTorch's (docs/env.md)")
    parser.add_argument("--out", type=Path, default=Path("out/rllib_ppo"))
    args = parser.parse_args(argv)
    # One thread: on a busy 2-core machine PyTorch's default (a thread a core) ran an iteration
    # several times slower (docs/env.md, "Recipes").
    torch.set_num_threads(args.threads)
    register_env(
        "mre_exploration_v2",
        lambda _: ParallelPettingZooEnv(
            mre_exploration_v2.parallel_env(observation_format="flat", max_cycles=args.max_cycles)
        ),
    )
    # Sampling and learning in this process: Ray's workers would only contend for two cores.
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    config = (
        PPOConfig()
        .environment("mre_exploration_v2")
        .framework("torch")
        .env_runners(num_env_runners=0, rollout_fragment_length=args.steps_per_iteration)
        .training(
            train_batch_size_per_learner=args.steps_per_iteration,
            minibatch_size=max(1, args.steps_per_iteration // 4),
            num_epochs=4,
            lr=3e-4,
        )
        .rl_module(model_config={"fcnet_hiddens": [64, 64]})
        .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent, *_, **__: "shared")
        .callbacks(EndedEpisodes)
        .debugging(seed=args.seed)
    )
    algo = config.build_algo()
    log: list[dict[str, Any]] = []
    for iteration in range(args.iterations):
        result = algo.train()
        runners, learner = result["env_runners"], result["learners"]["shared"]
        row = {
            "iteration": iteration,
            "steps": int(result["num_env_steps_sampled_lifetime"]),
            **{f"loss_{key}": float(learner[f"{key}_loss"]) for key in ("total", "policy", "vf")},
            **ended_episodes(runners.get(ENDED)),
        }
        log.append(row)
        print(json.dumps(row), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    algo.save_to_path(str((args.out / "checkpoint").resolve()))
    algo.stop()
    ray.shutdown()
    return log


if __name__ == "__main__":
    main()
