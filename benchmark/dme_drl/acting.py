"""DME-DRL as benchmark policies: robots whose directions come from actors (their best allowed
direction) or, as a control, from the robot's own generator; and a submission's shipped weights
chosen per dataset (found where ``benchmark.learning.tracks`` says every method keeps them)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from benchmark.api.policy import Action, Observation, Policy, PolicyFactory, RobotContext
from benchmark.dme_drl.controller import DMEController
from benchmark.dme_drl.features import DecisionInputs
from benchmark.dme_drl.inference import CachedChooser, NumpyActor
from benchmark.dme_drl.model import Actor
from benchmark.dme_drl.weights import load_weights
from benchmark.harness.submission import MANIFEST_NAME, read_manifest
from benchmark.learning.tracks import check_run_weights, track_weights


class DMERobot:
    """One robot's policy: the DME-DRL controller with a way of choosing directions."""

    def __init__(
        self, shape: tuple[int, int], choose: Callable[[DecisionInputs], int], distance_inputs: bool
    ) -> None:
        self.controller = DMEController(shape, choose, distance_inputs)

    def act(self, obs: Observation) -> Action:
        return self.controller.act(obs)


def actor_factory(actors: list[Actor], distance_inputs: bool) -> PolicyFactory:
    """Robot ``i`` follows ``actors[i]``: its best allowed direction (no sampling at test time),
    computed frame by frame (``benchmark.dme_drl.inference``), each robot with its own cache."""
    fast = [NumpyActor.from_actor(a) for a in actors]

    def make(ctx: RobotContext) -> DMERobot:
        chooser = CachedChooser(actors[ctx.robot], fast[ctx.robot])
        return DMERobot(ctx.shape, chooser, distance_inputs)

    return make


def random_direction_factory(distance_inputs: bool) -> PolicyFactory:
    """Each decision a uniform choice among the allowed directions, from the robot's generator."""

    def make(ctx: RobotContext) -> DMERobot:
        rng = ctx.rng
        return DMERobot(
            ctx.shape, lambda inputs: int(rng.choice(np.flatnonzero(inputs.mask))), distance_inputs
        )

    return make


def shipped_factory(folder: Path) -> PolicyFactory:
    """Robots of a submission that ships weights per track: each episode's robots follow the
    actors trained for its dataset (``RobotContext.dataset``), of the training run it names
    (``RobotContext.training_run``; None: the track's default weights). The manifest is read
    once, and each weights file loaded once, by this factory: a reloaded submission builds a new
    one."""
    manifest = read_manifest(folder)
    check_run_weights(folder, manifest)
    trained_on = manifest.trained_on
    table = trained_on if isinstance(trained_on, dict) else {}
    loaded: dict[Path, tuple[dict, PolicyFactory]] = {}

    def make(ctx: RobotContext) -> Policy:
        if ctx.training_run is not None and ctx.dataset is not None:
            manifest.check_training_run(ctx.dataset, ctx.training_run, folder / MANIFEST_NAME)
        weights = track_weights(folder, table, ctx.dataset, ctx.training_run)
        if weights not in loaded:
            torch.set_num_threads(1)  # one small decision at a time: more threads only add overhead
            meta, actors = load_weights(weights)
            loaded[weights] = meta, actor_factory(actors, bool(meta["distance_inputs"]))
        meta, factory = loaded[weights]
        if meta["n_robots"] != ctx.n_robots:
            raise ValueError(
                f"{weights}: trained for teams of {meta['n_robots']} robots, not {ctx.n_robots}"
            )
        return factory(ctx)

    return make
