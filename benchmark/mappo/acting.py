"""MAPPO as benchmark policies: each robot, every step, picks a direction (drawn from its
actor's distribution over the allowed ones, as in training; or the most likely one; or, as a
control, a uniform choice among the allowed ones) and heads for that sector's frontier target,
exactly as the environment's ``directions`` actions route it; and a submission's shipped weights
chosen per dataset.

The shipped policy samples: a memoryless actor that always takes its most likely direction can
walk back and forth between two cells whose best sectors point at each other for the rest of
the episode, which the trained distribution's spread avoids (``baselines/mappo/README.md``
gives both). Every draw comes from the robot's own generator, so an episode replays exactly."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from benchmark.api.policy import Action, Observation, Policy, PolicyFactory, RobotContext
from benchmark.dme_drl.acting import track_weights
from benchmark.harness.submission import read_manifest
from benchmark.mappo.inputs import DecisionInput, decision_input
from benchmark.mappo.model import Actor, best_direction, sample_direction
from benchmark.mappo.weights import load_weights

Chooser = Callable[[DecisionInput], int]


class MappoRobot:
    """One robot: a fresh decision every step, as in training (no target is held)."""

    def __init__(self, choose: Chooser) -> None:
        self.choose = choose

    def act(self, obs: Observation) -> Action:
        inputs = decision_input(obs)
        if not inputs.mask.any():
            return Action.stay()  # no reachable frontier: every direction stays (the env's rule)
        target = inputs.targets[self.choose(inputs)]
        assert target is not None
        return Action.to(target)


def actor_factory(actor: Actor) -> PolicyFactory:
    """Every robot draws its direction from the shared actor's distribution, with its own
    generator (the shipped policy)."""
    torch.set_num_threads(1)  # one small decision at a time: more threads only add overhead

    def make(ctx: RobotContext) -> MappoRobot:
        rng = ctx.rng
        return MappoRobot(lambda i: sample_direction(actor, i.observation, i.mask, rng))

    return make


def greedy_factory(actor: Actor) -> PolicyFactory:
    """Every robot takes the shared actor's most likely allowed direction."""
    torch.set_num_threads(1)

    def make(ctx: RobotContext) -> MappoRobot:
        return MappoRobot(lambda i: best_direction(actor, i.observation, i.mask))

    return make


def random_direction_factory() -> PolicyFactory:
    """Each step a uniform choice among the allowed directions, from the robot's generator."""

    def make(ctx: RobotContext) -> MappoRobot:
        rng = ctx.rng
        return MappoRobot(lambda i: int(rng.choice(np.flatnonzero(i.mask))))

    return make


def shipped_factory(folder: Path) -> PolicyFactory:
    """Robots of a submission that ships weights per track (``trained_on`` names them): each
    weights file is loaded once by this factory."""
    trained_on = read_manifest(folder).trained_on
    table = trained_on if isinstance(trained_on, dict) else {}
    loaded: dict[Path, tuple[dict, PolicyFactory]] = {}

    def make(ctx: RobotContext) -> Policy:
        weights = track_weights(folder, table, ctx.dataset)
        if weights not in loaded:
            meta, actor = load_weights(weights)
            loaded[weights] = meta, actor_factory(actor)
        meta, factory = loaded[weights]
        if meta["n_robots"] != ctx.n_robots or tuple(meta["shape"]) != tuple(ctx.shape):
            raise ValueError(
                f"{weights}: trained for {meta['n_robots']} robots on {meta['shape']} maps, "
                f"not {ctx.n_robots} on {list(ctx.shape)}"
            )
        return factory(ctx)

    return make
