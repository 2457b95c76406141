"""DME-DRL's training: reproducible from its seed, resumable, and its weights run as a
submission (the smoke test: a few episodes of training, then evaluation)."""

from __future__ import annotations

import csv
import hashlib
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from benchmark.cli.app import app
from benchmark.cli.train import _variant
from benchmark.dataset import load_dataset
from benchmark.dme_drl.compare import compare
from benchmark.dme_drl.config import (
    TrainingConfig,
    TrainingConfigError,
    load_config,
    with_settings,
)
from benchmark.dme_drl.train import (
    LOG_NAME,
    TIMES_NAME,
    WEIGHTS_NAME,
    Trainer,
    TrainingError,
    describe_times,
    train,
)
from benchmark.dme_drl.weights import WeightsError, load_weights
from benchmark.envs.exploration import ExplorationEnv
from benchmark.harness.submission import load_submission, read_manifest
from benchmark.learning.checkpoints import MACHINE
from benchmark.numerics import cpu_environment, cpu_model
from benchmark.sim.episode import run_episode
from benchmark.sim.metrics import episode_metrics

ROOT = Path(__file__).resolve().parents[1]
DME = ROOT / "baselines" / "dme_drl"
TRACKS = sorted(p.parent.name for p in DME.glob("*/training.toml"))
"""The folders of DME-DRL's tracks, each with its training.toml."""
SMALL = TrainingConfig(
    episodes=4, warmup_episodes=1, batch_size=8, replay_capacity=300, update_every=2,
    lstm_hidden=16, critic_hidden=32, checkpoint_every=2, envs=3,
)  # fmt: skip
"""Blocks of episodes 0 (the warm-up), 1, and 2-3 (two at once on three slots, one idle)."""
WIDE = {"COLUMNS": "400"}
"""A console wide enough that an error's box does not break its message."""


def _unwrapped(output: str) -> str:
    """Console output with rich's line wrapping undone."""
    return " ".join(output.split())


def usar_track(submission: Path) -> str:
    """The track folder whose weights the submission plays on usar-v1."""
    table = read_manifest(submission).trained_on
    assert isinstance(table, dict)
    return table["usar-v1"].split("/")[0]


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.slow
def test_same_seed_gives_the_same_weights_and_another_seed_others(tmp_path: Path) -> None:
    a = train(SMALL, tmp_path / "a", seed=5, episodes=4)
    train(SMALL, tmp_path / "b", seed=5, episodes=4)
    train(SMALL, tmp_path / "c", seed=6, episodes=4)
    assert a.updates > 0  # learning happened, so the weights moved
    assert _digest(tmp_path / "a" / WEIGHTS_NAME) == _digest(tmp_path / "b" / WEIGHTS_NAME)
    assert _digest(tmp_path / "a" / WEIGHTS_NAME) != _digest(tmp_path / "c" / WEIGHTS_NAME)
    assert (tmp_path / "a" / LOG_NAME).read_bytes() == (tmp_path / "b" / LOG_NAME).read_bytes()


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_episodes_are_the_seed_s_whatever_the_slots(tmp_path: Path) -> None:
    """Episode e is drawn as ExplorationEnv.reset(seed=episode_seed(e)) draws it, on one slot
    or three; the first (the warm-up's only episode, played alone either way) is the same
    episode played the same way."""
    one = train(SMALL.model_copy(update={"envs": 1}), tmp_path / "one", seed=5, episodes=4)
    train(SMALL, tmp_path / "three", seed=5, episodes=4)
    rows_one, rows_three = _rows(tmp_path / "one" / LOG_NAME), _rows(tmp_path / "three" / LOG_NAME)
    env = ExplorationEnv("usar-v1", reward="thesis")
    for e, (r1, r3) in enumerate(zip(rows_one, rows_three, strict=True)):
        env.reset(seed=one.episode_seed(e))
        key = env.key
        assert key is not None
        drawn = [str(key.map_index), env.ds.conditions[key.condition].name,
                 env.ds.manifest.start_corners[key.start]]  # fmt: skip
        assert [r1["episode"], r1["map"], r1["condition"], r1["start"]] == [str(e), *drawn]
        assert [r3["episode"], r3["map"], r3["condition"], r3["start"]] == [str(e), *drawn]
    assert rows_one[0] == rows_three[0]
    assert rows_one[-1] != rows_three[-1]  # later ones learn from other transitions


