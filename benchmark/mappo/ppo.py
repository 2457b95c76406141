"""MAPPO's update on one batch (Yu et al. 2022): GAE over the denormalised values, advantages
standardised over the batch, PPO's clipped surrogate with an entropy bonus for the actor, and
for the critic the Huber loss to the normalised returns, clipped around the value predicted at
collection (the larger of the two losses, as PPO's value clipping takes it). Actor and critic
have an Adam optimiser each and their gradients clipped by norm, as in the paper's code.

Every sample is a sequence of ``chunk_length`` steps of one robot with the recurrent state at
its start (length 1 without a GRU), so one loop trains both kinds of network. The minibatch
order comes from the generator passed in.
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F

from benchmark.mappo.config import MappoConfig
from benchmark.mappo.model import Actor, Critic, masked_logits
from benchmark.mappo.rollout import Rollout, critic_inputs
from benchmark.mappo.value_norm import ValueNorm

STATS = ("policy_loss", "value_loss", "entropy", "kl", "clip_fraction", "explained_variance")


def gae(rollout: Rollout, values: torch.Tensor, last: torch.Tensor, gamma: float,
        lam: float) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """Advantages and returns [T, K, N] from the denormalised ``values`` [T, K, N] and ``last``
    [K, N]; an episode that ended at t takes nothing from t + 1 (a new episode there)."""
    rewards, dones = rollout.rewards, rollout.dones
    advantages = torch.zeros_like(values)
    running = torch.zeros_like(last)
    for t in reversed(range(values.shape[0])):
        following = last if t == values.shape[0] - 1 else values[t + 1]
        alive = (~dones[t]).to(values.dtype)[:, None]
        delta = rewards[t] + gamma * following * alive - values[t]
        running = delta + gamma * lam * alive * running
        advantages[t] = running
    return advantages, advantages + values


def _huber(error: torch.Tensor, delta: float) -> torch.Tensor:
    return F.huber_loss(error, torch.zeros_like(error), delta=delta, reduction="none")


def update(actor: Actor, critic: Critic, optimisers: tuple[torch.optim.Optimizer, ...],
           value_norm: ValueNorm, rollout: Rollout, config: MappoConfig,
           generator: torch.Generator) -> dict[str, Any]:  # fmt: skip
    """``epochs`` passes of ``minibatches`` over the batch; returns :data:`STATS`, the
    minibatches' means and the batch's explained variance (of the returns by the values)."""
    c = config
    values = value_norm.denormalise(rollout.values)
    advantages, returns = gae(rollout, values, value_norm.denormalise(rollout.last_values),
                              c.gamma, c.gae_lambda)  # fmt: skip
    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-5)
    explained = 1 - float((returns - values).var() / returns.var().clamp_min(1e-8))
    t, k, n = rollout.actions.shape
    length = c.chunk_length if c.recurrent else 1
    per_robot = rollout.starts.repeat_interleave(n, dim=1)  # [T, K * N]
    data = {
        "inputs": rollout.inputs.reshape(t, k * n, -1),
        "critic_inputs": critic_inputs(rollout.inputs, c.centralised_critic).reshape(t, k * n, -1),
        "masks": rollout.masks.reshape(t, k * n, -1), "actions": rollout.actions.reshape(t, -1),
        "log_probs": rollout.log_probs.reshape(t, -1), "values": rollout.values.reshape(t, -1),
        "advantages": advantages.reshape(t, -1), "returns": returns.reshape(t, -1),
        "starts": per_robot,
    }  # fmt: skip
    seqs = {name: _chunks(value, length) for name, value in data.items()}
    states = (rollout.actor_states[::length].reshape(-1, c.hidden),
              rollout.critic_states[::length].reshape(-1, c.hidden))  # fmt: skip
    count = seqs["actions"].shape[1]
    sums: dict[str, float] = {}
    batches = 0
    for _ in range(c.epochs):
        order = torch.randperm(count, generator=generator).to(rollout.actions.device)
        for part in order.chunk(c.minibatches):
            step = _minibatch(actor, critic, optimisers, value_norm, seqs, states, part, c)
            for name, value in step.items():
                sums[name] = sums.get(name, 0.0) + value
            batches += 1
    out = {name: round(total / batches, 6) for name, total in sums.items()}
    out["explained_variance"] = round(explained, 6)
    return out


def _chunks(tensor: torch.Tensor, length: int) -> torch.Tensor:
    """[T, B, ...] as [L, (T / L) * B, ...]: chunk c of column b is column ``c * B + b``."""
    t, b = tensor.shape[:2]
    rows = tensor.reshape(t // length, length, b, *tensor.shape[2:])
    return rows.transpose(0, 1).reshape(length, (t // length) * b, *tensor.shape[2:])


# Why this is long: one minibatch's actor and critic steps share its slices and statistics.
def _minibatch(actor: Actor, critic: Critic, optimisers: tuple[torch.optim.Optimizer, ...],
               value_norm: ValueNorm, seqs: dict[str, torch.Tensor],
               states: tuple[torch.Tensor, torch.Tensor], part: torch.Tensor,
               c: MappoConfig) -> dict[str, float]:  # fmt: skip
    mb = {name: value[:, part] for name, value in seqs.items()}
    logits, _ = actor(mb["inputs"], states[0][part], mb["starts"])
    log_p = torch.log_softmax(masked_logits(logits, mb["masks"]), dim=-1)
    new = log_p.gather(-1, mb["actions"][..., None])[..., 0]
    ratio = torch.exp(new - mb["log_probs"])
    adv = mb["advantages"]
    surrogate = torch.min(ratio * adv, ratio.clamp(1 - c.clip, 1 + c.clip) * adv)
    entropy = -(log_p.exp() * log_p).sum(-1).mean()
    policy_loss = -surrogate.mean()
    actor_optim, critic_optim = optimisers
    actor_optim.zero_grad()
    (policy_loss - c.entropy_coef * entropy).backward()
    torch.nn.utils.clip_grad_norm_(actor.parameters(), c.max_grad_norm)
    actor_optim.step()

    value_norm.update(mb["returns"])
    target = value_norm.normalise(mb["returns"])
    predicted, _ = critic(mb["critic_inputs"], states[1][part], mb["starts"])
    loss = _huber(target - predicted, c.huber_delta)
    if c.value_clip is not None:
        old = mb["values"]
        clipped = old + (predicted - old).clamp(-c.value_clip, c.value_clip)
        loss = torch.max(loss, _huber(target - clipped, c.huber_delta))
    value_loss = loss.mean()
    critic_optim.zero_grad()
    (c.value_coef * value_loss).backward()
    torch.nn.utils.clip_grad_norm_(critic.parameters(), c.max_grad_norm)
    critic_optim.step()
    with torch.no_grad():
        log_ratio = new - mb["log_probs"]
        kl = float(((ratio - 1) - log_ratio).mean())
        clipped_share = float(((ratio - 1).abs() > c.clip).float().mean())
    return {"policy_loss": policy_loss.item(), "value_loss": value_loss.item(),
            "entropy": entropy.item(), "kl": kl, "clip_fraction": clipped_share}  # fmt: skip
