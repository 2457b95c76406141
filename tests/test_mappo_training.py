"""MAPPO's training on the batched environment: the same seed gives the same weights, a run
killed between checkpoints resumes bit for bit, the recurrent and IPPO settings train, the run
stops once its validation curve has flattened and ships its best candidate, and GAE and the
value normaliser compute what they claim."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import torch

from benchmark.learning.checkpoints import MACHINE
from benchmark.mappo import validation
from benchmark.mappo.config import MappoConfig
from benchmark.mappo.ppo import gae
from benchmark.mappo.rollout import Rollout
from benchmark.mappo.train import (
    LAST_WEIGHTS,
    LOG_NAME,
    SELECTION_NAME,
    TrainingError,
    train,
)
from benchmark.mappo.validation import Validation
from benchmark.mappo.value_norm import ValueNorm
from benchmark.mappo.weights import WEIGHTS_NAME, load_weights

TINY = MappoConfig(iterations=4, num_envs=2, rollout_steps=20, epochs=2, minibatches=2,
                   hidden=16, layers=1, checkpoint_every=2, validate_every=2)  # fmt: skip


@pytest.fixture(autouse=True)
def few_validation_episodes(monkeypatch: pytest.MonkeyPatch) -> None:
    """Three validation episodes instead of 160, so a tiny run validates in a second."""
    every = validation.selection_keys
    monkeypatch.setattr(validation, "selection_keys", lambda ds: every(ds)[::53][:3])


def _rows(path: Path) -> list[dict[str, str]]:
    """The log's rows without the wall-clock column (the only one that may differ)."""
    with path.open() as f:
        return [{k: v for k, v in row.items() if k != "seconds"} for row in csv.DictReader(f)]


def _state(folder: Path) -> dict[str, torch.Tensor]:
    return load_weights(folder / LAST_WEIGHTS)[1].state_dict()


def _same(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_the_same_seed_gives_the_same_weights_and_another_seed_others(tmp_path: Path) -> None:
    for name, seed in (("a", 3), ("b", 3), ("c", 4)):
        train(TINY, tmp_path / name, seed=seed)
    assert _same(_state(tmp_path / "a"), _state(tmp_path / "b"))
    assert _rows(tmp_path / "a" / LOG_NAME) == _rows(tmp_path / "b" / LOG_NAME)
    assert not _same(_state(tmp_path / "a"), _state(tmp_path / "c"))
    rows = _rows(tmp_path / "a" / LOG_NAME)
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4]
    assert int(rows[-1]["frames"]) == 4 * 2 * 20
    assert [int(r["iteration"]) for r in _rows(tmp_path / "a" / SELECTION_NAME)] == [2, 4]


def test_a_run_killed_between_checkpoints_resumes_bit_for_bit(tmp_path: Path) -> None:
    train(TINY, tmp_path / "whole", seed=5)

    def kill_after_three(done: int, total: int, row: dict) -> None:
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(TINY, tmp_path / "cut", seed=5, progress=kill_after_three)
    assert len(_rows(tmp_path / "cut" / LOG_NAME)) == 3  # the checkpoint is iteration 2's
    train(TINY, tmp_path / "cut", seed=5, resume=True)
    assert _same(_state(tmp_path / "whole"), _state(tmp_path / "cut"))
    for name in (LOG_NAME, SELECTION_NAME):
        assert _rows(tmp_path / "whole" / name) == _rows(tmp_path / "cut" / name)
    shipped = [load_weights(tmp_path / f / WEIGHTS_NAME)[1].state_dict() for f in ("whole", "cut")]
    assert _same(*shipped)
    sessions = json.loads((tmp_path / "cut" / MACHINE).read_text())
    assert [s["from_episode"] for s in sessions] == [0, 2]  # where each session started
    assert sessions[0]["threads"] == TINY.threads and sessions[0]["torch"] == torch.__version__


def test_a_run_refuses_to_overwrite_and_a_resume_another_configuration(tmp_path: Path) -> None:
    train(TINY.model_copy(update={"iterations": 2}), tmp_path, seed=0)
    with pytest.raises(TrainingError, match="holds a training run: pass --resume"):
        train(TINY, tmp_path, seed=0)
    with pytest.raises(TrainingError, match="field 'seed' is 0, not 1"):
        train(TINY, tmp_path, seed=1, resume=True)
    with pytest.raises(TrainingError, match="field 'config' differs"):
        train(TINY.model_copy(update={"lr": 1e-3}), tmp_path, seed=0, resume=True)
    train(TINY, tmp_path, seed=0, resume=True)  # a longer run of the same configuration
    assert len(_rows(tmp_path / LOG_NAME)) == 4