@pytest.mark.slow
def test_an_interrupted_run_resumes_to_the_same_weights(tmp_path: Path) -> None:
    train(SMALL, tmp_path / "whole", seed=2, episodes=4)
    train(SMALL, tmp_path / "parts", seed=2, episodes=2)
    # A crash after episode 3 was logged but before its checkpoint: the row is played again.
    with (tmp_path / "parts" / LOG_NAME).open("a") as f:
        f.write("2,99,comm-0,top-left,1,0,0.5,-1.0,1.0,1,1,0,,\n")
    with pytest.raises(TrainingError, match="--resume"):
        train(SMALL, tmp_path / "parts", seed=2, episodes=4)
    train(SMALL, tmp_path / "parts", seed=2, episodes=4, resume=True)
    whole, parts = tmp_path / "whole", tmp_path / "parts"
    assert _digest(whole / WEIGHTS_NAME) == _digest(parts / WEIGHTS_NAME)
    assert (whole / LOG_NAME).read_bytes() == (parts / LOG_NAME).read_bytes()
    # each start says where it ran, on which CPU code path, and from which episode
    sessions = json.loads((parts / MACHINE).read_text())
    assert [s["from_episode"] for s in sessions] == [0, 2]
    assert sessions[-1]["cpu"] == cpu_model()
    assert sessions[-1]["cpu_numerics"] == cpu_environment()
    assert sessions[-1]["threads"] == SMALL.threads
    # and what each start took: its episodes, its updates, wall and CPU seconds by part
    times = json.loads((parts / TIMES_NAME).read_text())
    assert [(t["from_episode"], t["to_episode"]) for t in times] == [(0, 2), (2, 4)]
    whole_times = json.loads((whole / TIMES_NAME).read_text())
    assert sum(t["updates"] for t in times) == whole_times[0]["updates"] > 0
    assert times[1]["cpu_s_by_part"]["update"] > 0
    assert "episodes 2 to 4 on 3 slots (cpu)" in describe_times(times[1])


def test_a_resume_with_another_seed_or_configuration_is_refused(tmp_path: Path) -> None:
    train(SMALL, tmp_path, seed=1, episodes=1)
    with pytest.raises(TrainingError, match="'seed'"):
        train(SMALL, tmp_path, seed=2, episodes=2, resume=True)
    other = SMALL.model_copy(update={"gamma": 0.9})
    with pytest.raises(TrainingError, match="'config'"):
        train(other, tmp_path, seed=1, episodes=2, resume=True)


def test_running_out_of_time_is_not_terminal_but_completing_the_map_is(tmp_path: Path) -> None:
    trainer = Trainer(SMALL, tmp_path, seed=3)
    env = trainer.collector.env
    full = env.max_cycles
    env.max_cycles = 15  # the same episodes cut short at 15 steps: none can complete
    try:
        trainer.run(2)
    finally:
        env.max_cycles = full
    n = trainer.buffer.size
    assert n > 0 and not trainer.buffer.done[:n].any()
    assert [r["completed"] for r in _rows(tmp_path / LOG_NAME)] == ["0", "0"]
    trainer.run(4)
    rows = _rows(tmp_path / LOG_NAME)[2:]
    assert [r["completed"] for r in rows] == ["1", "1"]
    done = trainer.buffer.done[n : trainer.buffer.size]
    assert len(done) == sum(int(r["transitions"]) for r in rows)
    assert done.sum() == 2  # the last transition of each completed episode, none before


