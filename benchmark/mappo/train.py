"""MAPPO's training run: collect a batch from K fresh episodes of the batched environment
(:mod:`benchmark.mappo.rollout`), update actor and critic on it (:mod:`benchmark.mappo.ppo`),
and every ``validate_every`` iterations play the validation episodes greedily
(:mod:`benchmark.mappo.validation`), keeping that actor as a candidate. The run stops after
``iterations``, or once ``patience`` validations in a row have not bettered the best; the
shipped weights are the best candidate by DME-DRL's rule (lowest mean validation steps, ties to
the earlier).

Every random number comes from the run's seed: the networks' initial weights, the episodes
(each batch's K seeds drawn from one generator) and the directions sampled and the minibatch
order (one CPU generator, whatever the device). Every batch starts with fresh episodes, so
between two iterations a run's whole state is its networks, optimisers, value statistics,
those generators and the selection so far: a checkpoint holds them and a resumed run
continues bit for bit (``tests/test_mappo_training.py``).

The output folder holds ``log.csv`` (one row per iteration), ``selection.csv`` (one per
validation), ``snapshots/`` (each candidate's actor), ``checkpoint/`` (written atomically),
``weights.pt`` (the chosen actor, what a submission ships) and ``weights-last.pt``.
"""

from __future__ import annotations

import csv
import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from benchmark.learning import checkpoints
from benchmark.learning.devices import check_device
from benchmark.learning.selection import LAST_WEIGHTS, SELECTION_NAME, SNAPSHOTS
from benchmark.mappo.config import MappoConfig
from benchmark.mappo.features import SECTOR_FEATURES, input_size
from benchmark.mappo.model import Actor, Critic
from benchmark.mappo.ppo import STATS, update
from benchmark.mappo.rollout import Collector
from benchmark.mappo.validation import Validation, validate
from benchmark.mappo.value_norm import ValueNorm
from benchmark.mappo.weights import WEIGHTS_NAME, save_weights

LOG_NAME = "log.csv"
LOG_FIELDS = ("iteration", "frames", "episodes", "completed", "steps", "score_return",
              "coverage", *STATS, "seconds")  # fmt: skip
SELECTION_FIELDS = ("iteration", "episodes", "steps", "distance", "completed")

Progress = Callable[[int, int, dict[str, Any]], None]
"""Called after each iteration with (iterations done, iterations at most, its log row)."""


class TrainingError(Exception):
    """A training run that cannot start or resume; the message says why."""


def _seed_of(seq: np.random.SeedSequence) -> int:
    return int(seq.generate_state(1, np.uint64)[0] >> 1)


