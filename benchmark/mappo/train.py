"""MAPPO's training loop with TorchRL: a ``Collector`` gathers a batch of team steps
with the shared actor sampling the masked directions, GAE gives the advantages from the
centralised critic, ``ClipPPOLoss`` is minimised over shuffled minibatches for a few epochs, and
the next batch is collected with the updated actor. Checkpoints and resume as DME-DRL's.

Every random number comes from the run's seed: the networks' initial weights, the episodes (the
env's generator, seeded once; every reset draws from it), the actions sampled and the minibatch
order (PyTorch's global generator, which TorchRL's distributions draw from). Every batch starts
with fresh episodes (the collector's ``reset_at_each_iter``), so between two iterations the
whole state of a run is the networks, the optimiser and those two generators: a checkpoint
holds them and a resumed run continues bit for bit (``tests/test_mappo_training.py``).

The output folder holds ``log.csv`` (one row per iteration), ``checkpoint/`` (written
atomically) and ``weights.pt`` (the shared actor, what a submission ships).
"""

from __future__ import annotations

import csv
import json
import os
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from benchmark import checkpoints
from benchmark.mappo.config import MappoConfig
from benchmark.mappo.extra import require_marl
from benchmark.mappo.model import Actor, input_scale
from benchmark.mappo.weights import WEIGHTS_NAME, save_weights

LOG_NAME = "log.csv"
LOSSES = ("loss_objective", "loss_critic", "loss_entropy", "entropy", "kl_approx",
          "clip_fraction", "explained_variance")  # fmt: skip
LOG_FIELDS = ("iteration", "frames", "episodes", "completed", "steps", "team_reward",
              "coverage", *LOSSES)  # fmt: skip

QUIET = (
    "PettingZoo in TorchRL is tested",  # it is tested here, on this env, with PettingZoo 1.28
    "size_average and reduce args",  # inside PyTorch's smooth_l1, called by TorchRL
    "You requested advantage normalization",  # normalised over robots too, as intended
)
"""TorchRL's warnings that say nothing about this run, silenced while it trains."""

Progress = Callable[[int, int, dict[str, Any]], None]
"""Called after each iteration with (iterations done, iterations in all, its log row)."""


class TrainingError(Exception):
    """A training run that cannot start or resume; the message says why."""


def _seed_of(seq: np.random.SeedSequence) -> int:
    return int(seq.generate_state(1, np.uint64)[0] >> 1)


