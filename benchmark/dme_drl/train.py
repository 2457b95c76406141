"""DME-DRL's training loop on the batched environment, with checkpoints and resume.

Every random number comes from the run's seed: the networks' initial weights, the episodes
drawn (map, condition, start corner and a fresh failure schedule: episode ``e`` as
``ExplorationEnv.reset(seed=episode_seed(e))`` draws it), the exploration noise and the replay
samples. With the same seed, configuration (``envs``, the episodes played at once, included),
PyTorch version, thread count and CPU code path, a CPU run gives the same weights byte for byte,
resumed or not. The experience comes from ``envs`` episodes at once (``benchmark.dme_drl.collect``),
the learning is MADDPG's (``benchmark.dme_drl.maddpg``): an update every ``update_every``
transitions once ``warmup_episodes`` episodes have been played.

The output folder holds ``log.csv`` (one row per episode), ``checkpoint/`` (the latest state:
networks, optimisers, replay buffer, generators, written atomically), ``weights.pt`` (the
actors, what a submission ships) and, if asked, a TensorBoard log. With ``select`` in the
configuration, also ``snapshots/`` (every checkpoint's actors), ``selection.csv`` (each played
on the validation episodes) and ``weights-last.pt``; ``weights.pt`` is then the best snapshot
(``benchmark.dme_drl.selection``, played on the batched environment by
``benchmark.dme_drl.validation``).
"""

from __future__ import annotations

import csv
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from benchmark.dme_drl import selection, validation
from benchmark.dme_drl.collect import LOG_FIELDS, Collector, EpisodeLog
from benchmark.dme_drl.config import TrainingConfig
from benchmark.dme_drl.controller import n_extras
from benchmark.dme_drl.maddpg import MADDPG, Losses
from benchmark.dme_drl.replay import ReplayBuffer
from benchmark.dme_drl.weights import WEIGHTS_NAME, load_weights, save_weights
from benchmark.learning import checkpoints, devices

__all__ = ["LOG_FIELDS", "LOG_NAME", "WEIGHTS_NAME", "EpisodeLog", "Trainer", "TrainingError",
           "check_device", "describe_times", "train"]  # fmt: skip

LOG_NAME = "log.csv"
TIMES_NAME = "times.json"


class TrainingError(Exception):
    """A training run that cannot start or resume; the message says why."""


Progress = Callable[[int, int, EpisodeLog], None]
"""Called after each episode with (episodes done, episodes in all, that episode's log)."""


