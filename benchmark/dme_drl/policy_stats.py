"""How decided a training run's actors are at each checkpoint, and how far their choices move.

MADDPG here explores only through the actor itself: a learning robot takes the argmax of its
logits plus Gumbel noise at temperature 1, which is a draw from the softmax over the allowed
directions. So ``1 - top`` (the mean probability left outside the most likely direction) is the
share of decisions on which the run still tries something else, and an actor whose entropy
collapses stops feeding its replay buffer anything but its own choices.

The decisions measured are a fixed, seeded sample of those in the run's last replay buffer
(``checkpoint/replay.npz``, the latest episodes' experience), the same sample for every
checkpoint's actors (``snapshots/``), so the figures of one run compare across its checkpoints;
two runs' samples differ, as their experience does.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from benchmark.dme_drl.model import Actor, masked
from benchmark.dme_drl.weights import WeightsError, load_weights
from benchmark.learning.selection import SELECTION_NAME, SNAPSHOTS, best, read_selection

REPLAY = Path("checkpoint") / "replay.npz"


class PolicyStatsError(Exception):
    """A run folder without snapshots or a readable replay buffer; the message names the file."""


@dataclass(frozen=True)
class Decisions:
    """Per robot, the sampled decisions' inputs: frames int8[D, HISTORY, H, W], extras, mask."""

    frames: list[np.ndarray]
    extras: list[np.ndarray]
    mask: list[np.ndarray]


@dataclass(frozen=True)
class CheckpointPolicy:
    episode: int
    entropy: float
    """Mean entropy (nats) of the direction distribution; ln 8 = 2.08 at most."""
    top: float
    """Mean probability of the most likely direction."""
    agree: float
    """Share of decisions whose most likely direction is the reference checkpoint's."""


def sample_decisions(folder: Path, samples: int, rng: np.random.Generator) -> Decisions:
    """Up to ``samples`` transitions of the last replay buffer, each robot's decided ones."""
    path = folder / REPLAY
    if not path.is_file():
        raise PolicyStatsError(f"{folder}: no {REPLAY.as_posix()} (not a training run folder)")
    try:
        with np.load(path) as data:
            size = int(data["size"])
            index = np.sort(rng.choice(size, min(samples, size), replace=False))
            decided = data["decided"][index]
            fields = {name: data[name][index] for name in ("frames", "extras", "mask")}
    except (KeyError, ValueError, OSError, zipfile.BadZipFile) as exc:
        raise PolicyStatsError(f"{path}: not a replay buffer ({exc})") from None
    robots = range(decided.shape[1])
    return Decisions(*([f[decided[:, i], i] for i in robots] for f in fields.values()))


def _probabilities(actors: list[Actor], decisions: Decisions) -> list[np.ndarray]:
    """Per robot, float[D, 8]: its actor's distribution over the allowed directions."""
    out = []
    with torch.no_grad():
        for a, f, e, m in zip(actors, decisions.frames, decisions.extras, decisions.mask,
                              strict=True):  # fmt: skip
            if len(f) == 0:  # a robot that decided nowhere in the sample
                out.append(np.zeros((0, m.shape[-1]), dtype=np.float32))
                continue
            logits = masked(a(torch.from_numpy(f), torch.from_numpy(e)), torch.from_numpy(m))
            out.append(torch.softmax(logits, dim=-1).numpy())
    return out


def snapshot_episodes(folder: Path) -> list[int]:
    episodes = sorted(int(p.stem.split("-")[1]) for p in (folder / SNAPSHOTS).glob("episode-*.pt"))
    if not episodes:
        raise PolicyStatsError(f"{folder}: no {SNAPSHOTS}/episode-*.pt (a run with select = true)")
    return episodes


def reference_episode(folder: Path, episodes: list[int]) -> int:
    """The selected checkpoint (``selection.csv``'s rule), else the last snapshot."""
    log = folder / SELECTION_NAME
    return best(read_selection(log)).episode if log.is_file() else episodes[-1]


def policy_stats(folder: Path, samples: int, seed: int,
                 reference: int | None = None) -> list[CheckpointPolicy]:  # fmt: skip
    """One row per snapshot of ``folder``, agreement measured against ``reference``'s actors."""
    episodes = snapshot_episodes(folder)
    reference = reference_episode(folder, episodes) if reference is None else reference
    if reference not in episodes:
        raise PolicyStatsError(f"{folder}: no snapshot of episode {reference} (has {episodes})")
    decisions = sample_decisions(folder, samples, np.random.default_rng(seed))
    probs = {}
    for episode in episodes:
        path = folder / SNAPSHOTS / f"episode-{episode:05d}.pt"
        try:
            probs[episode] = _probabilities(load_weights(path)[1], decisions)
        except (WeightsError, RuntimeError, ValueError) as exc:
            raise PolicyStatsError(f"{path}: does not play the replay buffer's decisions "
                                   f"({exc})") from None  # fmt: skip
    choice = [p.argmax(-1) for p in probs[reference]]
    rows = []
    for episode, p in probs.items():
        every = np.concatenate(p)
        entropy = -(every * np.log(np.clip(every, 1e-12, 1.0))).sum(-1)
        agree = np.concatenate([q.argmax(-1) == c for q, c in zip(p, choice, strict=True)])
        rows.append(CheckpointPolicy(episode, float(entropy.mean()),
                                     float(every.max(-1).mean()), float(agree.mean())))  # fmt: skip
    return rows