class Trainer:
    def __init__(self, config: MappoConfig, out: Path, seed: int, device: str = "cpu") -> None:
        if config.recurrent and config.rollout_steps % config.chunk_length:
            raise TrainingError(f"rollout_steps ({config.rollout_steps}) must be a multiple of "
                                f"chunk_length ({config.chunk_length})")  # fmt: skip
        self.config, self.out, self.seed = config, out, seed
        self.device = check_device(device, TrainingError)
        torch.set_num_threads(config.threads)
        init, episodes, sampling = np.random.SeedSequence(seed).spawn(3)
        self.collector = Collector(config, self.device)
        n = self.collector.n_robots
        size = input_size(config.radius)
        critic_size = size + (n * SECTOR_FEATURES if config.centralised_critic else 0)
        weights = torch.Generator().manual_seed(_seed_of(init))
        shape = (config.hidden, config.layers, config.recurrent, weights)
        self.actor = Actor(size, *shape, sector_head=config.sector_head).to(self.device)
        self.critic = Critic(critic_size, *shape).to(self.device)
        self.optimisers = (
            torch.optim.Adam(self.actor.parameters(), lr=config.lr, eps=config.adam_eps),
            torch.optim.Adam(self.critic.parameters(), lr=config.critic_lr, eps=config.adam_eps),
        )
        self.value_norm = ValueNorm(config.value_norm)
        self.episode_rng = np.random.default_rng(episodes)
        self.sampler = torch.Generator().manual_seed(_seed_of(sampling))
        self.iteration = self.frames = 0
        self.best: tuple[float, int] | None = None
        """(mean validation steps, iteration) of the best candidate so far."""
        self.since_best = 0
        self.meta = {"algorithm": config.algorithm, "dataset": config.dataset, "n_robots": n,
                     "radius": config.radius, "hidden": config.hidden,
                     "layers": config.layers, "recurrent": config.recurrent,
                     "test_policy": config.test_policy,
                     "sector_head": config.sector_head}  # fmt: skip

    # ------------------------------------------------------------------------------ one round

    def iterate(self) -> dict[str, Any]:
        """Collect a batch, update on it, and return its log row."""
        started = time.monotonic()
        seed = int(self.episode_rng.integers(1 << 62))
        rollout = self.collector.collect(self.actor, self.critic, seed, self.sampler)
        stats = update(self.actor, self.critic, self.optimisers, self.value_norm, rollout,
                       self.config, self.sampler)  # fmt: skip
        self.iteration += 1
        self.frames += int(rollout.actions.shape[0] * rollout.actions.shape[1])
        return {"iteration": self.iteration, "frames": self.frames,
                **_episode_stats(rollout.episodes), **stats,
                "seconds": round(time.monotonic() - started, 2)}  # fmt: skip

    def validate(self) -> Validation:
        """Play the validation episodes, keep the actor as a candidate, track the best."""
        self.actor.eval()
        result = validate(self.actor, self.config)
        self.actor.train()
        (self.out / SNAPSHOTS).mkdir(exist_ok=True)
        save_weights(self.snapshot(self.iteration), self.actor, self.weights_meta())
        if self.best is None or result.steps < self.best[0]:
            self.best, self.since_best = (result.steps, self.iteration), 0
        else:
            self.since_best += 1
        return result

    def snapshot(self, iteration: int) -> Path:
        return self.out / SNAPSHOTS / f"iteration-{iteration:04d}.pt"

    def flattened(self) -> bool:
        p = self.config.patience
        return p is not None and self.since_best >= p

    # ------------------------------------------------------------------------------ running

    def run(self, iterations: int, progress: Progress | None = None) -> None:
        """Train until ``iterations`` are done in all or the validation curve has flattened
        (a resumed run continues)."""
        c = self.config
        with _Csv(self.out / LOG_NAME, LOG_FIELDS) as log, \
                _Csv(self.out / SELECTION_NAME, SELECTION_FIELDS) as selection:  # fmt: skip
            while self.iteration < iterations and not self.flattened():
                row = self.iterate()
                log.write(row)
                if self.iteration % c.validate_every == 0 or self.iteration == iterations:
                    v = self.validate()
                    selection.write({"iteration": self.iteration, "episodes": v.episodes,
                                     "steps": round(v.steps, 4), "distance": round(v.distance, 4),
                                     "completed": round(v.completed, 4)})  # fmt: skip
                if self.iteration % c.checkpoint_every == 0 or self.iteration == iterations \
                        or self.flattened():  # fmt: skip
                    log.sync()
                    selection.sync()
                    self.save_checkpoint()
                if progress is not None:
                    progress(self.iteration, iterations, row)
        self.save_weights()

    def weights_meta(self) -> dict[str, Any]:
        return {**self.meta, "iterations": self.iteration, "frames": self.frames}

    def save_weights(self) -> None:
        """``weights-last.pt``, and ``weights.pt`` the best candidate's (the last actor's
        before any validation)."""
        save_weights(self.out / LAST_WEIGHTS, self.actor, self.weights_meta())
        chosen = self.snapshot(self.best[1]) if self.best else self.out / LAST_WEIGHTS
        (self.out / WEIGHTS_NAME).write_bytes(chosen.read_bytes())

    # ------------------------------------------------------------------------------ checkpoints

    def save_checkpoint(self) -> None:
        """Everything a resume needs (``benchmark.learning.checkpoints``: replaced whole,
        atomically)."""
        tmp = checkpoints.fresh_folder(self.out)
        torch.save({"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                    "actor_optim": self.optimisers[0].state_dict(),
                    "critic_optim": self.optimisers[1].state_dict(),
                    "value_norm": self.value_norm.state_dict(),
                    "sampler": self.sampler.get_state()}, tmp / "state.pt")  # fmt: skip
        meta = {"iteration": self.iteration, "frames": self.frames, "seed": self.seed,
                "config": self.config.model_dump(mode="json"), "best": self.best,
                "since_best": self.since_best,
                "episode_rng": self.episode_rng.bit_generator.state}  # fmt: skip
        checkpoints.commit(self.out, tmp, meta)

    def load_checkpoint(self) -> None:
        mine = _trajectory_fields(self.config.model_dump(mode="json"))
        folder, meta = checkpoints.read(
            self.out, self.seed, lambda c: _trajectory_fields(c) == mine, TrainingError
        )
        try:
            state = torch.load(folder / "state.pt", weights_only=True, map_location=self.device)
            self.actor.load_state_dict(state["actor"])
            self.critic.load_state_dict(state["critic"])
            self.optimisers[0].load_state_dict(state["actor_optim"])
            self.optimisers[1].load_state_dict(state["critic_optim"])
            self.value_norm.load_state_dict(state["value_norm"])
            self.sampler.set_state(state["sampler"].cpu())
            self.episode_rng.bit_generator.state = meta["episode_rng"]
            self.iteration, self.frames = int(meta["iteration"]), int(meta["frames"])
            best = meta["best"]
            self.best = (float(best[0]), int(best[1])) if best else None
            self.since_best = int(meta["since_best"])
        except (OSError, RuntimeError, KeyError, TypeError, ValueError, EOFError) as exc:
            raise TrainingError(f"{folder}: the checkpoint does not load ({exc})") from None
        for log in (LOG_NAME, SELECTION_NAME):
            checkpoints.keep_rows_through(self.out / log, self.iteration)


