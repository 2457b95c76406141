"""The shipped form of a trained DME-DRL: the actors only, with what rebuilds them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from benchmark.dme_drl.config import TrainingConfig
from benchmark.dme_drl.controller import n_extras
from benchmark.dme_drl.model import Actor
from benchmark.learning.tracks import WEIGHTS_NAME as WEIGHTS_NAME  # the trainer's, per track


def save_weights(path: Path, actors: list[Actor], config: TrainingConfig,
                 shape: tuple[int, int], n_robots: int) -> None:  # fmt: skip
    meta = {"shape": list(shape), "n_robots": n_robots, "lstm_hidden": config.lstm_hidden,
            "distance_inputs": config.distance_inputs, "dataset": config.dataset}  # fmt: skip
    # Tensors copied to the CPU and made contiguous, so the file is the same whatever device
    # trained them.
    states = [{k: v.detach().cpu().contiguous() for k, v in a.state_dict().items()}
              for a in actors]  # fmt: skip
    tmp = path.with_suffix(".tmp")
    torch.save({"meta": meta, "actors": states}, tmp)
    tmp.replace(path)


class WeightsError(ValueError):
    """A weights file that is missing or does not hold DME-DRL actors; names the file."""


def load_weights(path: Path) -> tuple[dict[str, Any], list[Actor]]:
    """The metadata and the actors (in evaluation mode) of a weights file."""
    if not path.is_file():
        raise WeightsError(f"{path}: missing")
    try:
        blob = torch.load(path, weights_only=True, map_location="cpu")
        meta = blob["meta"]
        extras = n_extras(int(meta["n_robots"]), bool(meta["distance_inputs"]))
        actors = []
        for state in blob["actors"]:
            actor = Actor(extras, int(meta["lstm_hidden"]))
            actor.load_state_dict(state)
            actors.append(actor.eval())
    except (RuntimeError, KeyError, TypeError, ValueError, EOFError) as exc:
        raise WeightsError(f"{path}: not a DME-DRL weights file ({exc})") from None
    return meta, actors
