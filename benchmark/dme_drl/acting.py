"""DME-DRL as benchmark policies: robots whose directions come from actors (their best allowed
direction) or, as a control, from the robot's own generator."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from benchmark.dme_drl.controller import DMEController
from benchmark.dme_drl.features import DecisionInputs
from benchmark.dme_drl.model import Actor, decision_logits
from benchmark.policy import Action, Observation, PolicyFactory, RobotContext


def best_direction(actor: Actor, inputs: DecisionInputs) -> int:
    """The actor's highest-scoring allowed direction (no sampling at test time)."""
    with torch.no_grad():
        return int(decision_logits(actor, inputs).argmax(-1).item())


class DMERobot:
    """One robot's policy: the DME-DRL controller with a way of choosing directions."""

    def __init__(
        self, shape: tuple[int, int], choose: Callable[[DecisionInputs], int], distance_inputs: bool
    ) -> None:
        self.controller = DMEController(shape, choose, distance_inputs)

    def act(self, obs: Observation) -> Action:
        return self.controller.act(obs)


def actor_factory(actors: list[Actor], distance_inputs: bool) -> PolicyFactory:
    """Robot ``i`` follows ``actors[i]``."""

    def make(ctx: RobotContext) -> DMERobot:
        actor = actors[ctx.robot]
        return DMERobot(ctx.shape, lambda inputs: best_direction(actor, inputs), distance_inputs)

    return make


def random_direction_factory(distance_inputs: bool) -> PolicyFactory:
    """Each decision a uniform choice among the allowed directions, from the robot's generator."""

    def make(ctx: RobotContext) -> DMERobot:
        rng = ctx.rng
        return DMERobot(
            ctx.shape, lambda inputs: int(rng.choice(np.flatnonzero(inputs.mask))), distance_inputs
        )

    return make