def train(config: MappoConfig, out: Path, seed: int, iterations: int | None = None,
          resume: bool = False, progress: Progress | None = None,
          device: str = "cpu") -> Trainer:  # fmt: skip
    """Train (or resume) into ``out`` on ``device``; refuses to overwrite a run without
    ``resume``."""
    check_device(device, TrainingError)
    if not resume and (out / LOG_NAME).exists():
        raise TrainingError(f"{out} holds a training run: pass --resume, or another --out")
    out.mkdir(parents=True, exist_ok=True)
    torch.use_deterministic_algorithms(True)
    trainer = Trainer(config, out, seed, device)
    if resume and (out / LOG_NAME).exists():
        trainer.load_checkpoint()
    checkpoints.record_machine(out, trainer.iteration, config.threads)
    started, cpu = time.monotonic(), time.process_time()
    trainer.run(iterations or config.iterations, progress)
    _add_timing(out, time.monotonic() - started, time.process_time() - cpu, trainer.iteration)
    return trainer


def _episode_stats(episodes: list[dict[str, float]]) -> dict[str, Any]:
    """The batch's ended episodes: how many, how many explored everything, mean steps, return
    and final coverage ("" with none)."""

    def mean(key: str) -> float | str:
        return round(float(np.mean([e[key] for e in episodes])), 4) if episodes else ""

    return {"episodes": len(episodes), "completed": int(sum(e["completed"] for e in episodes)),
            "steps": mean("steps"), "score_return": mean("return"),
            "coverage": mean("coverage")}  # fmt: skip


class _Csv:
    """A CSV log opened for appending (the header written once)."""

    def __init__(self, path: Path, fields: tuple[str, ...]) -> None:
        self.path, self.fields = path, fields

    def __enter__(self) -> _Csv:
        new = not self.path.exists()
        self.file = self.path.open("a", newline="")
        self.writer = csv.DictWriter(self.file, self.fields, lineterminator="\n")
        if new:
            self.writer.writeheader()
        return self

    def write(self, row: dict[str, Any]) -> None:
        self.writer.writerow(row)

    def sync(self) -> None:
        self.file.flush()
        os.fsync(self.file.fileno())

    def __exit__(self, *exc: object) -> None:
        self.file.close()


def _trajectory_fields(config: Any) -> Any:
    """A config without ``iterations`` and ``patience``: where a run stops changes none of the
    iterations before (nothing is scheduled over the run), so a run may resume towards another
    end."""
    if not isinstance(config, dict):
        return config
    return {k: v for k, v in config.items() if k not in ("iterations", "patience")}


def _add_timing(out: Path, wall: float, cpu: float, iteration: int) -> None:
    """Append this session's wall and CPU seconds to ``timing.json`` (not shipped: times vary)."""
    path = out / "timing.json"
    sessions = json.loads(path.read_text()) if path.exists() else []
    sessions.append(
        {"until_iteration": iteration, "wall_s": round(wall, 1), "cpu_s": round(cpu, 1)}
    )
    path.write_text(json.dumps(sessions, indent=1) + "\n")
