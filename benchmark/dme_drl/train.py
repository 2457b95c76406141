"""DME-DRL's training loop on the PettingZoo environment, with checkpoints and resume.

Every random number comes from the run's seed: the networks' initial weights, the episodes
drawn (map, condition, start corner and a fresh failure schedule, via ``ExplorationEnv.reset``),
the exploration noise and the replay samples. With the same seed, configuration, PyTorch version
and thread count, a CPU run gives the same weights byte for byte, resumed or not.

The output folder holds ``log.csv`` (one row per episode), ``checkpoint/`` (the latest state:
networks, optimisers, replay buffer, generators, written atomically), ``weights.pt`` (the
actors, what a submission ships) and, if asked, a TensorBoard log. With ``select`` in the
configuration, also ``snapshots/`` (every checkpoint's actors), ``selection.csv`` (each played
on the validation episodes) and ``weights-last.pt``; ``weights.pt`` is then the best snapshot
(``benchmark.dme_drl.selection``).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from benchmark.api.policy import Action
from benchmark.dme_drl import selection
from benchmark.dme_drl.config import TrainingConfig
from benchmark.dme_drl.controller import Chooser, DMEController, n_extras
from benchmark.dme_drl.features import HISTORY, DecisionInputs
from benchmark.dme_drl.maddpg import MADDPG
from benchmark.dme_drl.replay import ReplayBuffer
from benchmark.dme_drl.sectors import N_DIRECTIONS
from benchmark.dme_drl.weights import WEIGHTS_NAME, save_weights
from benchmark.envs.exploration import ExplorationEnv
from benchmark.learning import checkpoints

LOG_NAME = "log.csv"
LOG_FIELDS = ("episode", "map", "condition", "start", "steps", "completed", "coverage",
              "team_reward", "distance", "decisions", "transitions", "updates",
              "actor_loss", "critic_loss")  # fmt: skip


class TrainingError(Exception):
    """A training run that cannot start or resume; the message says why."""


@dataclass(frozen=True)
class EpisodeLog:
    row: dict[str, Any]
    """The episode's row of ``log.csv``, by ``LOG_FIELDS``."""


Progress = Callable[[int, int, EpisodeLog], None]
"""Called after each episode with (episodes done, episodes in all, that episode's log)."""


@dataclass
class _Tally:
    """What one episode adds up as it is played, for its log row and the run's counters."""

    team_reward: float = 0.0
    distance: float = 0.0
    decisions: int = 0
    transitions: int = 0
    updates: int = 0
    actor_losses: list[float] = field(default_factory=list)
    critic_losses: list[float] = field(default_factory=list)


class _Team:
    """The controllers of one episode and the latest decision inputs of each robot."""

    def __init__(self, n: int, shape: tuple[int, int], config: TrainingConfig,
                 choose: Callable[[int, DecisionInputs], int]) -> None:  # fmt: skip
        self.controllers = [
            DMEController(shape, _for_robot(choose, r), config.distance_inputs) for r in range(n)
        ]
        extras = n_extras(n, config.distance_inputs)
        blank = DecisionInputs(
            np.full((HISTORY, *shape), -1, dtype=np.int8),
            np.zeros(extras, dtype=np.float32),
            np.zeros(N_DIRECTIONS, dtype=bool),
        )
        self.inputs = [blank] * n

    def directions(self) -> np.ndarray:
        return np.array([-1 if c.direction is None else c.direction for c in self.controllers])

    def joint(self) -> dict[str, np.ndarray]:
        return {
            "frames": np.stack([i.frames for i in self.inputs]),
            "extras": np.stack([i.extras for i in self.inputs]),
            "mask": np.stack([i.mask for i in self.inputs]),
        }


