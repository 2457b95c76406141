"""MAPPO with BenchMARL on mre_exploration_v1, through the task class the package ships
(``benchmark.envs.benchmarl_task``; docs/env.md, "Recipes").

    python docs/recipes/benchmarl_mappo.py --iterations 5 --out out/benchmarl_mappo

BenchMARL's own loop, logging to CSV under OUT and saving a checkpoint at the end; rendering and
videos are off (they need torchvision's compiled operators). Needs the `marl` extra.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from benchmarl.algorithms import MappoConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig

from benchmark.envs.benchmarl_task import ExplorationTask


def main(argv: list[str] | None = None) -> Experiment:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--frames-per-batch", type=int, default=300)
    parser.add_argument("--max-cycles", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("out/benchmarl_mappo"))
    args = parser.parse_args(argv)
    task = ExplorationTask.EXPLORATION.get_task(
        config={"observation_format": "flat", "max_cycles": args.max_cycles}
    )
    config = ExperimentConfig.get_from_yaml()
    config.sampling_device = config.train_device = config.buffer_device = "cpu"
    config.max_n_iters = args.iterations
    config.max_n_frames = None
    config.on_policy_collected_frames_per_batch = args.frames_per_batch
    config.on_policy_n_envs_per_worker = 1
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
    )
    experiment.run()
    return experiment


if __name__ == "__main__":
    main()
