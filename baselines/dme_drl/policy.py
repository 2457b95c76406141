"""DME-DRL (He et al. 2020) as trained here: each robot's actor picks a direction, the robot
heads for the nearest frontier of its own map in that direction, and holds it (see
``benchmark.dme_drl.controller``). At test time the actor's best allowed direction is taken.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import torch

from benchmark.dme_drl.acting import actor_factory
from benchmark.dme_drl.model import Actor
from benchmark.dme_drl.weights import load_weights
from benchmark.policy import Policy, RobotContext

WEIGHTS = Path(__file__).with_name("weights.pt")


@cache
def _actors() -> tuple[dict, list[Actor]]:
    torch.set_num_threads(1)  # one small decision at a time: more threads only add overhead
    return load_weights(WEIGHTS)


def make_policy(ctx: RobotContext) -> Policy:
    meta, actors = _actors()
    if tuple(meta["shape"]) != ctx.shape or meta["n_robots"] != ctx.n_robots:
        raise ValueError(
            f"{WEIGHTS.name} was trained for {meta['n_robots']} robots on "
            f"{meta['shape'][0]}x{meta['shape'][1]} maps, not {ctx.n_robots} on "
            f"{ctx.shape[0]}x{ctx.shape[1]}: the network's input size is the map's"
        )
    return actor_factory(actors, bool(meta["distance_inputs"]))(ctx)