@pytest.mark.slow
def test_smoke_a_few_episodes_of_training_then_evaluation_as_a_submission(tmp_path: Path) -> None:
    """Train briefly, ship the weights into a copy of the baseline, run and compare it."""
    train(SMALL, tmp_path / "run", seed=0, episodes=3)
    sub = tmp_path / "dme_drl"
    shutil.copytree(DME, sub, ignore=shutil.ignore_patterns("training", "__pycache__"))
    name = usar_track(sub)  # the track whose weights usar-v1 plays
    track = sub / name
    (track / "training.toml").write_text(
        f"dataset = '{name}'\nepisodes = 2\nwarmup_episodes = 1\nbatch_size = 8\n"
        "update_every = 2\nlstm_hidden = 16\ncritic_hidden = 32\n"
    )
    result = CliRunner().invoke(app, ["train", str(sub), "--dataset", name, "--seed", "0",
                                      "--out", str(tmp_path / "cli"), "--ship"])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert (tmp_path / "cli" / "learning_curve.png").stat().st_size > 0
    shipped_log = (track / "training" / "log.csv").read_bytes()
    assert shipped_log == (tmp_path / "cli" / LOG_NAME).read_bytes()
    shipped = load_submission(sub)  # the manifest's sha256 was updated, or this would fail
    assert shipped.manifest.files[f"{name}/{WEIGHTS_NAME}"] == _digest(track / WEIGHTS_NAME)
    _, actors = load_weights(track / WEIGHTS_NAME)
    ds = load_dataset("usar-v1")
    key = ds.episode_keys("test")[0]
    metrics = episode_metrics(run_episode(shipped.factory, ds.episode(key)).trajectory, ds.rules)
    assert metrics.steps > 0
    with (tmp_path / "cli" / LOG_NAME).open() as f:
        assert len(list(csv.DictReader(f))) == 2
    report = compare(track / WEIGHTS_NAME, maps=1)
    assert report.episodes == 16 and len(report.comparisons) == 2
    assert np.isfinite(report.trained_steps.mean)
    assert len(actors) == ds.rules.n_robots


def test_the_shipped_policy_plays_the_shipped_weights(tmp_path: Path) -> None:
    """The evaluation loads the trained weights (the original's never loaded a checkpoint)."""
    folder = DME
    sub = load_submission(folder)
    ds = load_dataset("usar-v1")
    key = ds.episode_keys("test")[5]
    shipped = run_episode(sub.factory, ds.episode(key)).trajectory.digest()
    # The same code with other weights decides otherwise.
    copy = tmp_path / "dme_drl"
    shutil.copytree(folder, copy, ignore=shutil.ignore_patterns("__pycache__"))
    weights = copy / usar_track(copy) / WEIGHTS_NAME
    blob = torch.load(weights, weights_only=True)
    for state in blob["actors"]:
        for name in state:
            state[name] = torch.zeros_like(state[name]) if "head" in name else state[name]
    torch.save(blob, weights)
    text = (copy / "submission.toml").read_text()
    entry = f"{usar_track(copy)}/{WEIGHTS_NAME}"
    line = f'"{entry}" = "{sub.manifest.files[entry]}"'
    assert line in text
    (copy / "submission.toml").write_text(text.replace(line, f'"{entry}" = "{_digest(weights)}"'))
    other = load_submission(copy)
    assert run_episode(other.factory, ds.episode(key)).trajectory.digest() != shipped


def test_the_shipped_policy_takes_each_datasets_weights_and_refuses_other_datasets() -> None:
    from benchmark.api.policy import RobotContext
    from benchmark.dme_drl.acting import track_weights

    folder = ROOT / "baselines" / "dme_drl"
    sub = load_submission(folder)
    assert isinstance(sub.manifest.trained_on, dict) and "usar-v1" in sub.manifest.trained_on
    for dataset, split in sub.manifest.trained_on.items():
        track = split.split("/")[0]
        weights = track_weights(folder, sub.manifest.trained_on, dataset)
        assert weights == folder / track / WEIGHTS_NAME
        assert load_weights(weights)[0]["dataset"] == track  # the table tells the truth
        assert f"{track}/{WEIGHTS_NAME}" in sub.manifest.files  # and the weights are hashed
    for dataset in ("mine-v1", None):
        ctx = RobotContext(0, 3, (20, 20), 4, 4, 300, np.random.default_rng(0), dataset)
        with pytest.raises(ValueError, match=f"has no weights for dataset {dataset!r}"):
            sub.factory(ctx)
    ctx = RobotContext(0, 2, (20, 20), 4, 4, 300, np.random.default_rng(0), "usar-v1")
    with pytest.raises(ValueError, match="trained for teams of 3 robots, not 2"):
        sub.factory(ctx)


