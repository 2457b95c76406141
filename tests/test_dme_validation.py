"""Checkpoint selection's validation episodes played many at once (``benchmark.dme_drl.validation``)
against the benchmark's own loop (``benchmark.learning.selection.play``: one episode after
another through the simulator, the shipped policy's robots): the same trajectories byte for byte,
so the same selection row."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch

from benchmark.dataset import load_dataset
from benchmark.dme_drl import validation
from benchmark.dme_drl.acting import actor_factory
from benchmark.dme_drl.features import DecisionInputs
from benchmark.dme_drl.goal_env import GoalEnv
from benchmark.dme_drl.inference import SlotsChooser
from benchmark.dme_drl.model import decision_logits
from benchmark.dme_drl.team import TeamController
from benchmark.dme_drl.weights import load_weights
from benchmark.learning import selection
from benchmark.sim.episode import run_episode

WEIGHTS = Path(__file__).resolve().parents[1] / "baselines" / "dme_drl" / "usar-v2" / "weights.pt"


@pytest.fixture(autouse=True)
def one_thread() -> Iterator[None]:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_validation_plays_the_benchmark_s_episodes_and_gives_its_row() -> None:
    """Eight validation episodes (maps, conditions and starts spread over the split) on three
    slots, so slots take new episodes as theirs end."""
    ds = load_dataset("usar-v2")
    keys = selection.selection_keys(ds)[::20]
    meta, actors = load_weights(WEIGHTS)
    fast = validation.play(actors, meta["distance_inputs"], ds, keys, envs=3)
    factory = actor_factory(actors, meta["distance_inputs"])
    slow = [run_episode(factory, ds.episode(k)).trajectory for k in keys]
    assert [t.digest() for t in fast] == [t.digest() for t in slow]
    row = validation.evaluate(actors, meta["distance_inputs"], ds, keys, 50, envs=3)
    assert row == selection.play(factory, ds, keys, 50)


def test_the_slots_chooser_s_logits_are_the_forward_pass_s() -> None:
    """Each slot's cached frames give the logits of the batch-of-one forward pass on the whole
    input, to float32 rounding, decision after decision, slots deciding at different steps."""
    ds = load_dataset("usar-v2")
    _, actors = load_weights(WEIGHTS)
    seeds = [3, 4]
    env = GoalEnv(2, ds, "train", None, lambda slot: (seeds.pop(0), None) if seeds else None)
    team = TeamController(2, env.n_robots, env.shape, True)
    chooser = SlotsChooser(actors[0], 2, env.shape)
    obs, _ = env.reset()
    checked = 0
    for _ in range(40):
        best = env.slots.best
        decided = team.decide(obs, env.slots.partners(), best, env.active.copy())
        ks = np.flatnonzero(decided[:, 0])
        directions = np.zeros(decided.shape, dtype=np.int64)
        for k, r in zip(*np.nonzero(decided), strict=True):
            directions[k, r] = np.flatnonzero(team.mask[k, r])[0]
        if len(ks):
            frames, extras = team.frames[ks, 0], team.extras[ks, 0]
            fast = chooser.logits(ks, frames, extras)
            for b, k in enumerate(ks):
                inputs = DecisionInputs(frames[b], extras[b], team.mask[k, 0])
                with torch.no_grad():
                    reference = decision_logits(actors[0], inputs)[0].numpy()
                allowed = inputs.mask
                scale = max(1.0, float(np.abs(reference[allowed]).max()))
                np.testing.assert_allclose(fast[b][allowed], reference[allowed], rtol=0,
                                           atol=1e-5 * scale)  # fmt: skip
                checked += 1
        team.commit(decided, directions, best)
        obs, *_ = env.step_goals(team.goals(env.active.copy()))
        assert env.final is None  # no episode ends this early: no slot to reset
    assert checked >= 10
