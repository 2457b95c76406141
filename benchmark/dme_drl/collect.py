"""DME-DRL's experience, collected from K training episodes at once on the batched environment.

Each step: every robot of every slot runs DME-DRL's decision rule (:mod:`benchmark.dme_drl.team`),
the robots that decide get their directions from their actors in one batch per robot (a
Gumbel-softmax sample, :meth:`~benchmark.dme_drl.maddpg.MADDPG.explore_batch`), then slot by slot
each decision event stores the team's transition it ends (and learns when an update is due), and
one compiled call steps every slot. Transitions, rewards and the end of an episode are the
single-episode trainer's: a decision event's transition runs to the slot's next event, its
rewards summed in between; a completed map is terminal, a run out of time bootstraps from what
each robot would decide on its last observation.

Episodes are numbered in the order they start and each is drawn as ``ExplorationEnv.reset(seed=
episode_seed(e))`` draws it. Episodes are played in blocks (between checkpoints, and up to the end
of the warm-up): a block's episodes are handed to slots as they free up, a slot with none left
idles, and the block ends when its last episode has; so every checkpoint holds no episode in
flight, and a resumed run plays on exactly as the uninterrupted one. With one slot this is the
episode-by-episode trainer, step for step and draw for draw.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from benchmark.dataset import Dataset
from benchmark.dme_drl.config import TrainingConfig
from benchmark.dme_drl.goal_env import Assignment, GoalEnv
from benchmark.dme_drl.maddpg import Losses
from benchmark.dme_drl.team import TeamController
from benchmark.envs.tally import DISTANCES

LOG_FIELDS = ("episode", "map", "condition", "start", "steps", "completed", "coverage",
              "team_reward", "distance", "decisions", "transitions", "updates",
              "actor_loss", "critic_loss")  # fmt: skip


@dataclass(frozen=True)
class EpisodeLog:
    row: dict[str, Any]
    """The episode's row of ``log.csv``, by ``LOG_FIELDS``."""