def test_the_device_is_checked_before_anything_runs(tmp_path: Path) -> None:
    command = ["train", str(DME), "--dataset", "usar-v2", "--out", str(tmp_path / "cli")]
    for device, message in [("tpu", "not a PyTorch device"), ("cuda:x", "not a PyTorch device"),
                            ("xla", "training runs on cpu, cuda or mps")]:  # fmt: skip
        with pytest.raises(TrainingError, match=re.escape(message)):
            train(SMALL, tmp_path / "run", seed=0, device=device)
        result = CliRunner().invoke(app, [*command, "--device", device], env=WIDE)
        assert result.exit_code == 2 and message in _unwrapped(result.output)
    if not torch.cuda.is_available():
        with pytest.raises(TrainingError, match="sees no CUDA device"):
            train(SMALL, tmp_path / "run", seed=0, device="cuda")
        result = CliRunner().invoke(app, [*command, "--device", "cuda:1"], env=WIDE)
        assert result.exit_code == 2 and "sees no CUDA device" in _unwrapped(result.output)
    assert not (tmp_path / "run").exists() and not (tmp_path / "cli").exists()


def test_train_command_errors_are_clear_and_exit_non_zero(tmp_path: Path) -> None:
    runner = CliRunner()
    result = runner.invoke(app, ["train", str(ROOT / "baselines" / "nearest_frontier"),
                                 "--out", str(tmp_path / "x")])  # fmt: skip
    assert result.exit_code == 2 and "training.toml: missing" in result.output
    result = runner.invoke(app, ["train", str(ROOT / "baselines" / "dme_drl"), "--resume",
                                 "--out", str(tmp_path / "y"), "--device", "tpu"])  # fmt: skip
    assert result.exit_code == 2 and "--device" in result.output
    # A submission that trains per track says which tracks there are.
    result = runner.invoke(app, ["train", str(ROOT / "baselines" / "dme_drl"),
                                 "--out", str(tmp_path / "z")])  # fmt: skip
    assert result.exit_code == 2
    assert f"--dataset {' or '.join(TRACKS)}" in _unwrapped(result.output)
    result = runner.invoke(app, ["train", str(ROOT / "baselines" / "dme_drl"), "--dataset",
                                 "large-v1", "--out", str(tmp_path / "z")])  # fmt: skip
    assert result.exit_code == 2
    assert "large-v1/training.toml: missing" in _unwrapped(result.output)
    assert not any((tmp_path / d).exists() for d in "xyz")


def test_training_configuration_errors_name_the_file_and_field(tmp_path: Path) -> None:
    with pytest.raises(TrainingConfigError, match="missing"):
        load_config(tmp_path)
    (tmp_path / "training.toml").write_text("gama = 0.9\n")
    with pytest.raises(TrainingConfigError, match=r"training\.toml: field 'gama'"):
        load_config(tmp_path)
    (tmp_path / "training.toml").write_text("split = 'test'\n")
    with pytest.raises(TrainingConfigError, match="field 'split'"):
        load_config(tmp_path)
    assert len(TRACKS) >= 2
    for track in TRACKS:
        assert load_config(DME / track).dataset == track


def test_set_changes_the_named_fields_only_and_a_bad_setting_names_it() -> None:
    variant = with_settings(SMALL, ["replay_capacity=15000", " actor_lr = 3e-5", "select=true"])
    assert (variant.replay_capacity, variant.actor_lr, variant.select) == (15000, 3e-5, True)
    unchanged = {"replay_capacity", "actor_lr", "select"}
    assert {k: v for k, v in variant.model_dump().items() if k not in unchanged} == {
        k: v for k, v in SMALL.model_dump().items() if k not in unchanged
    }
    assert with_settings(SMALL, []) == SMALL
    for bad, message in [
        ("gama=0.9", "'gama=0.9': not FIELD=VALUE with FIELD one of algorithm"),
        ("replay_capacity", "not FIELD=VALUE"),
        ("dataset=usar-v2", "is not a TOML value (quote a string)"),
        ("replay_capacity=-1", "--set: field 'replay_capacity'"),
        ("split='test'", "--set: field 'split'"),
    ]:
        with pytest.raises(TrainingConfigError, match=re.escape(message)):
            with_settings(SMALL, [bad])


