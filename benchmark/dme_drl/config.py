"""The training configuration of DME-DRL, read from the submission's ``training.toml``."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from benchmark.validation import format_errors, read_toml_model

CONFIG_NAME = "training.toml"


class TrainingConfigError(Exception):
    """A training configuration that is missing or invalid; the message names file and field."""


class TrainingConfig(BaseModel):
    """Every hyper-parameter of a training run; the defaults are the issue's (MADDPG as in Lowe
    et al. 2017 and the DME-DRL code), changes are explained in ``baselines/dme_drl/README.md``."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    algorithm: Literal["dme-drl-maddpg"] = "dme-drl-maddpg"
    dataset: str = "usar-v1"
    split: Literal["train"] = "train"
    """Training never sees the test maps."""
    conditions: list[str] | None = None
    """Conditions drawn uniformly per episode; None: all of the dataset's."""
    episodes: int = Field(2000, gt=0)
    gamma: float = Field(0.95, gt=0, le=1)
    tau: float = Field(0.01, gt=0, le=1)
    actor_lr: float = Field(1e-4, gt=0)
    critic_lr: float = Field(1e-3, gt=0)
    batch_size: int = Field(100, gt=0)
    replay_capacity: int = Field(5000, gt=0)
    warmup_episodes: int = Field(100, ge=0)
    """Episodes of experience gathered before the first update."""
    update_every: int = Field(10, gt=0)
    """Transitions (decision events) between updates."""
    lstm_hidden: int = Field(128, gt=0)
    critic_hidden: int = Field(256, gt=0)
    gumbel_temperature: float = Field(1.0, gt=0)
    logit_penalty: float = Field(1e-3, ge=0)
    """Weight of the mean squared logits in the actor loss (MADDPG's regulariser)."""
    grad_clip: float = Field(0.5, gt=0)
    w_new: float = 0.02
    w_dist: float = 1.0
    distance_inputs: bool = True
    """Give the actor each direction's target distance (not in the original; see the README)."""
    threads: int = Field(1, gt=0)
    """PyTorch CPU threads; results are reproducible for a fixed number."""
    envs: int = Field(16, gt=0)
    """Training episodes played at once on the batched environment (``benchmark.dme_drl.collect``);
    1 plays them one after another, as every run up to DME-DRL 1.7 did (the shipped runs: with
    ``envs = 1`` a run retrains them bit for bit). Transitions and updates are the same
    algorithm either way; which episodes' transitions fill the buffer in which order is not, so
    another number is another run, as another seed is."""
    checkpoint_every: int = Field(50, gt=0)
    """Episodes between checkpoints (and at the end)."""
    select: bool = False
    """Keep every checkpoint's actors, play each on the dataset's validation episodes and make
    the best ``weights.pt`` (``benchmark.dme_drl.selection.RULE``); the last actors are
    ``weights-last.pt``. Needs a dataset with a validation split (usar-v2, floorplan-v2)."""


def load_config(folder: Path) -> TrainingConfig:
    path = folder / CONFIG_NAME
    if not path.is_file():
        raise TrainingConfigError(f"{path}: missing; a trainable submission has a {CONFIG_NAME}")
    return read_toml_model(path, TrainingConfig, TrainingConfigError)


def with_settings(config: TrainingConfig, settings: list[str]) -> TrainingConfig:
    """``config`` with ``FIELD=VALUE`` settings (``mre-bench train --set``) applied: a variant of
    a track's configuration, for a control run or tuning on the validation split. VALUE is a TOML
    value (``15000``, ``3e-5``, ``true``, ``"usar-v2"``), validated as the file's would be."""
    values = config.model_dump()
    for setting in settings:
        field, sep, raw = setting.partition("=")
        field = field.strip()
        if not sep or field not in TrainingConfig.model_fields:
            known = ", ".join(TrainingConfig.model_fields)
            raise TrainingConfigError(
                f"--set {setting!r}: not FIELD=VALUE with FIELD one of {known}"
            )
        try:
            values[field] = tomllib.loads(f"value = {raw.strip()}")["value"]
        except (tomllib.TOMLDecodeError, RecursionError):
            raise TrainingConfigError(
                f"--set {setting!r}: {raw.strip()!r} is not a TOML value (quote a string)"
            ) from None
    try:
        return TrainingConfig.model_validate(values)
    except ValidationError as exc:
        raise TrainingConfigError(format_errors("--set", exc)) from None