Explore = Callable[[int, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""Robot r's directions int64[B] for B decisions' frames, extras and masks."""
Store = Callable[[dict[str, Any], bool], Losses | None]
"""Adds a transition to the replay buffer; where it may learn (True: a decision event's store in
a learning block) it also updates when an update is due, and returns that update's losses."""


@dataclass
class _Tally:
    """What one episode adds up as it is played, for its log row."""

    team_reward: float = 0.0
    distance: float = 0.0
    decisions: int = 0
    transitions: int = 0
    updates: int = 0
    actor_losses: list[float] = field(default_factory=list)
    critic_losses: list[float] = field(default_factory=list)


@dataclass
class _Pending:
    """The transition a slot's last decision event began: its inputs, directions, deciders, and
    each robot's reward so far."""

    joint: dict[str, np.ndarray]
    action: np.ndarray
    decided: np.ndarray
    reward: np.ndarray


class Collector:
    """K slots of ``ds``'s training split, whose robots' directions come from ``explore`` and
    whose transitions go to ``store``; ``episode_seed(e)`` is the reset seed of training episode
    ``e``."""

    def __init__(self, config: TrainingConfig, ds: Dataset, explore: Explore, store: Store,
                 episode_seed: Callable[[int], int]) -> None:  # fmt: skip
        k = config.envs
        self.config, self.explore, self.store = config, explore, store
        self.episode_seed = episode_seed
        self.env = GoalEnv(k, ds, config.split, config.conditions, self._assign,
                           w_new=config.w_new, w_dist=config.w_dist, reward="thesis")  # fmt: skip
        self.n = self.env.n_robots
        self.team = TeamController(k, self.n, self.env.shape, config.distance_inputs)
        self.episode = np.full(k, -1, dtype=np.int64)
        """The training episode each slot plays, -1 idle."""
        self._assigned = np.full(k, -1, dtype=np.int64)
        self.pending: list[_Pending | None] = [None] * k
        self.tallies = [_Tally() for _ in range(k)]
        self.next_episode = self.block_end = 0
        self._finished: dict[int, EpisodeLog] = {}
        self._next_logged = 0

    def _assign(self, slot: int) -> Assignment:
        if self.next_episode >= self.block_end:
            self._assigned[slot] = -1
            return None
        e = self._assigned[slot] = self.next_episode
        self.next_episode += 1
        return self.episode_seed(e), None

    # ------------------------------------------------------------------------------ a block

    def play(self, start: int, end: int, learning: bool,
             logged: Callable[[EpisodeLog], None]) -> None:  # fmt: skip
        """Play training episodes ``start`` to ``end`` - 1, calling ``logged`` with each one's
        row in episode order; ``learning``: whether their decision events may update."""
        self.next_episode, self.block_end = start, end
        self._next_logged = start
        obs, _ = self.env.reset()
        for slot in range(self.env.num_envs):
            self._start(slot)
        while self.env.active.any():
            obs = self._step(obs, learning, logged)

    def _start(self, slot: int) -> None:
        self.episode[slot] = self._assigned[slot]
        self.team.reset(slot)
        self.pending[slot] = None
        self.tallies[slot] = _Tally()

    def _step(self, obs: dict[str, np.ndarray], learning: bool,
              logged: Callable[[EpisodeLog], None]) -> dict[str, np.ndarray]:  # fmt: skip
        """One step of every slot from its observations ``obs``: decisions, their transitions
        (and updates), the step, rewards summed, ended episodes closed; the next observations."""
        env, team = self.env, self.team
        active = env.active.copy()
        best = env.slots.best
        decided = team.decide(obs, env.slots.partners(), best, active)
        if decided.any():
            team.commit(decided, self._choose(decided), best)
            for slot in np.flatnonzero(decided.any(axis=1)).tolist():
                self._on_decisions(slot, decided[slot], learning)
        obs, rewards, completed, _, _ = env.step_goals(team.goals(active))
        ended = [] if env.final is None else env.final.slots.tolist()
        step_rewards = rewards.astype(np.float32)
        moved = env.last_distance.copy()
        for j, slot in enumerate(ended):
            moved[slot] = _last_moves(env.final.trajectories[j].positions)  # type: ignore[union-attr]
        for slot in np.flatnonzero(active).tolist():
            tally = self.tallies[slot]
            tally.team_reward += float(step_rewards[slot].sum())
            tally.distance += float(moved[slot].sum())
            pending = self.pending[slot]
            if pending is not None:
                pending.reward += step_rewards[slot]
        for j, slot in enumerate(ended):
            if active[slot]:
                self._end(slot, j, bool(completed[slot]), logged)
            self._start(slot)
        return obs

    def _choose(self, decided: np.ndarray) -> np.ndarray:
        """int64[K, N]: the deciders' directions, robot by robot, each robot's in one batch."""
        team = self.team
        directions = np.full(decided.shape, -1, dtype=np.int64)
        for r in range(self.n):
            ks = np.flatnonzero(decided[:, r])
            if len(ks):
                directions[ks, r] = self.explore(r, team.frames[ks, r], team.extras[ks, r],
                                                 team.mask[ks, r])  # fmt: skip
        return directions

    # ------------------------------------------------------------------------------ transitions

    def _on_decisions(self, slot: int, decided: np.ndarray, learning: bool) -> None:
        """Store the transition these decisions end (learning when due) and begin the next."""
        tally = self.tallies[slot]
        tally.decisions += int(decided.sum())
        joint = self.team.joint(slot)
        pending = self.pending[slot]
        if pending is not None:
            losses = self._store(slot, pending, joint, decided, done=False, learn=learning)
            if losses is not None:
                tally.updates += 1
                tally.critic_losses.append(losses.critic)
                if not np.isnan(losses.actor):
                    tally.actor_losses.append(losses.actor)
        self.pending[slot] = _Pending(joint, self.team.direction[slot].copy(), decided.copy(),
                                      np.zeros(self.n, dtype=np.float32))  # fmt: skip

    def _store(self, slot: int, pending: _Pending, joint: dict[str, np.ndarray],
               next_decided: np.ndarray, done: bool, learn: bool) -> Losses | None:  # fmt: skip
        self.tallies[slot].transitions += 1
        transition = {
            **pending.joint, "action": pending.action, "decided": pending.decided,
            "reward": pending.reward, "next_frames": joint["frames"],
            "next_extras": joint["extras"], "next_mask": joint["mask"],
            "next_decided": next_decided, "done": done,
        }  # fmt: skip
        return self.store(transition, learn)

    def _end(self, slot: int, j: int, completed: bool,
             logged: Callable[[EpisodeLog], None]) -> None:  # fmt: skip
        """Slot ``slot``'s episode ended in the last step (row ``j`` of ``env.final``): its last
        transition, then its log row, handed on in episode order."""
        final = self.env.final
        assert final is not None
        pending = self.pending[slot]
        if pending is not None:
            if completed:
                joint, next_decided = self.team.joint(slot), np.zeros(self.n, dtype=bool)
            else:  # out of time: bootstrap from what each robot would decide now
                last = {key: value[j] for key, value in final.observations.items()}
                joint, next_decided = self.team.peek(slot, last)
            self._store(slot, pending, joint, next_decided, done=completed, learn=False)
        self._finished[int(self.episode[slot])] = EpisodeLog(
            self._row(slot, final.keys[j], final.trajectories[j], completed)
        )
        while self._next_logged in self._finished:
            logged(self._finished.pop(self._next_logged))
            self._next_logged += 1

    def _row(self, slot: int, key: Any, trajectory: Any, completed: bool) -> dict[str, Any]:
        tally, ds = self.tallies[slot], self.env.ds
        return {
            "episode": int(self.episode[slot]),
            "map": key.map_index,
            "condition": ds.conditions[key.condition].name,
            "start": ds.manifest.start_corners[key.start],
            "steps": len(trajectory.positions) - 1,
            "completed": int(completed),
            "coverage": round(int(trajectory.known[-1]) / trajectory.n_explorable, 6),
            "team_reward": round(tally.team_reward, 6),
            "distance": round(tally.distance, 6),
            "decisions": tally.decisions,
            "transitions": tally.transitions,
            "updates": tally.updates,
            "actor_loss": _mean(tally.actor_losses),
            "critic_loss": _mean(tally.critic_losses),
        }


def _last_moves(positions: np.ndarray) -> np.ndarray:
    """float64[N]: each robot's distance in the last step of a trajectory's positions."""
    d = np.abs(positions[-1].astype(np.int64) - positions[-2].astype(np.int64)).sum(axis=1)
    return DISTANCES[d]


def _mean(values: list[float]) -> float | str:
    return round(float(np.mean(values)), 6) if values else ""
