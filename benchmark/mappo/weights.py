"""The shipped form of a trained MAPPO: the shared actor's tensors and what rebuilds it, loaded
with plain PyTorch (``weights_only``: no pickled code)."""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import torch

from benchmark.learning.tracks import WEIGHTS_NAME as WEIGHTS_NAME  # the trainer's, per track
from benchmark.mappo.features import input_size
from benchmark.mappo.model import Actor


class WeightsError(ValueError):
    """A weights file that is missing or does not hold a MAPPO actor; names the file."""


def save_weights(path: Path, actor: Actor, meta: dict[str, Any]) -> None:
    """``meta`` holds what rebuilds the actor (``radius``, ``hidden``, ``layers``,
    ``recurrent``) and what it was trained for (``dataset``, ``n_robots``); written
    atomically."""
    # Copied to the CPU and made contiguous, so the file is the same whatever device trained it.
    state = {k: v.detach().cpu().contiguous() for k, v in actor.state_dict().items()}
    tmp = path.with_suffix(".tmp")
    torch.save({"meta": dict(meta), "actor": state}, tmp)
    tmp.replace(path)


def build_actor(meta: dict[str, Any], generator: torch.Generator | None = None) -> Actor:
    """The actor ``meta`` describes, freshly initialised (from ``generator``, as training
    initialises it)."""
    return Actor(input_size(int(meta["radius"])), int(meta["hidden"]), int(meta["layers"]),
                 bool(meta["recurrent"]), generator,
                 sector_head=bool(meta.get("sector_head", False)))  # fmt: skip


def load_weights(path: Path) -> tuple[dict[str, Any], Actor]:
    """The metadata and the actor (in evaluation mode) of a weights file."""
    if not path.is_file():
        raise WeightsError(f"{path}: missing")
    try:
        blob = torch.load(path, weights_only=True, map_location="cpu")
        meta, state = blob["meta"], blob["actor"]
        actor = build_actor(meta)
        actor.load_state_dict(state)
    except (RuntimeError, KeyError, TypeError, ValueError, EOFError, pickle.UnpicklingError) as exc:
        raise WeightsError(f"{path}: not a MAPPO weights file ({exc})") from None
    return meta, actor.eval()
