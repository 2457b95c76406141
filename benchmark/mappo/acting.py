"""MAPPO as benchmark policies: each robot, every step, reads its input (the egocentric image
and its sector numbers, :mod:`benchmark.mappo.features`), advances the shared actor (its
recurrent state too, if it has one) and picks a direction: the most likely open one (the
shipped policy, as the validation that chose the weights plays), or, for comparisons, one drawn
from the actor's distribution or uniformly among the open ones with the robot's own generator;
then it heads for that sector's frontier target, exactly as the environment's ``directions``
actions route it. The robot remembers the sector it took, which the next input holds."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from benchmark.api.policy import Action, Observation, Policy, PolicyFactory, RobotContext
from benchmark.harness.submission import read_manifest
from benchmark.learning.tracks import track_weights
from benchmark.mappo.features import NO_DIRECTION, decision_input, radius_of
from benchmark.mappo.model import Actor, draw, masked_logits, open_probabilities
from benchmark.mappo.weights import load_weights

Chooser = Callable[[torch.Tensor, np.ndarray], int]
"""A direction from the actor's logits [8] and the robot's mask (at least one sector open)."""


class MappoRobot:
    """One robot: a fresh decision every step, as in training (no target is held)."""

    def __init__(self, actor: Actor, choose: Chooser) -> None:
        self.actor, self.choose = actor, choose
        self.radius = radius_of(actor.inputs)
        self.last = NO_DIRECTION
        self.state = torch.zeros(1, actor.trunk.hidden)
        self.first = True

    def act(self, obs: Observation) -> Action:
        inputs = decision_input(obs, self.last, self.radius)
        with torch.no_grad():
            x = torch.from_numpy(inputs.values)[None, None]
            logits, self.state = self.actor(x, self.state, torch.tensor([[self.first]]))
        self.first = False
        if not inputs.mask.any():
            self.last = NO_DIRECTION  # no reachable frontier: every direction stays (the env's)
            return Action.stay()
        self.last = self.choose(logits[0, 0], inputs.mask)
        target = inputs.targets[self.last]
        assert target is not None
        return Action.to(target)


def _greedy(logits: torch.Tensor, mask: np.ndarray) -> int:
    return int(torch.argmax(masked_logits(logits, torch.from_numpy(mask))))


def greedy_factory(actor: Actor) -> PolicyFactory:
    """Every robot takes the shared actor's most likely open direction (the shipped policy)."""
    torch.set_num_threads(1)  # one small decision at a time: more threads only add overhead
    return lambda ctx: MappoRobot(actor, _greedy)


def sampling_factory(actor: Actor) -> PolicyFactory:
    """Every robot draws its direction from the actor's distribution over the open sectors,
    with its own generator."""
    torch.set_num_threads(1)

    def make(ctx: RobotContext) -> MappoRobot:
        rng = ctx.rng

        def choose(logits: torch.Tensor, mask: np.ndarray) -> int:
            return draw(open_probabilities(logits, torch.from_numpy(mask)), rng)

        return MappoRobot(actor, choose)

    return make


def random_direction_factory(actor: Actor) -> PolicyFactory:
    """Each step a uniform choice among the open directions, from the robot's generator (the
    actor only carries its input's size)."""

    def make(ctx: RobotContext) -> MappoRobot:
        rng = ctx.rng
        return MappoRobot(actor, lambda _logits, mask: int(rng.choice(np.flatnonzero(mask))))

    return make


def shipped_factory(folder: Path) -> PolicyFactory:
    """Robots of a submission that ships weights per track (``trained_on`` names them): each
    weights file is loaded once by this factory."""
    trained_on = read_manifest(folder).trained_on
    table = trained_on if isinstance(trained_on, dict) else {}
    loaded: dict[Path, tuple[dict, PolicyFactory]] = {}

    def make(ctx: RobotContext) -> Policy:
        weights = track_weights(folder, table, ctx.dataset, ctx.training_run)
        if weights not in loaded:
            meta, actor = load_weights(weights)
            play = sampling_factory if meta.get("test_policy") == "sample" else greedy_factory
            loaded[weights] = meta, play(actor)
        meta, factory = loaded[weights]
        if meta["n_robots"] != ctx.n_robots:  # any map size: the input does not depend on it
            raise ValueError(
                f"{weights}: trained for {meta['n_robots']} robots, not {ctx.n_robots}"
            )
        return factory(ctx)

    return make
