"""Collecting MAPPO's training batches from the batched environment: K episodes side by side
(:class:`~benchmark.envs.batched.BatchedExplorationEnv`), every robot's direction drawn from
the shared actor over its open sectors, every robot's value from the critic.

Each batch starts K fresh episodes, seeded from the run's episode generator, so between two
iterations a run's whole state is its networks, optimisers, value statistics and generators
(a resumed run continues bit for bit). The env resets a slot the step its episode ends; the
next step there is a new episode (``starts``), which GAE and the recurrent state respect.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from benchmark.dataset import Dataset
from benchmark.envs.batched import BatchedExplorationEnv
from benchmark.mappo.config import MappoConfig
from benchmark.mappo.features import SECTOR_FEATURES, network_input, sector_features
from benchmark.mappo.model import Actor, Critic, masked_logits


def make_env(config: MappoConfig, split: str = "train", num_envs: int | None = None,
             dataset: Dataset | None = None) -> BatchedExplorationEnv:  # fmt: skip
    """The batched env MAPPO trains on, or, with another ``split``, is validated on (there
    with all of the dataset's conditions: each episode's options name its own); ``dataset``
    the config's, already loaded."""
    return BatchedExplorationEnv(
        num_envs or config.num_envs, dataset or config.dataset, split,
        config.conditions if split == "train" else None, reward=config.reward,
        observation_format="egocentric", egocentric_radius=config.radius,
        action_format="directions",
    )  # fmt: skip


def env_inputs(env: BatchedExplorationEnv, observations: dict[str, np.ndarray]) -> np.ndarray:
    """float32[K, N, D]: every robot's network input (:mod:`benchmark.mappo.features`)."""
    masks = observations["action_mask"]
    features = sector_features(masks, env.sector_distances(), env.direction_taken)
    return network_input(observations["observation"], features)


def critic_inputs(actor_in: torch.Tensor, centralised: bool) -> torch.Tensor:
    """[..., N, D (+ N * 24)]: each robot's own input, and with a centralised critic every
    robot's sector numbers after it (robot 0's first)."""
    if not centralised:
        return actor_in
    team = actor_in[..., -SECTOR_FEATURES:].flatten(-2)
    team = team.unsqueeze(-2).expand(*actor_in.shape[:-1], team.shape[-1])
    return torch.cat([actor_in, team], dim=-1)


@dataclass
class Rollout:
    """One batch, time first: [T, K, N, ...] per robot, [T, K] per episode slot."""

    inputs: torch.Tensor
    masks: torch.Tensor
    actions: torch.Tensor
    log_probs: torch.Tensor
    values: torch.Tensor
    """The critic's outputs at collection, in the value normaliser's units."""
    rewards: torch.Tensor
    dones: torch.Tensor
    """bool[T, K]: the slot's episode ended with this step."""
    starts: torch.Tensor
    """bool[T, K]: this step is the first of an episode."""
    last_values: torch.Tensor
    """[K, N]: the critic's values after the last step (the bootstrap of unfinished episodes)."""
    actor_states: torch.Tensor
    """[T, K * N, H]: the actor's recurrent state before each step (zeros without a GRU)."""
    critic_states: torch.Tensor
    episodes: list[dict[str, float]]
    """The episodes that ended in the batch: steps, completed, coverage, return."""


class Collector:
    def __init__(self, config: MappoConfig, device: torch.device) -> None:
        self.config, self.device = config, device
        self.env = make_env(config)
        self.n_robots = self.env.n_robots

    def collect(self, actor: Actor, critic: Critic, seed: int, sampler: torch.Generator) -> Rollout:
        """One batch from K fresh episodes (slot k seeded ``seed + k``); directions drawn with
        ``sampler`` (a CPU generator, so that any device draws the same numbers)."""
        c, env, dev = self.config, self.env, self.device
        k, n, t_len = c.num_envs, self.n_robots, c.rollout_steps
        observations, _ = env.reset(seed=seed)
        zeros = torch.zeros(k * n, c.hidden, device=dev)
        actor_state, critic_state = zeros, zeros.clone()
        starts = torch.ones(k, dtype=torch.bool)
        record: dict[str, list[Any]] = {name: [] for name in (
            "inputs", "masks", "actions", "log_probs", "values", "rewards", "dones", "starts",
            "actor_states", "critic_states")}  # fmt: skip
        returns = np.zeros(k)
        episodes: list[dict[str, float]] = []
        for _ in range(t_len):
            x = torch.from_numpy(env_inputs(env, observations)).to(dev)
            mask = torch.from_numpy(observations["action_mask"]).to(dev).bool()
            robot_starts = starts.to(dev).repeat_interleave(n)[None]
            record["actor_states"].append(actor_state)
            record["critic_states"].append(critic_state)
            with torch.no_grad():
                logits, actor_state = actor(x.reshape(1, k * n, -1), actor_state, robot_starts)
                value, critic_state = critic(
                    critic_inputs(x, c.centralised_critic).reshape(1, k * n, -1),
                    critic_state, robot_starts,
                )  # fmt: skip
                logits = masked_logits(logits[0].reshape(k, n, -1), mask)
                log_p = torch.log_softmax(logits, dim=-1)
            probs = log_p.exp().cpu().reshape(k * n, -1).double()
            actions = torch.multinomial(probs, 1, generator=sampler).reshape(k, n)
            observations, rewards, terminated, truncated, infos = env.step(actions.numpy())
            done = terminated | truncated
            returns += rewards[:, 0]
            for slot in np.flatnonzero(done):
                episodes.append(_episode(infos, int(slot), float(returns[slot])))
                returns[slot] = 0.0
            for name, value_ in (
                ("inputs", x), ("masks", mask), ("actions", actions.to(dev)),
                ("log_probs", log_p.gather(-1, actions.to(dev)[..., None])[..., 0]),
                ("values", value[0].reshape(k, n)), ("starts", starts.to(dev)),
                ("rewards", torch.from_numpy(rewards).float().to(dev)),
                ("dones", torch.from_numpy(done).to(dev)),
            ):  # fmt: skip
                record[name].append(value_)
            starts = torch.from_numpy(done.copy())
        x = torch.from_numpy(env_inputs(env, observations)).to(dev)
        with torch.no_grad():
            last, _ = critic(critic_inputs(x, c.centralised_critic).reshape(1, k * n, -1),
                             critic_state, starts.to(dev).repeat_interleave(n)[None])  # fmt: skip
        stacked = {name: torch.stack(values) for name, values in record.items()}
        return Rollout(**stacked, last_values=last[0].reshape(k, n), episodes=episodes)


def _episode(infos: dict[str, np.ndarray], slot: int, score_return: float) -> dict[str, float]:
    return {
        "steps": float(infos["episode_steps"][slot, 0]),
        "completed": float(infos["episode_completed"][slot, 0]),
        "coverage": float(infos["episode_coverage"][slot, 0]),
        "return": score_return,
    }
