"""DME-DRL's frame-cached inference (``benchmark.dme_drl.inference``) against the straightforward
batch-of-one PyTorch forward pass: the same logits to float32 rounding, the same decisions."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch

from benchmark.api.policy import RobotContext
from benchmark.dataset import load_dataset
from benchmark.dme_drl.acting import DMERobot, track_weights
from benchmark.dme_drl.controller import n_extras
from benchmark.dme_drl.features import HISTORY, DecisionInputs
from benchmark.dme_drl.inference import CachedChooser, NumpyActor, reference_direction
from benchmark.dme_drl.model import Actor, decision_logits, initialise
from benchmark.dme_drl.weights import load_weights
from benchmark.harness.submission import read_manifest
from benchmark.sim.episode import run_episode

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def one_thread() -> Iterator[None]:
    """One PyTorch thread, as the shipped policy sets: a batch of one on more threads spends its
    time waiting for them, most of all on a busy machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _reference_logits(actor: Actor, inputs: DecisionInputs) -> np.ndarray:
    with torch.no_grad():
        return decision_logits(actor, inputs)[0].numpy()


def _close(fast: np.ndarray, reference: np.ndarray, mask: np.ndarray) -> None:
    scale = max(1.0, float(np.abs(reference[mask]).max()))
    np.testing.assert_allclose(fast[mask], reference[mask], rtol=0, atol=1e-5 * scale)


# floorplan-v1 (40x40, pooled) takes seconds: with the slow tests; usar-v1 (20x20) always runs.
@pytest.mark.parametrize(
    "dataset", ["usar-v1", pytest.param("floorplan-v1", marks=pytest.mark.slow)]
)
def test_cached_decisions_and_logits_are_the_forward_pass_s_on_real_observations(
    dataset: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each shipped actor plays test episodes by the reference forward pass; at every decision
    the cached chooser (its own cache, fed the same inputs in turn) gives the same logits to
    float32 rounding and the same direction, and computes only the frame that is new."""
    folder = ROOT / "baselines" / "dme_drl"
    table = read_manifest(folder).trained_on
    assert isinstance(table, dict)
    meta, actors = load_weights(track_weights(folder, table, dataset))
    fast = [NumpyActor.from_actor(a) for a in actors]
    ds = load_dataset(dataset)
    seen = {"decisions": 0, "frames computed": 0}
    frame_gates = NumpyActor.frame_gates

    def counted(self: NumpyActor, frame: np.ndarray) -> np.ndarray:
        seen["frames computed"] += 1
        return frame_gates(self, frame)

    monkeypatch.setattr(NumpyActor, "frame_gates", counted)

    def factory(ctx: RobotContext) -> DMERobot:
        actor, chooser = actors[ctx.robot], CachedChooser(actors[ctx.robot], fast[ctx.robot])

        def choose(inputs: DecisionInputs) -> int:
            _close(chooser.logits(inputs), _reference_logits(actor, inputs), inputs.mask)
            direction = reference_direction(actor, inputs)
            assert chooser(inputs) == direction
            seen["decisions"] += 1
            return direction

        return DMERobot(ctx.shape, choose, bool(meta["distance_inputs"]))

    keys = ds.episode_keys("test")[3::97][:2]
    for key in keys:
        assert run_episode(factory, ds.episode(key)).error is None
    assert seen["decisions"] > 100
    # Per robot and episode: the blank frame once, then each decision's new frame once.
    assert seen["frames computed"] <= seen["decisions"] + len(keys) * len(actors)


def _random_inputs(rng: np.random.Generator, shape: tuple[int, int], extras: int) -> DecisionInputs:
    frames = rng.integers(-1, 3, size=(HISTORY, *shape)).astype(np.int8)
    frames[:2] = -1  # blank frames, as before a robot's sixth decision
    mask = rng.random(8) < 0.7
    mask[rng.integers(8)] = True
    return DecisionInputs(frames, rng.uniform(-1, 1, extras).astype(np.float32), mask)


@pytest.mark.parametrize("shape", [(20, 20), (40, 40), (23, 57), (200, 200)])
def test_every_map_shape_gives_the_forward_pass_s_logits(shape: tuple[int, int]) -> None:
    """Conv patches and adaptive pooling for square, odd and large maps (pooling bins that
    overlap or average many cells), on a freshly initialised actor."""
    generator = torch.Generator()
    generator.manual_seed(3)
    actor = Actor(n_extras(3, True), 32)
    initialise(actor, generator)
    chooser = CachedChooser(actor.eval(), NumpyActor.from_actor(actor))
    rng = np.random.default_rng(1)
    for _ in range(3):
        inputs = _random_inputs(rng, shape, n_extras(3, True))
        _close(chooser.logits(inputs), _reference_logits(actor, inputs), inputs.mask)


def test_a_near_tie_is_decided_by_the_forward_pass() -> None:
    """Two directions with the same head row tie: the chooser hands the decision to the reference
    forward pass."""
    generator = torch.Generator()
    generator.manual_seed(4)
    actor = Actor(n_extras(3, True), 16)
    initialise(actor, generator)
    with torch.no_grad():
        actor.head.weight[5] = actor.head.weight[2]
        actor.head.bias[5] = actor.head.bias[2] = 10.0  # above every other direction
    chooser = CachedChooser(actor.eval(), NumpyActor.from_actor(actor))
    inputs = _random_inputs(np.random.default_rng(2), (20, 20), n_extras(3, True))
    inputs.mask[[2, 5]] = True
    assert chooser(inputs) == reference_direction(actor, inputs) and chooser.referred == 1
    inputs.mask[2] = False  # no tie left: the fast path decides alone
    assert chooser(inputs) == 5 and chooser.referred == 1
