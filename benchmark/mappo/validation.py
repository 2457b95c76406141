"""MAPPO's checkpoint candidates played on the validation split: every validation map, condition
and start corner with its frozen replicate-0 schedule (the episodes DME-DRL's selection plays),
each robot choosing its directions as the shipped policy does (``test_policy``: drawn from the
actor's distribution with the robot's own generator, seeded as a benchmark run seeds it, or
the most likely one).

They are played side by side in the batched environment, one slot per episode, which plays a
frozen episode exactly as a benchmark run does (``tests/test_mappo_policy.py`` plays the same
actor both ways and compares the trajectories); each slot's first episode is scored with the
benchmark's metrics and what the slot plays after it is ignored.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from benchmark.dataset import load_dataset
from benchmark.envs.draws import key_options
from benchmark.learning.selection import selection_keys
from benchmark.mappo.config import MappoConfig
from benchmark.mappo.model import Actor, draw, masked_logits, open_probabilities
from benchmark.mappo.rollout import env_inputs, make_env
from benchmark.sim.metrics import episode_metrics
from benchmark.sim.schedule import EpisodeKey

SPLIT = "validation"


@dataclass(frozen=True)
class Validation:
    episodes: int
    steps: float
    """Mean steps, an episode not completed counting T_max (the selection rule's score)."""
    distance: float
    completed: float
    """Share of the episodes explored to the end."""
    each: tuple[tuple[float, float, bool], ...] = ()
    """Every episode's (steps as scored, distance, completed), in the order of the keys."""


def _directions(logits: torch.Tensor, masks: torch.Tensor, rngs: list[np.random.Generator] | None,
                live: np.ndarray) -> np.ndarray:  # fmt: skip
    """Each robot's direction from the actor's logits [B, 8]: the most likely open one, or with
    ``rngs`` one drawn from the distribution over the open ones by the robot's own generator,
    exactly as :func:`benchmark.mappo.acting.sampling_factory`'s robots draw (no draw where no
    sector is open, nor for a slot whose first episode is over: ``live`` False)."""
    masked = masked_logits(logits, masks)
    chosen = torch.argmax(masked, dim=-1).numpy()
    if rngs is None:
        return chosen
    probs = open_probabilities(logits, masks)
    for row in np.flatnonzero(live & masks.any(dim=-1).numpy()):
        chosen[row] = draw(probs[row], rngs[row])
    return chosen


# Why this is long: the slots' episodes, their generators and their scores move in one loop.
def validate(actor: Actor, config: MappoConfig, keys: list[EpisodeKey] | None = None) -> Validation:
    """The actor's play of ``keys`` (default: every validation episode,
    :func:`benchmark.learning.selection.selection_keys`) as the shipped policy plays
    (``config.test_policy``)."""
    ds = load_dataset(config.dataset)
    keys = keys or selection_keys(ds)
    env = make_env(config, SPLIT, num_envs=len(keys), dataset=ds)
    rules, n = env.rules, env.n_robots
    rngs = None
    if config.test_policy == "sample":  # every robot's generator as a benchmark run seeds it
        rngs = [np.random.Generator(np.random.PCG64(key.policy_seed(ds.seed, robot)))
                for key in keys for robot in range(n)]  # fmt: skip
    observations, _ = env.reset(seed=0, options=[key_options(ds, key) for key in keys])
    state = torch.zeros(len(keys) * n, config.hidden)
    starts = torch.ones(len(keys) * n, dtype=torch.bool)
    scores: list[tuple[float, float, bool] | None] = [None] * len(keys)
    while any(s is None for s in scores):
        x = torch.from_numpy(env_inputs(env, observations)).reshape(len(keys) * n, -1)
        masks = torch.from_numpy(observations["action_mask"]).reshape(len(keys) * n, -1).bool()
        with torch.no_grad():
            logits, state = actor(x[None], state, starts[None])
        live = np.repeat([s is None for s in scores], n)
        actions = _directions(logits[0], masks, rngs, live)
        observations, *_ = env.step(actions.reshape(len(keys), n))
        starts = torch.zeros_like(starts)
        if env.final is not None:
            for slot, trajectory in zip(env.final.slots, env.final.trajectories, strict=True):
                starts[int(slot) * n : (int(slot) + 1) * n] = True
                if scores[int(slot)] is None:
                    m = episode_metrics(trajectory, rules)
                    scores[int(slot)] = (float(m.steps if m.completed else rules.t_max),
                                         m.distance, m.completed)  # fmt: skip
    each = tuple(s for s in scores if s is not None)
    steps, distance, completed = (np.array(v, dtype=float) for v in zip(*each, strict=True))
    return Validation(len(keys), float(steps.mean()), float(distance.mean()),
                      float(completed.mean()), each)  # fmt: skip
