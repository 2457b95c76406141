"""`mre-bench train-policy`: per checkpoint, the entropy and exploring share of a run's actors and
their agreement with the selected checkpoint, over a seeded sample of the last replay buffer."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from benchmark.cli.app import app
from benchmark.dme_drl import selection
from benchmark.dme_drl.config import TrainingConfig
from benchmark.dme_drl.controller import n_extras
from benchmark.dme_drl.features import HISTORY, SELF
from benchmark.dme_drl.model import Actor
from benchmark.dme_drl.policy_stats import REPLAY, PolicyStatsError, policy_stats
from benchmark.dme_drl.replay import ReplayBuffer
from benchmark.dme_drl.sectors import N_DIRECTIONS
from benchmark.dme_drl.selection import Checkpoint
from benchmark.dme_drl.weights import save_weights

ROBOTS, SHAPE, SIZE, FAVOURED = 2, (20, 20), 40, 3
CONFIG = TrainingConfig(dataset="usar-v2", lstm_hidden=4)


def _actors(bias: torch.Tensor) -> list[Actor]:
    """Actors whose logits are ``bias`` whatever they see."""
    actors = []
    for _ in range(ROBOTS):
        actor = Actor(n_extras(ROBOTS, True), CONFIG.lstm_hidden)
        with torch.no_grad():
            actor.head.weight.zero_()
            actor.head.bias.copy_(bias)
        actors.append(actor.eval())
    return actors


@pytest.fixture
def run(tmp_path: Path) -> tuple[Path, ReplayBuffer]:
    """A run folder: a full replay buffer, a uniform actor at episode 1, one favouring direction
    FAVOURED at episode 2, selected by its validation steps."""
    rng = np.random.default_rng(5)
    buffer = ReplayBuffer(SIZE, ROBOTS, SHAPE, n_extras(ROBOTS, True))
    for _ in range(SIZE):
        mask = rng.random((ROBOTS, N_DIRECTIONS)) < 0.5
        mask[:, 0] |= ~mask.any(-1)  # every decision has a direction
        frames = rng.choice([-1, 0, 1, SELF], (ROBOTS, HISTORY, *SHAPE)).astype(np.int8)
        buffer.add(frames=frames, extras=rng.random((ROBOTS, buffer.extras.shape[-1])),
                   mask=mask, action=mask.argmax(-1), decided=rng.random(ROBOTS) < 0.7,
                   reward=np.zeros(ROBOTS), next_frames=frames, next_extras=np.zeros(1),
                   next_mask=mask, next_decided=np.zeros(ROBOTS, bool), done=False)  # fmt: skip
    out = tmp_path / "run"
    (out / REPLAY).parent.mkdir(parents=True)
    buffer.save(out / REPLAY)
    (out / selection.SNAPSHOTS).mkdir()
    favour = torch.zeros(N_DIRECTIONS)
    favour[FAVOURED] = 6.0
    for episode, bias in ((1, torch.zeros(N_DIRECTIONS)), (2, favour)):
        save_weights(selection.snapshot_path(out, episode), _actors(bias), CONFIG, SHAPE, ROBOTS)
    for c in (Checkpoint(1, 4, 90.0, 0.0, 1.0), Checkpoint(2, 4, 80.0, 0.0, 1.0)):
        selection.append(out / selection.SELECTION_NAME, c)
    return out, buffer


def test_the_figures_are_those_of_the_actors_distributions(
    run: tuple[Path, ReplayBuffer],
) -> None:
    out, buffer = run
    rows = policy_stats(out, samples=SIZE, seed=0)  # every transition
    assert [r.episode for r in rows] == [1, 2]
    masks = np.concatenate([buffer.mask[buffer.decided[:, i], i] for i in range(ROBOTS)])
    allowed = masks.sum(-1)
    uniform, favouring = rows
    # Uniform over the allowed directions: entropy ln k, top 1/k.
    assert uniform.entropy == pytest.approx(np.log(allowed).mean(), abs=1e-5)
    assert uniform.top == pytest.approx((1.0 / allowed).mean(), abs=1e-6)
    # Its best direction is the first allowed (a tie), the selected one's FAVOURED where allowed.
    chosen = np.where(masks[:, FAVOURED], FAVOURED, masks.argmax(-1))
    assert uniform.agree == pytest.approx((masks.argmax(-1) == chosen).mean())
    assert favouring.agree == 1.0
    assert favouring.entropy < uniform.entropy and favouring.top > uniform.top


def test_the_sample_is_seeded_and_measured_against_the_asked_checkpoint(
    run: tuple[Path, ReplayBuffer],
) -> None:
    out, _ = run
    assert policy_stats(out, samples=10, seed=3) == policy_stats(out, samples=10, seed=3)
    draws = {policy_stats(out, samples=10, seed=s)[0].entropy for s in range(5)}
    assert len(draws) > 1  # 10 of 40 transitions: the draw matters
    against_first = policy_stats(out, samples=SIZE, seed=0, reference=1)
    assert against_first[0].agree == 1.0 and against_first[1].agree < 1.0
    with pytest.raises(PolicyStatsError, match="no snapshot of episode 7"):
        policy_stats(out, samples=SIZE, seed=0, reference=7)


def test_a_folder_without_a_buffer_or_snapshots_or_with_a_torn_buffer_is_named(
    run: tuple[Path, ReplayBuffer], tmp_path: Path,
) -> None:  # fmt: skip
    out, _ = run
    with pytest.raises(PolicyStatsError, match=r"empty: no snapshots/episode-\*\.pt"):
        (tmp_path / "empty").mkdir()
        policy_stats(tmp_path / "empty", samples=5, seed=0)
    data = (out / REPLAY).read_bytes()
    (out / REPLAY).write_bytes(data[: len(data) // 2])
    with pytest.raises(PolicyStatsError, match=r"replay\.npz: not a replay buffer"):
        policy_stats(out, samples=5, seed=0)
    (out / REPLAY).unlink()
    with pytest.raises(PolicyStatsError, match=r"no checkpoint/replay\.npz"):
        policy_stats(out, samples=5, seed=0)


def test_the_command_prints_each_run_and_draws_them(
    run: tuple[Path, ReplayBuffer], tmp_path: Path,
) -> None:  # fmt: skip
    out, _ = run
    figure = tmp_path / "policy.svg"
    runner = CliRunner()
    result = runner.invoke(app, ["train-policy", str(out), "--label", "seed 0", "--samples",
                                 str(SIZE), "--figure", str(figure)])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "seed 0: actors per checkpoint" in result.output
    row = next(line for line in result.output.splitlines() if line.strip("│ ").startswith("2 "))
    assert row.split("│")[-2].strip() == "1.000"  # the selected checkpoint agrees with itself
    assert figure.read_text().startswith("<?xml")
    result = runner.invoke(app, ["train-policy", str(out), "--label", "a", "--label", "b"])
    assert result.exit_code == 2 and "--label given 2 times for 1 runs" in result.output
    result = runner.invoke(app, ["train-policy", str(tmp_path)])
    assert result.exit_code == 2 and "no snapshots/episode-*.pt" in result.output
