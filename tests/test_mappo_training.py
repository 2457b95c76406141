"""MAPPO's training with TorchRL (the ``marl`` extra): the same seed gives the same weights, a
resumed run continues bit for bit, the sampled directions honour the action mask, and the fast
wrapper's steps equal TorchRL's own ``PettingZooWrapper``'s. Skipped without TorchRL, unless
``CI`` is set (CI installs the extra), where a missing TorchRL fails."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

pytest.importorskip("pettingzoo")


def _require_torchrl() -> None:
    try:
        import tensordict  # noqa: F401
        import torchrl  # noqa: F401
    except ImportError as exc:
        if os.environ.get("CI"):
            pytest.fail(
                f"CI is set but the 'marl' extra is missing ({exc}): pip install -e '.[marl]'"
            )
        pytest.skip(
            f"TorchRL is not installed ({exc}): pip install -e '.[marl]'; set CI to require it",
            allow_module_level=True,
        )


_require_torchrl()
pytestmark = pytest.mark.slow

from tensordict import assert_close  # noqa: E402
from torchrl.envs.libs.pettingzoo import PettingZooWrapper  # noqa: E402

from benchmark.envs.exploration import ExplorationEnv  # noqa: E402
from benchmark.mappo.config import MappoConfig  # noqa: E402
from benchmark.mappo.torchrl_parts import ACTION, MASK, OPEN  # noqa: E402
from benchmark.mappo.train import LOG_NAME, Trainer, TrainingError, train  # noqa: E402
from benchmark.mappo.weights import WEIGHTS_NAME  # noqa: E402
from benchmark.mappo.wrapper import FastPettingZooWrapper  # noqa: E402

TINY = MappoConfig(iterations=4, frames_per_batch=120, epochs=2, minibatch_size=60, hidden=16,
                   depth=1, checkpoint_every=2)  # fmt: skip


def _weights(folder) -> bytes:
    return (folder / WEIGHTS_NAME).read_bytes()


def test_the_same_seed_gives_the_same_weights_and_another_seed_others(tmp_path) -> None:
    train(TINY, tmp_path / "a", seed=3)
    train(TINY, tmp_path / "b", seed=3)
    train(TINY, tmp_path / "c", seed=4)
    assert _weights(tmp_path / "a") == _weights(tmp_path / "b")
    assert (tmp_path / "a" / LOG_NAME).read_text() == (tmp_path / "b" / LOG_NAME).read_text()
    assert _weights(tmp_path / "a") != _weights(tmp_path / "c")
    rows = (tmp_path / "a" / LOG_NAME).read_text().splitlines()
    assert len(rows) == 1 + TINY.iterations


def test_a_resumed_run_continues_bit_for_bit(tmp_path) -> None:
    train(TINY, tmp_path / "whole", seed=5)
    # Stopped at its checkpoint by a config of 2 iterations, resumed by one of 4.
    train(TINY.model_copy(update={"iterations": 2}), tmp_path / "parts", seed=5)
    with (tmp_path / "parts" / LOG_NAME).open("a") as f:
        f.write("2,240,half a row written when it was killed")  # dropped on resume
    train(TINY, tmp_path / "parts", seed=5, resume=True)
    assert _weights(tmp_path / "whole") == _weights(tmp_path / "parts")
    whole = (tmp_path / "whole" / LOG_NAME).read_text()
    assert whole == (tmp_path / "parts" / LOG_NAME).read_text()


def test_a_run_is_not_overwritten_and_resume_checks_seed_and_config(tmp_path) -> None:
    train(TINY, tmp_path / "r", seed=1, iterations=2)
    with pytest.raises(TrainingError, match="holds a training run"):
        train(TINY, tmp_path / "r", seed=1)
    with pytest.raises(TrainingError, match="field 'seed' is 1, not 2"):
        train(TINY, tmp_path / "r", seed=2, resume=True)
    with pytest.raises(TrainingError, match="field 'config' differs"):
        train(TINY.model_copy(update={"lr": 1e-3}), tmp_path / "r", seed=1, resume=True)


def test_sampled_directions_honour_the_action_mask(tmp_path) -> None:
    trainer = Trainer(TINY.model_copy(update={"frames_per_batch": 400}), tmp_path, seed=0)
    data = next(trainer._batches)
    actions, masks, open_ = data.get(ACTION), data.get(MASK), data.get(OPEN)
    chosen = torch.gather(open_, -1, actions[..., None])
    assert chosen.all()
    some_open = masks.any(dim=-1)
    assert torch.gather(masks, -1, actions[..., None])[some_open].all()
    assert (actions[~some_open] == 0).all()  # nothing open: direction 0, which stays
    assert len(torch.unique(actions)) > 3


def test_the_fast_wrapper_steps_exactly_as_torchrls_own() -> None:
    def make(cls: type) -> PettingZooWrapper:
        env = ExplorationEnv(observation_format="flat", action_format="directions",
                             reward="explore-team")  # fmt: skip
        return cls(env, categorical_actions=True, seed=11)

    ours, theirs = make(FastPettingZooWrapper), make(PettingZooWrapper)
    rng = np.random.default_rng(2)
    ended = 0
    for _ in range(2):
        a, b = ours.reset(), theirs.reset()
        assert_close(a, b)
        while True:
            mask = b.get(MASK).numpy()
            action = torch.tensor([rng.choice(np.flatnonzero(m)) if m.any() else 0 for m in mask])
            a.set(ACTION, action)
            b.set(ACTION, action.clone())
            a, b = ours.step(a), theirs.step(b)
            assert_close(a, b)
            if bool(b.get(("next", "done"))):
                ended += 1
                break
            a, b = a.get("next"), b.get("next")
    assert ended == 2


def test_the_command_trains_ships_and_compares_a_copy_of_the_submission(tmp_path) -> None:
    import hashlib
    import shutil

    from typer.testing import CliRunner

    from benchmark import PACKAGE_ROOT
    from benchmark.cli.app import app
    from benchmark.harness.submission import load_submission
    from benchmark.mappo.compare import compare

    sub = tmp_path / "mappo"
    shutil.copytree(PACKAGE_ROOT / "baselines" / "mappo", sub,
                    ignore=shutil.ignore_patterns("training", "__pycache__"))  # fmt: skip
    track = sub / "usar-v1"
    (track / "training.toml").write_text(
        'algorithm = "mappo"\niterations = 2\nframes_per_batch = 100\nepochs = 1\n'
        "minibatch_size = 50\nhidden = 8\ndepth = 1\n"
    )
    result = CliRunner().invoke(app, ["train", str(sub), "--dataset", "usar-v1", "--seed", "0",
                                      "--out", str(tmp_path / "cli"), "--ship"])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert (track / "training" / "log.csv").read_bytes() == (
        tmp_path / "cli" / LOG_NAME
    ).read_bytes()
    assert (track / "training" / "learning_curve.png").stat().st_size > 0
    shipped = load_submission(sub)
    digest = hashlib.sha256((track / WEIGHTS_NAME).read_bytes()).hexdigest()
    assert shipped.manifest.files[f"usar-v1/{WEIGHTS_NAME}"] == digest
    report = compare(track / WEIGHTS_NAME, maps=1)
    assert report.episodes == 16 and [c.control for c in report.comparisons] == [
        "random weights", "random direction"]  # fmt: skip
