"""The environment's rewards, by name: what each robot earns for a step (``docs/env.md``).

Every reward is a function of a :class:`StepChange` whose arrays may carry leading batch
dimensions (K episodes stepped together): per-robot fields are ``[..., N]``, the team's
``[...]``, and a reward returns float64[..., N]. :class:`~benchmark.envs.exploration.ExplorationEnv`
calls the very same functions on one episode's ``[N]`` arrays, so a batched env and it cannot
drift apart.

``"score"`` (the default) is the benchmark's score, which ranks methods by steps to full
coverage: every robot earns ``100 * (explorable cells the team's union map newly knows) /
(explorable cells of the map) - 1`` a step, so an undiscounted return is (coverage gained, in
percent) - (steps played). Coverage gained is the same for every complete play of one episode
(100 % less what placement sees), so the return is minus the benchmark's steps plus a constant:
the same team earns more the sooner it finishes, and so does an idle robot's working. An
episode cut at ``t_max`` earns less than any that completes (it gains under 100 % and plays the
most steps), as the benchmark scores it at ``t_max``.

``"explore"`` counts explorable cells one for one: ``(explorable cells its own map newly knows)
- w_dist * (distance) - w_time``, with ``w_dist = w_time = 0.1``. ``"explore-team"`` gives every
robot the team's share of the same: (explorable cells the team's union map newly knows - w_dist
* the team's distance - N * w_time) / N. Neither pays for speed as measured (``docs/env.md``):
under ``explore`` Nearest Frontier idling 30 % of its steps earns what the whole team earns, and
under ``explore-team`` two working robots and one idle earn more than three working.

``"thesis"`` is DME-DRL's: ``w_new * (cells its own map newly knows) - w_dist * (distance)``,
with the thesis' 0.02 and 1. Its trap: a move has to reveal 50 cells to pay, which a 20x20
map's sensor never does, so standing still is the best policy under it (issue 14 measured it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

DEFAULT_REWARD = "score"


@dataclass(slots=True)
class StepChange:
    """What changed in one step: robots' fields ``[..., N]`` (arrays, or one episode's lists),
    the team's ``[...]`` (arrays, or one episode's numbers), with any leading batch dimensions
    or none."""

    known_before: npt.ArrayLike
    known: npt.ArrayLike
    """Cells each robot's own map knows (obstacles and free, explorable or not)."""
    explorable_before: npt.ArrayLike
    explorable: npt.ArrayLike
    """Explorable cells each robot's own map knows."""
    team_before: int | np.ndarray
    team: int | np.ndarray
    """Explorable cells the team's union map knows (the benchmark's coverage, in cells)."""
    moved: npt.ArrayLike
    """Distance each robot moved: 0, 1 (cardinal) or sqrt 2 (diagonal)."""
    cells: int | np.ndarray
    """Explorable cells of the map, by episode (the denominator of coverage)."""


class Reward(Protocol):
    @property
    def name(self) -> str:
        """The reward's name in :data:`REWARDS` (and in the docs' table)."""
        ...

    def __call__(self, change: StepChange) -> npt.ArrayLike:
        """Each robot's reward for the step: float64[..., N] (a list, for one episode, is
        taken too)."""
        ...


def _by_robot(team: float | np.ndarray, moved: npt.ArrayLike) -> np.ndarray:
    """The team's value ``[...]`` given to each of its robots: float64[..., N] (``moved``'s
    shape)."""
    out = np.empty(np.shape(moved), dtype=np.float64)
    out[...] = np.asarray(team)[..., None]  # a copy of each value, bit for bit
    return out


@dataclass(frozen=True)
class Score:
    """Every robot: ``100 * (explorable cells the team's union map newly knows) / (explorable
    cells of the map) - 1``, so a return is (coverage gained, in percent) - (steps played)."""

    @property
    def name(self) -> str:
        return "score"

    def __call__(self, change: StepChange) -> np.ndarray:
        # Plain arithmetic: one episode's numbers stay Python's (a step's reward costs about a
        # microsecond), a batch's arrays give the same doubles.
        share = 100.0 * (change.team - change.team_before) / change.cells - 1.0
        return _by_robot(share, change.moved)


@dataclass(frozen=True)
class Thesis:
    """``w_new * (cells its own map newly knows) - w_dist * distance``, for each robot: the
    thesis' reward, under which standing still pays best."""

    w_new: float = 0.02
    w_dist: float = 1.0

    @property
    def name(self) -> str:
        return "thesis"

    def __call__(self, change: StepChange) -> np.ndarray:
        new = np.asarray(change.known) - np.asarray(change.known_before)
        return self.w_new * new - self.w_dist * np.asarray(change.moved, dtype=np.float64)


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

    def __call__(self, change: StepChange) -> np.ndarray:
        w_dist, w_time = self.w_dist, self.w_time
        moved = np.asarray(change.moved, dtype=np.float64)
        if self.team:
            n = moved.shape[-1]
            gained = change.team - change.team_before
            share = (gained - w_dist * np.add.reduce(moved, axis=-1) - n * w_time) / n
            return _by_robot(share, moved)
        new = np.asarray(change.explorable) - np.asarray(change.explorable_before)
        return new - w_dist * moved - w_time


REWARDS: dict[str, Reward] = {r.name: r for r in (Score(), Explore(), Explore(team=True), Thesis())}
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
