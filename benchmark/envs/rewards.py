"""The environment's rewards, by name: what each robot earns for a step (``docs/env.md``).

``"thesis"`` is DME-DRL's: ``w_new * (cells its own map newly knows) - w_dist * (distance)``,
with the thesis' 0.02 and 1. A move then has to reveal 50 cells to pay, which a 20x20 map's
sensor never does, so standing still is the best policy under it (issue 14 measured it).

``"explore"`` (the default) counts what the benchmark scores, explorable cells, one for one:
``(explorable cells its own map newly knows) - w_dist * (distance) - w_time``, with
``w_dist = w_time = 0.1``. A cell moved costs a tenth of a cell learned, so any path that
reveals a cell every ten cells moved pays, and of two paths that reveal as much the shorter
wins; every step costs each robot a tenth of a cell, so finishing the map sooner pays (300
steps cost 30 cells, under a tenth of a usar-v1 map's 400 explorable cells), and standing
still is never free. ``"explore-team"`` gives every robot the team's share of the same:
(explorable cells the team's union map newly knows - w_dist * the team's distance - N *
w_time) / N, so a cell counts once however many robots learn it (no reward for learning from a
teammate) and the robots' returns sum to the team's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

DEFAULT_REWARD = "explore"


@dataclass(slots=True)
class StepChange:
    """What changed in one step, by robot (lists, as the environment counts them)."""

    known_before: list[int]
    known: list[int]
    """Cells each robot's own map knows (obstacles and free, explorable or not)."""
    explorable_before: list[int]
    explorable: list[int]
    """Explorable cells each robot's own map knows."""
    team_before: int
    team: int
    """Explorable cells the team's union map knows (the benchmark's coverage, in cells)."""
    moved: list[float]
    """Distance each robot moved: 0, 1 (cardinal) or sqrt 2 (diagonal)."""


class Reward(Protocol):
    @property
    def name(self) -> str:
        """The reward's name in :data:`REWARDS` (and in the docs' table)."""
        ...

    def __call__(self, change: StepChange) -> list[float]:
        """Each robot's reward for the step."""
        ...


@dataclass(frozen=True)
class Thesis:
    """``w_new * (cells its own map newly knows) - w_dist * distance``, for each robot."""

    w_new: float = 0.02
    w_dist: float = 1.0

    @property
    def name(self) -> str:
        return "thesis"

    def __call__(self, change: StepChange) -> list[float]:
        w_new, w_dist, known, before = self.w_new, self.w_dist, change.known, change.known_before
        return [
            float(w_new * (known[i] - before[i]) - w_dist * moved)
            for i, moved in enumerate(change.moved)
        ]


@dataclass(frozen=True)
class Explore:
    """New explorable cells, less ``w_dist`` a cell moved and ``w_time`` a step: each robot its
    own map's (``team=False``) or each the team's share of the union map's (``team=True``)."""

    w_dist: float = 0.1
    w_time: float = 0.1
    team: bool = False

    @property
    def name(self) -> str:
        return "explore-team" if self.team else "explore"

    def __call__(self, change: StepChange) -> list[float]:
        w_dist, w_time, moved = self.w_dist, self.w_time, change.moved
        if self.team:
            n = len(moved)
            share = (change.team - change.team_before - w_dist * sum(moved) - n * w_time) / n
            return [float(share)] * n
        new, before = change.explorable, change.explorable_before
        return [float(new[i] - before[i] - w_dist * d - w_time) for i, d in enumerate(moved)]


REWARDS: dict[str, Reward] = {r.name: r for r in (Explore(), Explore(team=True), Thesis())}
"""The named rewards, the default first."""


def make_reward(
    reward: str | Reward | None, w_new: float | None = None, w_dist: float | None = None
) -> Reward:
    """The reward a name (or a reward object) stands for. ``w_new`` and ``w_dist`` are the
    thesis reward's weights: given without a reward, they mean the thesis reward (as before
    there were named rewards); given with another reward, they are an error."""
    weights = {k: v for k, v in (("w_new", w_new), ("w_dist", w_dist)) if v is not None}
    if reward is None:
        reward = "thesis" if weights else DEFAULT_REWARD
    if isinstance(reward, str):
        if reward not in REWARDS:
            raise ValueError(f"reward {reward!r} is not one of {sorted(REWARDS)}")
        reward = REWARDS[reward]
    if weights:
        if not isinstance(reward, Thesis):
            raise ValueError(
                f"{sorted(weights)} weigh the thesis reward, not reward {reward.name!r}; "
                "pass reward='thesis' or a reward object with its own weights"
            )
        reward = Thesis(w_new=weights.get("w_new", reward.w_new),
                        w_dist=weights.get("w_dist", reward.w_dist))  # fmt: skip
    return reward
