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
    """Every hyper-parameter of a run. The PPO defaults are the MAPPO paper's (Yu et al. 2022,
    the appendix's tables: the common ones, and SMAC's where MPE's and SMAC's differ);
    ``baselines/mappo/README.md`` gives each value's source and says why the others were
    chosen."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    algorithm: Literal["mappo"] = "mappo"
    dataset: str = "usar-v2"
    split: Literal["train"] = "train"
    """Training never sees the test maps (checkpoints are chosen on the validation split)."""
    conditions: list[str] | None = None
    """Conditions drawn uniformly per episode; None: all of the dataset's."""
    reward: Literal["score", "explore-team"] = "score"
    """The environment's reward (``docs/env.md``): ``score`` is the benchmark's steps."""
    centralised_critic: bool = True
    """MAPPO: each robot's value also reads every robot's sector numbers (an agent-specific
    global state); False gives IPPO, the value of the robot's own input only."""
    recurrent: bool = False
    """A GRU after the MLP in actor and critic (the paper's rMAPPO), trained on chunks."""
    chunk_length: int = Field(10, gt=0)
    """Steps per training sequence of the recurrent networks (the paper's 10)."""
    radius: int = Field(6, gt=0)
    """The egocentric window's reach (``benchmark.mappo.features.RADIUS``)."""
    num_envs: int = Field(16, gt=0)
    """Episodes collected side by side in the batched environment."""
    rollout_steps: int = Field(300, gt=0)
    """Steps of each of them per iteration; every iteration starts fresh episodes, so this is
    usar's T_max, which lets every first episode end inside the batch."""
    iterations: int = Field(400, gt=0)
    """The most collect-then-update rounds; ``patience`` may stop the run earlier."""
    epochs: int = Field(5, gt=0)
    minibatches: int = Field(1, gt=0)
    lr: float = Field(5e-4, gt=0)
    critic_lr: float = Field(5e-4, gt=0)
    adam_eps: float = Field(1e-5, gt=0)
    gamma: float = Field(0.99, gt=0, le=1)
    gae_lambda: float = Field(0.95, ge=0, le=1)
    clip: float = Field(0.2, gt=0)
    value_clip: float | None = Field(0.2, gt=0)
    """The value's clip around its prediction at collection (None: no clipping)."""
    huber_delta: float = Field(10.0, gt=0)
    entropy_coef: float = Field(0.01, ge=0)
    value_coef: float = Field(1.0, gt=0)
    max_grad_norm: float = Field(10.0, gt=0)
    value_norm: bool = True
    """Value targets normalised by running statistics (the paper's ValueNorm)."""
    test_policy: Literal["sample", "greedy"] = "sample"
    """How the shipped policy (and the validation that chooses it) picks a direction: drawn
    from the actor's distribution over the open sectors with the robot's own generator, or
    the most likely one (``baselines/mappo/README.md`` compares the two)."""
    sector_head: bool = True
    """Each direction's logit also takes one linear function of its own sector numbers, shared
    by the 8 (``benchmark.mappo.model.Actor``)."""
    hidden: int = Field(64, gt=0)
    layers: int = Field(2, gt=0)
    """Hidden layers of the MLP of the actor and of the critic."""
    threads: int = Field(1, gt=0)
    """PyTorch CPU threads; results are reproducible for a fixed number."""
    checkpoint_every: int = Field(5, gt=0)
    """Iterations between checkpoints (and at the end)."""
    validate_every: int = Field(10, gt=0)
    """Iterations between plays of the validation episodes (each a selection candidate)."""
    patience: int | None = Field(6, gt=0)
    """Stop once this many validations in a row have not bettered the best one: the rule that
    says the validation curve has flattened (None: run every iteration)."""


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
