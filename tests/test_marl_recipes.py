"""Each training recipe of ``docs/env.md`` ("Recipes") runs as a user runs it, a script under
``docs/recipes/`` in a fresh process, for two short iterations: it completes them, its losses
are finite, and it leaves a checkpoint its library loads.

TorchRL's, BenchMARL's and SuperSuit's recipes run on this venv (the ``marl`` extra, which
``.[dev]`` installs). AgileRL's needs pettingzoo and tensordict versions the ``marl`` set cannot
share, so it runs on a venv of its own, ``.venv/agilerl`` (``.ci/run`` makes it; another one
with ``MRE_AGILERL_PYTHON`` naming its python): without it the test is skipped, unless ``CI``
is set, and then it fails.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
RECIPES = ROOT / "docs" / "recipes"
SHORT = ["--iterations", "2", "--max-cycles", "40", "--seed", "0"]


def run_recipe(python: str, script: str, out: Path, *args: str) -> list[dict[str, float]]:
    """Run a recipe; its JSON lines, one per iteration."""
    done = subprocess.run(
        [python, str(RECIPES / script), *SHORT, "--out", str(out), *args],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-4000:]
    return [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]


def assert_two_finite_iterations(rows: list[dict[str, float]], *losses: str) -> None:
    assert [row["iteration"] for row in rows] == [0, 1]
    for row in rows:
        for key in losses:
            assert math.isfinite(row[key]), (key, row)


@pytest.mark.slow
def test_torchrl_ppo_recipe(tmp_path: Path) -> None:
    rows = run_recipe(sys.executable, "torchrl_ppo.py", tmp_path, "--frames-per-batch", "120")
    assert_two_finite_iterations(rows, "loss_objective", "loss_critic", "loss_entropy")
    assert [row["frames"] for row in rows] == [120, 240]
    checkpoint = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    assert set(checkpoint) == {"policy", "critic"}
    weights = [w for w in checkpoint["policy"].values() if isinstance(w, torch.Tensor)]
    assert weights and all(torch.isfinite(w).all() for w in weights)


@pytest.mark.slow
def test_benchmarl_mappo_recipe(tmp_path: Path) -> None:
    run_recipe(sys.executable, "benchmarl_mappo.py", tmp_path, "--frames-per-batch", "120")
    (run,) = tmp_path.iterdir()  # BenchMARL's folder of the experiment
    (checkpoint,) = (run / "checkpoints").iterdir()
    assert checkpoint.name == "checkpoint_240.pt"  # 2 iterations of 120 frames
    state = torch.load(checkpoint, weights_only=False)
    assert state["state"]["n_iters_performed"] == 2
    for name in ("loss_objective", "loss_critic"):
        (scalars,) = run.glob(f"*/scalars/train_robot_{name}.csv")
        with scalars.open() as f:
            values = [float(value) for _, value in csv.reader(f)]
        assert len(values) == 2 and all(math.isfinite(v) for v in values), (name, values)


@pytest.mark.slow
def test_supersuit_sb3_ppo_recipe_is_reproducible(tmp_path: Path) -> None:
    """Two runs with one seed give the same losses (the recipe seeds the copies of the env
    below SuperSuit's SB3 wrapper, which passes no seed on)."""
    from stable_baselines3 import PPO

    args = ("--steps-per-iteration", "32")
    rows = run_recipe(sys.executable, "supersuit_sb3_ppo.py", tmp_path / "a", *args)
    assert_two_finite_iterations(rows, "loss", "policy_gradient_loss", "value_loss")
    assert [row["timesteps"] for row in rows] == [192, 384]  # 32 steps x 3 robots x 2 copies
    assert rows == run_recipe(sys.executable, "supersuit_sb3_ppo.py", tmp_path / "b", *args)
    model = PPO.load(tmp_path / "a" / "checkpoint.zip", device="cpu")
    assert model.num_timesteps == 384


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
    rows = run_recipe(python, "agilerl_ippo.py", tmp_path, "--steps-per-iteration", "24")
    assert_two_finite_iterations(rows, "loss_robot")
    assert [row["steps"] for row in rows] == [48, 96]  # 24 steps x 2 envs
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