class Trainer:
    def __init__(self, config: TrainingConfig, out: Path, seed: int, device: str = "cpu",
                 tensorboard: bool = False) -> None:  # fmt: skip
        self.config, self.out, self.seed, self.device = config, out, seed, device
        torch.set_num_threads(config.threads)
        self.env = ExplorationEnv(config.dataset, config.split, config.conditions,
                                  config.w_new, config.w_dist, reward="thesis")  # fmt: skip
        self.n = len(self.env.possible_agents)
        self.shape = self.env.shape
        self.n_extras = n_extras(self.n, config.distance_inputs)
        root = np.random.SeedSequence(seed)
        init, noise, replay, episodes = root.spawn(4)
        self.torch_init = _torch_generator(init)
        self.noise = _torch_generator(noise)
        self.replay_rng = np.random.default_rng(replay)
        self.episode_seeds = episodes
        self.agent = MADDPG(config, self.n, self.n_extras, self.torch_init, device)
        self.buffer = ReplayBuffer(config.replay_capacity, self.n, self.shape, self.n_extras)
        self.episode = 0
        self.transitions = 0
        self.updates = 0
        self.writer = _tensorboard(out) if tensorboard else None
        # Checked before the first episode: a run that cannot select says so at once.
        self.selection_keys = selection.selection_keys(self.env.ds) if config.select else []

    # ------------------------------------------------------------------------------ episodes

    def episode_seed(self, episode: int) -> int:
        """The reset seed of episode ``episode``: a pure function of the run's seed."""
        parent = self.episode_seeds
        child = np.random.SeedSequence(parent.entropy, spawn_key=(*parent.spawn_key, episode))
        return int(child.generate_state(1, np.uint64)[0] >> 1)

    def play_episode(self) -> EpisodeLog:
        env = self.env
        env.reset(seed=self.episode_seed(self.episode))
        team = _Team(self.n, self.shape, self.config,
                     lambda r, inputs: self.agent.explore(r, inputs, self.noise))  # fmt: skip
        tally = _Tally()
        learning = self.episode >= self.config.warmup_episodes
        pending: dict[str, Any] | None = None
        terminated = truncated = False
        while env.agents:
            actions, decided = self._act(team)
            if decided.any():
                pending = self._on_decisions(team, decided, pending, tally, learning)
            _, rewards, terms, truncs, _ = env.step(actions)
            step_rewards = np.array([rewards[a] for a in env.possible_agents], dtype=np.float32)
            tally.team_reward += float(step_rewards.sum())
            tally.distance += float(env.last_distance.sum())
            if pending is not None:
                pending["reward"] += step_rewards
            terminated = any(terms.values())
            truncated = any(truncs.values())
        if pending is not None:
            if terminated:
                self._store(pending, team.joint(), np.zeros(self.n, dtype=bool), done=True)
            else:  # out of time: bootstrap from what each robot would decide now
                self._store(pending, *self._peek(team), done=False)
            tally.transitions += 1
        self.transitions += tally.transitions
        self.updates += tally.updates
        row = self._log_row(tally, completed=terminated and not truncated)
        self.episode += 1
        return EpisodeLog(row)

    def _act(self, team: _Team) -> tuple[dict[str, Action], np.ndarray]:
        """Every robot's action this step, and which robots decided anew (their inputs kept)."""
        actions = {}
        decided = np.zeros(self.n, dtype=bool)
        for r, controller in enumerate(team.controllers):
            actions[self.env.possible_agents[r]] = controller.act(self.env.observe_robot(r))
            if controller.last_inputs is not None:
                decided[r] = True
                team.inputs[r] = controller.last_inputs
        return actions, decided

    def _on_decisions(self, team: _Team, decided: np.ndarray, pending: dict[str, Any] | None,
                      tally: _Tally, learning: bool) -> dict[str, Any]:  # fmt: skip
        """Store the transition these decisions end, learn when an update is due, and return the
        transition they begin (its reward summed over the steps until the next decision)."""
        c = self.config
        tally.decisions += int(decided.sum())
        joint = team.joint()
        if pending is not None:
            self._store(pending, joint, decided, done=False)
            tally.transitions += 1
            due = (self.transitions + tally.transitions) % c.update_every == 0
            if learning and due and self.buffer.size >= c.batch_size:
                losses = self.agent.update(
                    self.buffer.sample(c.batch_size, self.replay_rng), self.noise
                )
                tally.updates += 1
                tally.critic_losses.append(losses.critic)
                if not np.isnan(losses.actor):
                    tally.actor_losses.append(losses.actor)
        return {**joint, "action": team.directions(), "decided": decided,
                "reward": np.zeros(self.n, dtype=np.float32)}  # fmt: skip

    def _log_row(self, tally: _Tally, completed: bool) -> dict[str, Any]:
        """The episode's row of ``log.csv``, once it has ended."""
        world = self.env._require_world()
        spec_key = self.env.key
        assert spec_key is not None
        return {
            "episode": self.episode,
            "map": spec_key.map_index,
            "condition": self.env.ds.conditions[spec_key.condition].name,
            "start": self.env.ds.manifest.start_corners[spec_key.start],
            "steps": world.step,
            "completed": int(completed),
            "coverage": round(world.coverage, 6),
            "team_reward": round(tally.team_reward, 6),
            "distance": round(tally.distance, 6),
            "decisions": tally.decisions,
            "transitions": tally.transitions,
            "updates": tally.updates,
            "actor_loss": _mean(tally.actor_losses),
            "critic_loss": _mean(tally.critic_losses),
        }

    def _peek(self, team: _Team) -> tuple[dict[str, np.ndarray], np.ndarray]:
        decided = np.zeros(self.n, dtype=bool)
        for r, controller in enumerate(team.controllers):
            inputs = controller.peek(self.env.observe_robot(r))
            if inputs is not None:
                team.inputs[r] = inputs
                decided[r] = True
        return team.joint(), decided

    def _store(self, pending: dict[str, Any], joint: dict[str, np.ndarray],
               next_decided: np.ndarray, done: bool) -> None:  # fmt: skip
        self.buffer.add(
            frames=pending["frames"], extras=pending["extras"], mask=pending["mask"],
            action=pending["action"], decided=pending["decided"], reward=pending["reward"],
            next_frames=joint["frames"], next_extras=joint["extras"], next_mask=joint["mask"],
            next_decided=next_decided, done=done,
        )  # fmt: skip

    # ------------------------------------------------------------------------------ running

    def run(self, episodes: int, progress: Progress | None = None) -> None:
        """Train until ``episodes`` episodes are done in all (a resumed run continues)."""
        log_path = self.out / LOG_NAME
        new_log = not log_path.exists()
        with log_path.open("a", newline="") as f:
            writer = csv.DictWriter(f, LOG_FIELDS, lineterminator="\n")
            if new_log:
                writer.writeheader()
            while self.episode < episodes:
                log = self.play_episode()
                writer.writerow(log.row)
                self._tensorboard(log)
                if self.episode % self.config.checkpoint_every == 0 or self.episode == episodes:
                    f.flush()
                    os.fsync(f.fileno())
                    if self.config.select:
                        self.keep_snapshot()
                    self.save_checkpoint()
                if progress is not None:
                    progress(self.episode, episodes, log)
        if self.config.select:
            self.ship_best()
        else:
            self.save_actors(self.out / WEIGHTS_NAME)
        if self.writer is not None:
            self.writer.close()

    def keep_snapshot(self) -> None:
        """Keep this checkpoint's actors and log how they play the validation episodes."""
        selection.keep(self.out, self.episode, self.save_actors, self.env.ds, self.selection_keys)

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
        """Everything a resume needs (``benchmark.checkpoints``: replaced whole, atomically)."""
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
            state = torch.load(folder / "state.pt", weights_only=True)
            self.agent.load_state_dict(state["agent"])
            self.torch_init.set_state(state["init"])
            self.noise.set_state(state["noise"])
            self.buffer.load(folder / "replay.npz")
            self.replay_rng.bit_generator.state = meta["replay_rng"]
            self.episode, self.transitions = meta["episode"], meta["transitions"]
            self.updates = meta["updates"]
        except (OSError, RuntimeError, KeyError, TypeError, ValueError, EOFError) as exc:
            raise TrainingError(f"{folder}: the checkpoint does not load ({exc})") from None
        _keep_rows(self.out / LOG_NAME, self.episode)
        selection.keep_until(self.out / selection.SELECTION_NAME, self.episode)


