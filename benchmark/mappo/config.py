"""The training configuration of MAPPO, read from the submission's ``training.toml``."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from benchmark.validation import read_toml_model

CONFIG_NAME = "training.toml"
ALGORITHM = "mappo"


class MappoConfigError(Exception):
    """A training configuration that is missing or invalid; the message names file and field."""


class MappoConfig(BaseModel):
    """Every hyper-parameter of a run; the defaults are the MAPPO paper's (Yu et al. 2022) where
    it has one, and ``baselines/mappo/README.md`` says why each other value was chosen."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    algorithm: Literal["mappo"] = "mappo"
    dataset: str = "usar-v1"
    split: Literal["train"] = "train"
    """Training never sees the test maps."""
    conditions: list[str] | None = None
    """Conditions drawn uniformly per episode; None: all of the dataset's."""
    reward: Literal["explore", "explore-team"] = "explore-team"
    """The environment's reward (``docs/env.md``); the team one suits one centralised value."""
    observation_format: Literal["flat"] = "flat"
    action_format: Literal["directions"] = "directions"
    centralised_critic: bool = True
    """MAPPO: each robot's value reads every robot's observation; False gives IPPO (its own)."""
    critic_shared: bool = True
    """One critic network for every robot (with a centralised critic and the team reward every
    robot's value is the same); False: a network per robot (per-robot rewards)."""
    iterations: int = Field(200, gt=0)
    """Collect-then-update rounds in all."""
    frames_per_batch: int = Field(3000, gt=0)
    """Team steps collected per iteration (every batch starts with fresh episodes)."""
    epochs: int = Field(4, gt=0)
    minibatch_size: int = Field(500, gt=0)
    lr: float = Field(3e-4, gt=0)
    gamma: float = Field(0.99, gt=0, le=1)
    lmbda: float = Field(0.95, ge=0, le=1)
    clip_epsilon: float = Field(0.2, gt=0)
    entropy_coef: float = Field(0.01, ge=0)
    critic_coef: float = Field(1.0, gt=0)
    max_grad_norm: float = Field(0.5, gt=0)
    reward_scale: float = Field(0.1, gt=0)
    """Rewards are multiplied by this before the advantages (returns of ~100 cells to ~10)."""
    hidden: int = Field(256, gt=0)
    depth: int = Field(2, gt=0)
    """Hidden layers of the actor and of the critic."""
    threads: int = Field(1, gt=0)
    """PyTorch CPU threads; results are reproducible for a fixed number."""
    checkpoint_every: int = Field(5, gt=0)
    """Iterations between checkpoints (and at the end)."""


def read_algorithm(folder: Path) -> str | None:
    """The ``algorithm`` field of ``folder/training.toml`` (None where the file or field is
    missing or unreadable: the caller's own loader then says what is wrong)."""
    path = folder / CONFIG_NAME
    try:
        value = tomllib.loads(path.read_text(encoding="utf-8")).get("algorithm")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError):
        return None
    return value if isinstance(value, str) else None


def load_config(folder: Path) -> MappoConfig:
    path = folder / CONFIG_NAME
    if not path.is_file():
        raise MappoConfigError(f"{path}: missing; a trainable submission has a {CONFIG_NAME}")
    return read_toml_model(path, MappoConfig, MappoConfigError)