class Trainer:
    def __init__(self, config: TrainingConfig, out: Path, seed: int, device: str = "cpu",
                 tensorboard: bool = False) -> None:  # fmt: skip
        self.config, self.out, self.seed, self.device = config, out, seed, device
        torch.set_num_threads(config.threads)
        root = np.random.SeedSequence(seed)
        init, noise, replay, episodes = root.spawn(4)
        self.torch_init = _torch_generator(init)
        self.noise = _torch_generator(noise)
        self.replay_rng = np.random.default_rng(replay)
        self.episode_seeds = episodes
        self.collector = Collector(config, _dataset(config), self.explore, self.store,
                                   self.episode_seed)  # fmt: skip
        self.env = self.collector.env
        self.n, self.shape = self.env.n_robots, self.env.shape
        self.n_extras = n_extras(self.n, config.distance_inputs)
        self.agent = MADDPG(config, self.n, self.n_extras, self.torch_init, device)
        self.buffer = ReplayBuffer(config.replay_capacity, self.n, self.shape, self.n_extras)
        self.episode = 0
        self.transitions = 0
        self.updates = 0
        self.writer = _tensorboard(out) if tensorboard else None
        self.seconds = {"collect": 0.0, "update": 0.0, "selection": 0.0}
        """CPU seconds of this process by part, since this start (``times.json``); collecting
        includes the updates made while collecting."""
        self.times: dict[str, Any] = {}
        """This start's entry of ``times.json``, once :func:`train` has run it."""
        # Checked before the first episode: a run that cannot select says so at once.
        self.selection_keys = selection.selection_keys(self.env.ds) if config.select else []

    # ------------------------------------------------------------------------------ episodes

    def episode_seed(self, episode: int) -> int:
        """The reset seed of episode ``episode``: a pure function of the run's seed."""
        parent = self.episode_seeds
        child = np.random.SeedSequence(parent.entropy, spawn_key=(*parent.spawn_key, episode))
        return int(child.generate_state(1, np.uint64)[0] >> 1)

    def explore(self, robot: int, frames: np.ndarray, extras: np.ndarray,
                mask: np.ndarray) -> np.ndarray:  # fmt: skip
        """Robot ``robot``'s directions for B decisions, sampled from its actor."""
        return self.agent.explore_batch(robot, frames, extras, mask, self.noise)

    def store(self, transition: dict[str, Any], may_learn: bool) -> Losses | None:
        """One transition into the buffer; an update every ``update_every`` transitions (of the
        whole run) where it may learn, once the buffer holds a batch."""
        c = self.config
        self.buffer.add(**transition)
        self.transitions += 1
        due = self.transitions % c.update_every == 0
        if not (may_learn and due and self.buffer.size >= c.batch_size):
            return None
        start = time.process_time()
        losses = self.agent.update(self.buffer.sample(c.batch_size, self.replay_rng), self.noise)
        self.seconds["update"] += time.process_time() - start
        self.updates += 1
        return losses

    def block_end(self, episodes: int) -> int:
        """Where the block of episodes starting at ``self.episode`` ends: the next checkpoint,
        the end of the warm-up, or the run's end, whichever is first."""
        c = self.config
        ends = [(self.episode // c.checkpoint_every + 1) * c.checkpoint_every, episodes]
        if self.episode < c.warmup_episodes:
            ends.append(c.warmup_episodes)
        return min(ends)

    # ------------------------------------------------------------------------------ running

    def run(self, episodes: int, progress: Progress | None = None) -> None:
        """Train until ``episodes`` episodes are done in all (a resumed run continues)."""
        log_path = self.out / LOG_NAME
        new_log = not log_path.exists()
        with log_path.open("a", newline="") as f:
            writer = csv.DictWriter(f, LOG_FIELDS, lineterminator="\n")
            if new_log:
                writer.writeheader()

            def logged(log: EpisodeLog) -> None:
                writer.writerow(log.row)
                self.episode += 1
                self._tensorboard(log)
                if progress is not None:
                    progress(self.episode, episodes, log)

            while self.episode < episodes:
                end = self.block_end(episodes)
                start = time.process_time()
                self.collector.play(self.episode, end, self.episode >= self.config.warmup_episodes,
                                    logged)  # fmt: skip
                self.seconds["collect"] += time.process_time() - start
                if end % self.config.checkpoint_every == 0 or end == episodes:
                    f.flush()
                    os.fsync(f.fileno())
                    if self.config.select:
                        self.keep_snapshot()
                    self.save_checkpoint()
        if self.config.select:
            self.ship_best()
        else:
            self.save_actors(self.out / WEIGHTS_NAME)
        if self.writer is not None:
            self.writer.close()

    def keep_snapshot(self) -> None:
        """Keep this checkpoint's actors and log how they play the validation episodes, read
        back from the snapshot file as they would ship (fresh actors in evaluation mode)."""
        start = time.process_time()
        path = selection.snapshot_path(self.out, self.episode)
        path.parent.mkdir(exist_ok=True)
        self.save_actors(path)
        meta, actors = load_weights(path)
        row = validation.evaluate(actors, bool(meta["distance_inputs"]), self.env.ds,
                                  self.selection_keys, self.episode)  # fmt: skip
        selection.append(self.out / selection.SELECTION_NAME, row)
        self.seconds["selection"] += time.process_time() - start

    def ship_best(self) -> None:
        selection.ship(self.out, self.save_actors)

    def save_actors(self, path: Path) -> None:
        save_weights(path, self.agent.actors, self.config, self.shape, self.n)

    def _tensorboard(self, log: EpisodeLog) -> None:
        if self.writer is None:
            return
        for name in ("team_reward", "steps", "distance", "coverage", "actor_loss", "critic_loss"):
            value = log.row[name]
            if value != "":
                self.writer.add_scalar(f"episode/{name}", float(value), log.row["episode"])

    # ------------------------------------------------------------------------------ checkpoints

    def save_checkpoint(self) -> None:
        """Everything a resume needs (``benchmark.learning.checkpoints``: replaced whole,
        atomically). No episode is in flight at a checkpoint (the blocks end there)."""
        tmp = checkpoints.fresh_folder(self.out)
        torch.save(
            {"agent": self.agent.state_dict(), "init": self.torch_init.get_state(),
             "noise": self.noise.get_state()},
            tmp / "state.pt",
        )  # fmt: skip
        self.buffer.save(tmp / "replay.npz")
        meta = {
            "episode": self.episode, "transitions": self.transitions, "updates": self.updates,
            "seed": self.seed, "config": self.config.model_dump(mode="json"),
            "replay_rng": self.replay_rng.bit_generator.state,
        }  # fmt: skip
        checkpoints.commit(self.out, tmp, meta)

    def load_checkpoint(self) -> None:
        mine = self.config.model_dump(mode="json")
        folder, meta = checkpoints.read(self.out, self.seed, lambda c: c == mine, TrainingError)
        try:
            # Read onto the CPU, where the generators' states live; the networks' and optimisers'
            # load_state_dict copy theirs onto the device they train on, whichever saved them.
            state = torch.load(folder / "state.pt", weights_only=True, map_location="cpu")
            self.agent.load_state_dict(state["agent"])
            self.torch_init.set_state(state["init"])
            self.noise.set_state(state["noise"])
            self.buffer.load(folder / "replay.npz")
            self.replay_rng.bit_generator.state = meta["replay_rng"]
            self.episode, self.transitions = meta["episode"], meta["transitions"]
            self.updates = meta["updates"]
        except (OSError, RuntimeError, KeyError, TypeError, ValueError, EOFError) as exc:
            raise TrainingError(f"{folder}: the checkpoint does not load ({exc})") from None
        checkpoints.keep_rows_through(self.out / LOG_NAME, self.episode - 1)  # episodes from 0
        checkpoints.keep_rows_through(self.out / selection.SELECTION_NAME, self.episode)


def check_device(device: str) -> torch.device:
    """``device`` as a PyTorch device this machine has, else a :class:`TrainingError` saying
    why (:func:`benchmark.learning.devices.check_device`, every trainer's check)."""
    return devices.check_device(device, TrainingError)


def train(config: TrainingConfig, out: Path, seed: int, episodes: int | None = None,
          resume: bool = False, device: str = "cpu", tensorboard: bool = False,
          progress: Progress | None = None) -> Trainer:  # fmt: skip
    """Train (or resume) into ``out``; refuses to overwrite a run without ``resume``."""
    check_device(device)
    if not resume and (out / LOG_NAME).exists():
        raise TrainingError(f"{out} holds a training run: pass --resume, or another --out")
    out.mkdir(parents=True, exist_ok=True)
    if torch.device(device).type == "cpu":
        torch.use_deterministic_algorithms(True)
    wall, cpu = time.perf_counter(), time.process_time()
    trainer = Trainer(config, out, seed, device, tensorboard)
    if resume and (out / LOG_NAME).exists():
        trainer.load_checkpoint()
    checkpoints.record_machine(out, trainer.episode, config.threads)
    first = (trainer.episode, trainer.updates)
    trainer.run(episodes or config.episodes, progress)
    trainer.times = _record_times(out, first, trainer, time.perf_counter() - wall,
                                  time.process_time() - cpu)  # fmt: skip
    return trainer


def _record_times(out: Path, first: tuple[int, int], trainer: Trainer, wall: float,
                  cpu: float) -> dict[str, Any]:  # fmt: skip
    """Append this start's wall and CPU seconds, by part, to the run's ``times.json`` (``first``:
    the episodes and updates done when it started)."""
    import json

    path = out / TIMES_NAME
    sessions = json.loads(path.read_text()) if path.is_file() else []
    session = {
        "from_episode": first[0], "to_episode": trainer.episode, "envs": trainer.config.envs,
        "device": trainer.device, "wall_s": round(wall, 1), "cpu_s": round(cpu, 1),
        "cpu_s_by_part": {k: round(v, 1) for k, v in trainer.seconds.items()},
        "updates": trainer.updates - first[1],
        "load_average": [round(x, 2) for x in os.getloadavg()],
    }  # fmt: skip
    sessions.append(session)
    path.write_text(json.dumps(sessions, indent=1) + "\n")
    return session


def describe_times(times: dict[str, Any]) -> str:
    """One line of a start's ``times.json`` entry, for the command to print."""
    parts = times["cpu_s_by_part"]
    collect = parts["collect"] - parts["update"]
    load = ", ".join(f"{x:.1f}" for x in times["load_average"])
    return (
        f"episodes {times['from_episode']} to {times['to_episode']} on {times['envs']} slots "
        f"({times['device']}): {times['wall_s']:.0f} s wall, {times['cpu_s']:.0f} s CPU "
        f"(collecting {collect:.0f}, {times['updates']} updates {parts['update']:.0f}, "
        f"selection {parts['selection']:.0f}); load average {load}"
    )


def _dataset(config: TrainingConfig) -> Any:
    from benchmark.dataset import load_dataset

    return load_dataset(config.dataset)


def _torch_generator(seq: np.random.SeedSequence) -> torch.Generator:
    g = torch.Generator()
    g.manual_seed(int(seq.generate_state(1, np.uint64)[0] >> 1))
    return g


def _tensorboard(out: Path) -> Any:
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        raise TrainingError("--tensorboard needs TensorBoard: pip install tensorboard") from None
    return SummaryWriter(str(out / "tensorboard"))
