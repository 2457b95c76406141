"""Each training recipe of ``docs/env.md`` ("Recipes") runs as a user runs it, a script under
``docs/recipes/`` in a fresh process, for two or three short iterations: it completes them, its
losses are finite, it logs the episodes that ended in each iteration, and it leaves a checkpoint
its library loads.

Episodes are cut at 40 steps and the first iteration is shorter than that, so it ends none (its
episode figures are null) and the second ends exactly one in every episode stepped together
(how many proves how many were). The recipes that add up returns themselves (SuperSuit's,
AgileRL's, RLlib's) run until a second episode has ended where the first did, so a return not
restarted at an episode's end shows. The figures of an ended episode are checked against what the
``score`` reward is: every robot's return is the coverage gained in percent minus the steps, and
the episode began with some of the map, never all of it, already seen.

TorchRL's, BenchMARL's and SuperSuit's recipes run on this venv (the ``marl`` extra, which
``.[dev]`` installs). AgileRL's needs pettingzoo and tensordict versions the ``marl`` set cannot
share, so it runs on a venv of its own, ``.venv/agilerl`` (``.ci/run`` makes it; another one
with ``MRE_AGILERL_PYTHON`` naming its python): without it the test is skipped, unless ``CI``
is set, and then it fails. RLlib's runs on this venv's python where ``ray.rllib`` imports (it
needs ``ray[rllib]``, which the ``marl`` extra does not hold), else on ``.venv/rllib``'s (or
``MRE_RLLIB_PYTHON``'s), and is skipped without either: CI makes no such venv.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
RECIPES = ROOT / "docs" / "recipes"
MAX_CYCLES = 40
SHORT = ["--iterations", "2", "--max-cycles", str(MAX_CYCLES), "--seed", "0"]
EPISODE_KEYS = ("episode_return", "episode_steps", "episode_coverage")


def run_recipe(python: str, script: str, out: Path, *args: str) -> list[dict[str, Any]]:
    """Run a recipe; its JSON lines, one per iteration."""
    done = subprocess.run(
        [python, str(RECIPES / script), *SHORT, "--out", str(out), *args],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-4000:]
    return [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]


def assert_finite_iterations(rows: list[dict[str, Any]], n: int, *losses: str) -> None:
    assert [row["iteration"] for row in rows] == list(range(n))
    for row in rows:
        for key in losses:
            assert math.isfinite(row[key]), (key, row)


def assert_ended_episodes(rows: list[dict[str, Any]], episodes: list[int]) -> None:
    """Each iteration ended ``episodes[i]`` episodes, of ``MAX_CYCLES`` steps each (none covers
    a usar-v1 map so soon), their figures null when none ended and the score's otherwise."""
    assert [row["episodes"] for row in rows] == episodes
    for row in rows:
        if row["episodes"] == 0:
            assert all(row[key] is None for key in EPISODE_KEYS), row
            continue
        assert all(math.isfinite(row[key]) for key in EPISODE_KEYS), row
        assert row["episode_steps"] == MAX_CYCLES, row
        coverage = 100 * row["episode_coverage"]
        seen_at_start = coverage - (row["episode_return"] + row["episode_steps"])
        assert 0 < seen_at_start < coverage <= 100, row


@pytest.mark.slow
def test_torchrl_ppo_recipe(tmp_path: Path) -> None:
    # 4 episodes stepped together, 30 steps each an iteration: the first ends none.
    args = ("--envs", "4", "--frames-per-batch", "120")
    rows = run_recipe(sys.executable, "torchrl_ppo.py", tmp_path, *args)
    assert_finite_iterations(rows, 2, "loss_objective", "loss_critic", "loss_entropy")
    assert [row["frames"] for row in rows] == [120, 240]
    assert_ended_episodes(rows, [0, 4])
    checkpoint = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    assert set(checkpoint) == {"policy", "critic"}
    weights = [w for w in checkpoint["policy"].values() if isinstance(w, torch.Tensor)]
    assert weights and all(torch.isfinite(w).all() for w in weights)