class Trainer:
    def __init__(self, config: MappoConfig, out: Path, seed: int) -> None:
        require_marl()
        from torchrl.collectors import Collector

        from benchmark.mappo import torchrl_parts as parts

        self.config, self.out, self.seed = config, out, seed
        torch.set_num_threads(config.threads)
        init, episodes, sampling = np.random.SeedSequence(seed).spawn(3)
        self.env = parts.make_env(config, _seed_of(episodes))
        self.pz = self.env._env  # the ExplorationEnv, whose generator draws the episodes
        n, shape, t_max = len(self.pz.possible_agents), self.pz.shape, self.pz.ds.rules.t_max
        self.meta = {"algorithm": config.algorithm, "dataset": config.dataset,
                     "shape": list(shape), "n_robots": n, "t_max": t_max,
                     "hidden": config.hidden, "depth": config.depth,
                     "observation_format": config.observation_format,
                     "action_format": config.action_format}  # fmt: skip
        torch.manual_seed(_seed_of(init))
        scale = input_scale(shape, n, t_max)
        self.actor = Actor(scale, config.hidden, config.depth)
        self.critic = parts.CriticNet(scale, n, config)
        self.policy = parts.make_policy(self.actor)
        self.loss = parts.make_loss(self.policy, parts.make_critic(self.critic), config)
        self.optim = torch.optim.Adam(self.loss.parameters(), lr=config.lr)
        self.collector = Collector(
            self.env, self.policy, frames_per_batch=config.frames_per_batch, total_frames=-1,
            reset_at_each_iter=True,
        )  # fmt: skip
        self._batches = iter(self.collector)
        # After the collector's own first reset and policy call, so that a resumed run, which
        # sets both generators here from its checkpoint, starts from the same point.
        torch.manual_seed(_seed_of(sampling))
        self.iteration = 0
        self.frames = 0
        self.parts = parts

    # ------------------------------------------------------------------------------ one round

    def iterate(self) -> dict[str, Any]:
        """Collect a batch, update on it, and return its log row."""
        parts, c = self.parts, self.config
        data = next(self._batches)
        row = _episode_stats(data, parts.REWARD)
        reward_key = ("next", *parts.REWARD)
        data.set(reward_key, data.get(reward_key) * c.reward_scale)
        with torch.no_grad():
            self.loss.value_estimator(
                data, params=self.loss.critic_network_params,
                target_params=self.loss.target_critic_network_params,
            )  # fmt: skip
        flat = data.reshape(-1)
        sums = dict.fromkeys(LOSSES, 0.0)
        batches = 0
        for _ in range(c.epochs):
            order = torch.randperm(flat.shape[0])
            for start in range(0, len(order), c.minibatch_size):
                out = self.loss(flat[order[start : start + c.minibatch_size]])
                total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                total.backward()
                torch.nn.utils.clip_grad_norm_(self.loss.parameters(), c.max_grad_norm)
                self.optim.step()
                self.optim.zero_grad()
                for name in LOSSES:
                    if name in out.keys():  # noqa: SIM118 (a TensorDict refuses `in`)
                        sums[name] += float(out[name].detach().mean())
                batches += 1
        self.collector.update_policy_weights_()
        self.frames += int(data.numel())
        self.iteration += 1
        return {"iteration": self.iteration - 1, "frames": self.frames, **row,
                **{k: round(v / batches, 6) for k, v in sums.items()}}  # fmt: skip

    # ------------------------------------------------------------------------------ running

    def run(self, iterations: int, progress: Progress | None = None) -> None:
        """Train until ``iterations`` are done in all (a resumed run continues)."""
        log_path = self.out / LOG_NAME
        new_log = not log_path.exists()
        with log_path.open("a", newline="") as f:
            writer = csv.DictWriter(f, LOG_FIELDS, lineterminator="\n")
            if new_log:
                writer.writeheader()
            while self.iteration < iterations:
                row = self.iterate()
                writer.writerow(row)
                done = self.iteration == iterations
                if self.iteration % self.config.checkpoint_every == 0 or done:
                    f.flush()
                    os.fsync(f.fileno())
                    self.save_checkpoint()
                if progress is not None:
                    progress(self.iteration, iterations, row)
        self.save_weights()

    def save_weights(self) -> None:
        meta = {**self.meta, "iterations": self.iteration, "frames": self.frames}
        save_weights(self.out / WEIGHTS_NAME, self.actor, meta)

    # ------------------------------------------------------------------------------ checkpoints

    def save_checkpoint(self) -> None:
        """Everything a resume needs (``benchmark.checkpoints``: replaced whole, atomically)."""
        tmp = checkpoints.fresh_folder(self.out)
        torch.save({"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                    "optim": self.optim.state_dict(), "torch_rng": torch.get_rng_state()},
                   tmp / "state.pt")  # fmt: skip
        meta = {"iteration": self.iteration, "frames": self.frames, "seed": self.seed,
                "config": self.config.model_dump(mode="json"),
                "episode_rng": self.pz.np_random.bit_generator.state}  # fmt: skip
        checkpoints.commit(self.out, tmp, meta)

    def load_checkpoint(self) -> None:
        mine = _trajectory_fields(self.config.model_dump(mode="json"))
        folder, meta = checkpoints.read(
            self.out, self.seed, lambda c: _trajectory_fields(c) == mine, TrainingError
        )
        try:
            state = torch.load(folder / "state.pt", weights_only=True)
            self.actor.load_state_dict(state["actor"])
            self.critic.load_state_dict(state["critic"])
            self.optim.load_state_dict(state["optim"])
            torch.set_rng_state(state["torch_rng"])
            self.pz.np_random.bit_generator.state = meta["episode_rng"]
            self.iteration, self.frames = int(meta["iteration"]), int(meta["frames"])
        except (OSError, RuntimeError, KeyError, TypeError, ValueError, EOFError) as exc:
            raise TrainingError(f"{folder}: the checkpoint does not load ({exc})") from None
        self.collector.update_policy_weights_()
        _keep_rows(self.out / LOG_NAME, self.iteration)


def train(config: MappoConfig, out: Path, seed: int, iterations: int | None = None,
          resume: bool = False, progress: Progress | None = None) -> Trainer:  # fmt: skip
    """Train (or resume) into ``out`` on the CPU; refuses to overwrite a run without ``resume``."""
    if not resume and (out / LOG_NAME).exists():
        raise TrainingError(f"{out} holds a training run: pass --resume, or another --out")
    out.mkdir(parents=True, exist_ok=True)
    torch.use_deterministic_algorithms(True)
    with warnings.catch_warnings():
        for message in QUIET:
            warnings.filterwarnings("ignore", message=message)
        trainer = Trainer(config, out, seed)
        if resume and (out / LOG_NAME).exists():
            trainer.load_checkpoint()
        started, cpu = time.monotonic(), time.process_time()
        trainer.run(iterations or config.iterations, progress)
    _add_timing(out, time.monotonic() - started, time.process_time() - cpu, trainer.iteration)
    return trainer


def _episode_stats(data: Any, reward_key: tuple[str, ...]) -> dict[str, Any]:
    """The batch's finished episodes (the last one, cut by the batch's end, left out): how many,
    how many explored everything, and their mean steps, team reward (raw) and final coverage."""
    done = data.get(("next", "done")).reshape(-1)
    terminated = data.get(("next", "terminated")).reshape(-1)
    team = data.get(("next", *reward_key)).reshape(len(done), -1).sum(dim=1)
    coverage = data.get(("next", reward_key[0], "info", "team_coverage"))[:, 0]
    ends = torch.nonzero(done).reshape(-1).tolist()
    starts = [0, *(e + 1 for e in ends[:-1])] if ends else []
    steps = [e - s + 1 for s, e in zip(starts, ends, strict=True)]
    rewards = [float(team[s : e + 1].sum()) for s, e in zip(starts, ends, strict=True)]

    def mean(values: list[float]) -> float | str:
        return round(float(np.mean(values)), 6) if values else ""

    return {"episodes": len(ends), "completed": int(terminated[ends].sum()) if ends else 0,
            "steps": mean(steps), "team_reward": mean(rewards),
            "coverage": mean([float(coverage[e]) for e in ends])}  # fmt: skip


def _trajectory_fields(config: Any) -> Any:
    """A config without ``iterations``: where a run stops changes none of the iterations before
    (nothing is scheduled over the run), so a run may resume towards another total."""
    return (
        {k: v for k, v in config.items() if k != "iterations"}
        if isinstance(config, dict)
        else config
    )


def _keep_rows(path: Path, iterations: int) -> None:
    """Drop log rows of iterations after the checkpoint: they are played again."""
    if not path.exists():
        return
    lines = path.read_text().splitlines(keepends=True)
    kept = [line for line in lines[: 1 + iterations] if line.endswith("\n")]
    if kept != lines:
        path.write_text("".join(kept))


def _add_timing(out: Path, wall: float, cpu: float, iteration: int) -> None:
    """Append this session's wall and CPU seconds to ``timing.json`` (not shipped: times vary)."""
    path = out / "timing.json"
    sessions = json.loads(path.read_text()) if path.exists() else []
    sessions.append(
        {"until_iteration": iteration, "wall_s": round(wall, 1), "cpu_s": round(cpu, 1)}
    )
    path.write_text(json.dumps(sessions, indent=1) + "\n")