def train(config: TrainingConfig, out: Path, seed: int, episodes: int | None = None,
          resume: bool = False, device: str = "cpu", tensorboard: bool = False,
          progress: Progress | None = None) -> Trainer:  # fmt: skip
    """Train (or resume) into ``out``; refuses to overwrite a run without ``resume``."""
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise TrainingError("--device cuda, but PyTorch sees no CUDA device here")
    if not resume and (out / LOG_NAME).exists():
        raise TrainingError(f"{out} holds a training run: pass --resume, or another --out")
    out.mkdir(parents=True, exist_ok=True)
    if device == "cpu":
        torch.use_deterministic_algorithms(True)
    trainer = Trainer(config, out, seed, device, tensorboard)
    if resume and (out / LOG_NAME).exists():
        trainer.load_checkpoint()
    checkpoints.record_machine(out, trainer.episode, config.threads)
    trainer.run(episodes or config.episodes, progress)
    return trainer


def _for_robot(choose: Callable[[int, DecisionInputs], int], robot: int) -> Chooser:
    return lambda inputs: choose(robot, inputs)


def _torch_generator(seq: np.random.SeedSequence) -> torch.Generator:
    g = torch.Generator()
    g.manual_seed(int(seq.generate_state(1, np.uint64)[0] >> 1))
    return g


def _mean(values: list[float]) -> float | str:
    return round(float(np.mean(values)), 6) if values else ""


def _keep_rows(path: Path, episodes: int) -> None:
    """Drop log rows of episodes after the checkpoint: they are played again."""
    if not path.exists():
        return
    lines = path.read_text().splitlines(keepends=True)
    kept = lines[: 1 + episodes]
    if len(kept) != len(lines) or (kept and not kept[-1].endswith("\n")):
        path.write_text("".join(line if line.endswith("\n") else "" for line in kept))


def _tensorboard(out: Path) -> Any:
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        raise TrainingError("--tensorboard needs TensorBoard: pip install tensorboard") from None
    return SummaryWriter(str(out / "tensorboard"))