@pytest.mark.slow
def test_a_run_with_set_trains_the_variant_resumes_only_as_it_and_never_ships(
    tmp_path: Path,
) -> None:
    sub = tmp_path / "dme_drl"
    shutil.copytree(DME, sub, ignore=shutil.ignore_patterns("training", "run-*", "__pycache__"))
    name = usar_track(sub)
    (sub / name / "training.toml").write_text(
        f"dataset = '{name}'\nepisodes = 1\nwarmup_episodes = 1\nbatch_size = 8\n"
        "lstm_hidden = 16\ncritic_hidden = 32\n"
    )
    runner = CliRunner()
    before = (sub / "submission.toml").read_bytes()
    base = ["train", str(sub), "--dataset", name, "--out", str(tmp_path / "run")]
    result = runner.invoke(app, [*base, "--set", "replay_capacity=700", "--ship"])
    assert result.exit_code == 2 and "--ship" in result.output
    assert not (tmp_path / "run").exists()
    result = runner.invoke(app, [*base, "--set", "replay_capacity=0"])
    assert result.exit_code == 2 and "--set: field 'replay_capacity'" in _unwrapped(result.output)
    result = runner.invoke(app, [*base, "--set", "replay_capacity=700", "--set", "tau=0.02"])
    assert result.exit_code == 0, result.output
    assert "replay_capacity=700, tau=0.02" in _unwrapped(result.output)
    meta = json.loads((tmp_path / "run" / "checkpoint" / "meta.json").read_text())
    assert (meta["config"]["replay_capacity"], meta["config"]["tau"]) == (700, 0.02)
    assert meta["config"]["lstm_hidden"] == 16  # the rest is the file's
    # Resuming takes the same settings: without them it is another configuration.
    result = runner.invoke(app, [*base, "--resume", "--episodes", "2"])
    assert result.exit_code == 2 and "'config' differs" in _unwrapped(result.output)
    result = runner.invoke(app, [*base, "--resume", "--episodes", "2", "--set",
                                 "replay_capacity=700", "--set", "tau=0.02"])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert (sub / "submission.toml").read_bytes() == before
    assert not (sub / name / "training").exists()
    assert _variant(["replay_capacity=700", "dataset = 'x/y'"]) == (
        "-replay_capacity=700-dataset=xy"
    )  # the default --out: training/dme_drl-TRACK-seedS-replay_capacity=700-...


@pytest.mark.slow
def test_a_tensorboard_log_is_written_when_asked(tmp_path: Path) -> None:
    train(SMALL, tmp_path, seed=0, episodes=2, tensorboard=True)
    events = list((tmp_path / "tensorboard").glob("events.out.tfevents.*"))
    assert events and events[0].stat().st_size > 0
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(tmp_path / "tensorboard"))
    acc.Reload()
    rewards = [e.value for e in acc.Scalars("episode/team_reward")]
    with (tmp_path / LOG_NAME).open() as f:
        logged = [float(r["team_reward"]) for r in csv.DictReader(f)]
    assert rewards == pytest.approx(logged)


def test_a_damaged_checkpoint_or_weights_file_is_an_error_naming_the_file(tmp_path: Path) -> None:
    train(SMALL, tmp_path / "run", seed=1, episodes=1)
    checkpoint = tmp_path / "run" / "checkpoint"
    log_before = (tmp_path / "run" / LOG_NAME).read_bytes()
    (checkpoint / "replay.npz").write_bytes(b"truncated")
    with pytest.raises(TrainingError, match=r"checkpoint does not load"):
        train(SMALL, tmp_path / "run", seed=1, episodes=2, resume=True)
    (checkpoint / "meta.json").write_text("{not json")
    with pytest.raises(TrainingError, match=r"meta\.json: not a checkpoint"):
        train(SMALL, tmp_path / "run", seed=1, episodes=2, resume=True)
    assert (tmp_path / "run" / LOG_NAME).read_bytes() == log_before  # nothing written was lost

    with pytest.raises(WeightsError, match="missing"):
        load_weights(tmp_path / "nowhere.pt")
    bad = tmp_path / "bad.pt"
    torch.save({"meta": {"shape": [20, 20]}}, bad)
    with pytest.raises(WeightsError, match=r"bad\.pt: not a DME-DRL weights file"):
        load_weights(bad)