@pytest.mark.parametrize("update", [{"recurrent": True, "chunk_length": 5},
                                    {"centralised_critic": False}])  # fmt: skip
def test_the_recurrent_and_ippo_settings_train(tmp_path: Path, update: dict) -> None:
    config = TINY.model_copy(update={**update, "iterations": 2})
    trainer = train(config, tmp_path, seed=2)
    meta, actor = load_weights(tmp_path / WEIGHTS_NAME)
    assert meta["recurrent"] is config.recurrent
    assert (actor.trunk.gru is not None) == config.recurrent
    assert trainer.critic.trunk.mlp[1].in_features == (2052 if not config.centralised_critic
                                                       else 2052 + 3 * 24)  # fmt: skip
    rows = _rows(tmp_path / LOG_NAME)
    assert all(float(r["entropy"]) > 0 for r in rows)


def test_a_recurrent_run_needs_whole_chunks(tmp_path: Path) -> None:
    with pytest.raises(TrainingError, match=r"rollout_steps \(20\) must be a multiple"):
        train(TINY.model_copy(update={"recurrent": True, "chunk_length": 7}), tmp_path, seed=0)


def test_a_flat_validation_curve_stops_the_run_and_the_best_candidate_ships(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    scores = iter([200.0, 150.0, 160.0, 155.0, 151.0, 140.0])
    monkeypatch.setattr("benchmark.mappo.train.validate",
                        lambda actor, config: Validation(3, next(scores), 0.0, 1.0))  # fmt: skip
    config = TINY.model_copy(update={"iterations": 40, "validate_every": 1, "patience": 3})
    trainer = train(config, tmp_path, seed=1)
    assert trainer.iteration == 5  # best at 2, then 3 validations without a better one
    assert trainer.best == (150.0, 2)
    shipped = (tmp_path / WEIGHTS_NAME).read_bytes()
    assert shipped == trainer.snapshot(2).read_bytes() != trainer.snapshot(5).read_bytes()


def _rollout(rewards: list[float], dones: list[bool]) -> Rollout:
    t = len(rewards)
    r = torch.tensor(rewards).reshape(t, 1, 1)
    empty = torch.zeros(t, 1, 1)
    return Rollout(inputs=empty, masks=empty, actions=empty.long(), log_probs=empty,
                   values=empty, rewards=r, dones=torch.tensor(dones).reshape(t, 1),
                   starts=torch.zeros(t, 1, dtype=torch.bool), last_values=torch.zeros(1, 1),
                   actor_states=empty, critic_states=empty, episodes=[])  # fmt: skip


def test_gae_with_lambda_and_gamma_one_sums_the_rewards_to_the_episodes_end() -> None:
    rollout = _rollout([1.0, 2.0, 3.0, 4.0, 5.0], [False, True, False, False, False])
    values = torch.zeros(5, 1, 1)
    _, returns = gae(rollout, values, torch.full((1, 1), 10.0), 1.0, 1.0)
    # Episode one ends at step 1; the second is cut by the batch and bootstrapped with 10.
    assert returns[:, 0, 0].tolist() == [3.0, 2.0, 22.0, 19.0, 15.0]
    discounted, _ = gae(rollout, values, torch.zeros(1, 1), 0.5, 1.0)
    assert discounted[:, 0, 0].tolist() == [2.0, 2.0, 3 + 2 + 1.25, 4 + 2.5, 5.0]


def test_the_value_normaliser_standardises_and_inverts() -> None:
    norm = ValueNorm()
    data = torch.tensor([-300.0, -100.0, -200.0])
    for _ in range(5):
        norm.update(data)
    normalised = norm.normalise(data)
    assert float(normalised.mean()) == pytest.approx(0.0, abs=1e-6)
    assert float(normalised.std(unbiased=False)) == pytest.approx(1.0, rel=1e-4)
    assert torch.allclose(norm.denormalise(normalised), data)
    off = ValueNorm(enabled=False)
    off.update(data)
    assert torch.equal(off.normalise(data), data)
