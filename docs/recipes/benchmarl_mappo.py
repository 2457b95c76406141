"""MAPPO with BenchMARL on mre_exploration_v2's reward, through the task class the package ships
(``benchmark.envs.benchmarl_task``) on its batched backend: K episodes stepped together as one
TorchRL env, which BenchMARL collects from as it is (docs/env.md, "Recipes").

    python docs/recipes/benchmarl_mappo.py --iterations 5 --out out/benchmarl_mappo

BenchMARL's own loop, logging to CSV under OUT and saving a checkpoint at the end; rendering and
videos are off (they need torchvision's compiled operators). Prints one JSON line per iteration
(frames, losses, and the episodes that ended in it: how many, their mean return, steps and final
coverage, null when none ended), from a BenchMARL callback. Needs the `marl` extra.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import torch
from benchmarl.algorithms import MappoConfig
from benchmarl.experiment import Callback, Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig
from tensordict import TensorDictBase

from benchmark.envs.benchmarl_task import ExplorationTask


class IterationLog(Callback):
    """One JSON line per iteration: the collected batch's ended episodes, then the losses."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[dict[str, Any]] = []
        self.episodes: dict[str, Any] = {}

    def on_batch_collected(self, batch: TensorDictBase) -> None:
        # batch: [K, T]; BenchMARL's RewardSum keeps each robot's running return at
        # (group, "episode_reward"), zeroed when its slot resets.
        ended = batch["next", "done"][..., 0]
        n = int(ended.sum())
        if n == 0:
            self.episodes = {"episodes": 0, "episode_return": None, "episode_steps": None,
                             "episode_coverage": None}  # fmt: skip
            return
        (group,) = self.experiment.group_map
        returns = batch["next", group, "episode_reward"][..., 0].mean(-1)[ended]
        info = batch["next", group, "info"]
        self.episodes = {
            "episodes": n,
            "episode_return": returns.mean().item(),
            "episode_steps": info["episode_steps"][..., 0][ended].mean().item(),
            "episode_coverage": info["episode_coverage"][..., 0][ended].mean().item(),
        }

    def on_train_end(self, training_td: TensorDictBase, group: str) -> None:
        row = {
            "iteration": self.experiment.n_iters_performed,
            "frames": self.experiment.total_frames,
            **{key: training_td[key].mean().item()
               for key in ("loss_objective", "loss_critic", "loss_entropy")},
            **self.episodes,
        }  # fmt: skip
        self.rows.append(row)
        print(json.dumps(row), flush=True)


def main(argv: list[str] | None = None) -> Experiment:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--envs", type=int, default=16, help="episodes stepped together")
    parser.add_argument("--frames-per-batch", type=int, default=1600, help="team-steps, all envs")
    parser.add_argument("--max-cycles", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="PyTorch's (docs/env.md)")
    parser.add_argument("--env-threads", type=int, default=1, help="the batched env's (numba)")
    parser.add_argument("--out", type=Path, default=Path("out/benchmarl_mappo"))
    args = parser.parse_args(argv)
    if args.frames_per_batch % args.envs:
        parser.error(f"--frames-per-batch {args.frames_per_batch} is not a multiple of "
                     f"--envs {args.envs}")  # fmt: skip
    # One thread each: on a busy 2-core machine PyTorch's default (a thread a core) ran an
    # iteration several times slower (docs/env.md, "Recipes").
    torch.set_num_threads(args.threads)
    task = ExplorationTask.EXPLORATION.get_task(
        config={"backend": "batched", "observation_format": "flat", "reward": "score",
                "max_cycles": args.max_cycles, "threads": args.env_threads}
    )  # fmt: skip
    config = ExperimentConfig.get_from_yaml()
    config.sampling_device = config.train_device = config.buffer_device = "cpu"
    config.max_n_iters = args.iterations
    config.max_n_frames = None
    config.on_policy_collected_frames_per_batch = args.frames_per_batch
    config.on_policy_n_envs_per_worker = args.envs  # the batched backend's slots
    config.on_policy_minibatch_size = args.frames_per_batch // 4
    config.on_policy_n_minibatch_iters = 4
    config.evaluation = False
    config.render = False
    config.loggers = ["csv"]
    config.create_json = False
    config.checkpoint_at_end = True
    args.out.mkdir(parents=True, exist_ok=True)
    config.save_folder = str(args.out)
    experiment = Experiment(
        task=task,
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=args.seed,
        config=config,
        callbacks=[IterationLog()],
    )
    experiment.run()
    return experiment


if __name__ == "__main__":
    main()