def test_torchrl_ppo_recipe_refuses_frames_the_envs_do_not_divide(tmp_path: Path) -> None:
    args = ("--envs", "4", "--frames-per-batch", "130", "--out", str(tmp_path))
    done = subprocess.run(
        [sys.executable, str(RECIPES / "torchrl_ppo.py"), *args],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 2
    assert "--frames-per-batch 130 is not a multiple of --envs 4" in done.stderr


@pytest.mark.slow
def test_benchmarl_mappo_recipe(tmp_path: Path) -> None:
    args = ("--envs", "4", "--frames-per-batch", "120")
    rows = run_recipe(sys.executable, "benchmarl_mappo.py", tmp_path, *args)
    assert_finite_iterations(rows, 2, "loss_objective", "loss_critic")
    assert [row["frames"] for row in rows] == [120, 240]
    assert_ended_episodes(rows, [0, 4])
    (run,) = (p for p in tmp_path.iterdir() if p.is_dir())  # BenchMARL's folder of the run
    (checkpoint,) = (run / "checkpoints").iterdir()
    assert checkpoint.name == "checkpoint_240.pt"  # 2 iterations of 120 frames
    state = torch.load(checkpoint, weights_only=False)
    assert state["state"]["n_iters_performed"] == 2
    for name in ("loss_objective", "loss_critic"):
        (scalars,) = run.glob(f"*/scalars/train_robot_{name}.csv")
        with scalars.open() as f:
            values = [float(value) for _, value in csv.reader(f)]
        assert values == pytest.approx([row[name] for row in rows]), name  # the same losses


@pytest.mark.slow
def test_supersuit_sb3_ppo_recipe_is_reproducible(tmp_path: Path) -> None:
    """Two runs with one seed give the same losses (the recipe seeds the copies of the env
    below SuperSuit's SB3 wrapper, which passes no seed on)."""
    from stable_baselines3 import PPO

    args = ("--iterations", "3", "--steps-per-iteration", "28")  # episodes end at 40 and 80
    rows = run_recipe(sys.executable, "supersuit_sb3_ppo.py", tmp_path / "a", *args)
    assert_finite_iterations(rows, 3, "loss", "policy_gradient_loss", "value_loss")
    assert [row["timesteps"] for row in rows] == [168, 336, 504]  # 28 steps x 3 robots x 2 copies
    assert_ended_episodes(rows, [0, 2, 2])
    assert rows == run_recipe(sys.executable, "supersuit_sb3_ppo.py", tmp_path / "b", *args)
    model = PPO.load(tmp_path / "a" / "checkpoint.zip", device="cpu")
    assert model.num_timesteps == 504


def agilerl_python() -> str:
    default = ROOT / ".venv" / "agilerl" / "bin" / "python"
    python = os.environ.get("MRE_AGILERL_PYTHON") or str(default)
    if not Path(python).exists():
        why = f"no AgileRL venv at {python} (.ci/run makes it; MRE_AGILERL_PYTHON names another)"
        if os.environ.get("CI"):
            pytest.fail(f"CI is set but there is {why}")
        pytest.skip(f"{why}; set CI to require it")
    return python


@pytest.mark.slow
def test_agilerl_ippo_recipe(tmp_path: Path) -> None:
    python = agilerl_python()
    args = ("--iterations", "3", "--steps-per-iteration", "28")  # episodes end at 40 and 80
    rows = run_recipe(python, "agilerl_ippo.py", tmp_path, *args)
    assert_finite_iterations(rows, 3, "loss_robot")
    assert [row["steps"] for row in rows] == [56, 112, 168]  # 28 steps x 2 envs
    assert_ended_episodes(rows, [0, 2, 2])
    load = (
        "import sys; from agilerl.algorithms import IPPO; "
        "agent = IPPO.load(sys.argv[1]); print(sorted(agent.actors))"
    )
    loaded = subprocess.run(
        [python, "-c", load, str(tmp_path / "checkpoint.pt")],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert loaded.returncode == 0, loaded.stderr[-4000:]
    assert loaded.stdout.split("\n")[-2] == "['robot']"


def rllib_python() -> str:
    default = str(ROOT / ".venv" / "rllib" / "bin" / "python")
    for python in (sys.executable, os.environ.get("MRE_RLLIB_PYTHON") or default):
        if Path(python).exists():
            found = subprocess.run([python, "-c", "import ray.rllib"], capture_output=True)
            if found.returncode == 0:
                return python
    pytest.skip(
        "ray.rllib does not import here (ray[rllib] holds gymnasium at 1.2.2; docs/env.md, "
        "'RLlib'), nor in .venv/rllib or MRE_RLLIB_PYTHON's python"
    )


@pytest.mark.slow
def test_rllib_ppo_recipe(tmp_path: Path) -> None:
    python = rllib_python()
    # One episode at a time, 100 steps an iteration: the episode of steps 80 to 120 ends in
    # the second, its return summed over both.
    rows = run_recipe(python, "rllib_ppo.py", tmp_path, "--steps-per-iteration", "100")
    assert_finite_iterations(rows, 2, "loss_total", "loss_policy", "loss_vf")
    assert [row["steps"] for row in rows] == [100, 200]
    assert_ended_episodes(rows, [2, 3])
    # The shared policy, as RLlib loads it for inference: 9 moves' logits from a flat observation.
    load = (
        "import sys, torch; from ray.rllib.core.rl_module.rl_module import RLModule; "
        "module = RLModule.from_checkpoint(sys.argv[1]); "
        "logits = module.forward_inference({'obs': torch.zeros(2, 2012)})['action_dist_inputs']; "
        "print(tuple(logits.shape), bool(torch.isfinite(logits).all()))"
    )
    shared = tmp_path / "checkpoint" / "learner_group" / "learner" / "rl_module" / "shared"
    loaded = subprocess.run(
        [python, "-c", load, str(shared)], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert loaded.returncode == 0, loaded.stderr[-4000:]
    assert loaded.stdout.split("\n")[-2] == "(2, 9) True"
