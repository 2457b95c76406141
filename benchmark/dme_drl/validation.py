"""Checkpoint selection's validation episodes, played many at once on the batched environment.

A checkpoint is measured on the dataset's frozen validation episodes exactly as a benchmark run
plays them (``benchmark.learning.selection.play``: one episode after another through the
simulator, each robot a :class:`~benchmark.dme_drl.acting.DMERobot`): the same episodes (each
key's map, condition, start and frozen failure schedule), the same decision rule
(:mod:`benchmark.dme_drl.team`, the controller's, as arrays), goals routed as a policy's, and
the same decisions: each robot's best allowed direction from its actor by the frame-cached
fast path, and where the two best are within :data:`~benchmark.dme_drl.inference.MARGIN` of
each other the batch-of-one forward pass's (the benchmark's robots decide so:
:class:`~benchmark.dme_drl.inference.CachedChooser`). Here each robot's decisions of a step,
over all episodes, are one batch (:class:`~benchmark.dme_drl.inference.SlotsChooser`), and the
simulator steps every episode in one compiled call.
``tests/test_dme_validation.py`` checks the trajectories are the benchmark run's, byte for byte.
"""

from __future__ import annotations

import numpy as np

from benchmark.dataset import Dataset
from benchmark.dme_drl.goal_env import Assignment, GoalEnv
from benchmark.dme_drl.inference import SlotsChooser
from benchmark.dme_drl.model import Actor
from benchmark.dme_drl.team import TeamController
from benchmark.envs.draws import key_options
from benchmark.learning.selection import Checkpoint
from benchmark.sim.metrics import episode_metrics
from benchmark.sim.schedule import EpisodeKey
from benchmark.sim.trajectory import Trajectory

ENVS = 160
"""Validation episodes played at once (usar-v2 has 160, floorplan-v2 200)."""


def evaluate(actors: list[Actor], distance_inputs: bool, ds: Dataset,
             keys: list[EpisodeKey], episode: int, envs: int = ENVS) -> Checkpoint:  # fmt: skip
    """Checkpoint ``episode``'s row: ``keys`` played with the actors' best allowed directions,
    the figures of ``benchmark.learning.selection.play`` (the same episodes, the same means)."""
    steps, distance, completed = [], [], []
    for trajectory in play(actors, distance_inputs, ds, keys, envs):
        m = episode_metrics(trajectory, ds.rules)
        steps.append(m.steps if m.completed else ds.rules.t_max)
        distance.append(m.distance)
        completed.append(m.completed)
    return Checkpoint(episode, len(keys), float(np.mean(steps)), float(np.mean(distance)),
                      float(np.mean(completed)))  # fmt: skip


def play(actors: list[Actor], distance_inputs: bool, ds: Dataset, keys: list[EpisodeKey],
         envs: int = ENVS) -> list[Trajectory]:  # fmt: skip
    """Each of ``keys``' episodes (all of one split) played to its end, in ``keys``' order,
    ``envs`` at a time: a slot that ends takes the next key."""
    if not keys:
        return []
    queue = iter(range(len(keys)))
    playing: dict[int, int] = {}

    def assign(slot: int) -> Assignment:
        index = next(queue, None)
        if index is None:
            playing.pop(slot, None)
            return None
        playing[slot] = index
        return 0, key_options(ds, keys[index])

    env = GoalEnv(min(envs, len(keys)), ds, keys[0].split, None, assign)
    team = TeamController(env.num_envs, env.n_robots, env.shape, distance_inputs)
    choosers = [SlotsChooser(actor, env.num_envs, env.shape) for actor in actors]
    out: list[Trajectory | None] = [None] * len(keys)
    obs, _ = env.reset()
    while env.active.any():
        active = env.active.copy()
        index = dict(playing)
        best = env.slots.best
        decided = team.decide(obs, env.slots.partners(), best, active)
        if decided.any():
            team.commit(decided, _best_directions(choosers, team, decided), best)
        obs, *_ = env.step_goals(team.goals(active))
        for j, slot in enumerate([] if env.final is None else env.final.slots.tolist()):
            if active[slot]:
                out[index[slot]] = env.final.trajectories[j]  # type: ignore[union-attr]
            team.reset(slot)
            for chooser in choosers:
                chooser.reset(slot)
    assert all(t is not None for t in out)
    return out  # type: ignore[return-value]


def _best_directions(choosers: list[SlotsChooser], team: TeamController,
                     decided: np.ndarray) -> np.ndarray:  # fmt: skip
    """int64[K, N]: each decider's best allowed direction, robot by robot in one batch."""
    directions = np.full(decided.shape, -1, dtype=np.int64)
    for r, chooser in enumerate(choosers):
        ks = np.flatnonzero(decided[:, r])
        if len(ks):
            directions[ks, r] = chooser(ks, team.frames[ks, r], team.extras[ks, r],
                                        team.mask[ks, r])  # fmt: skip
    return directions
