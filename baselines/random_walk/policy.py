"""Random walk: a floor for every other method.

Each step the robot moves to one of the neighbours its own map knows to be free, uniformly at
random from its own generator; with none known it picks any of the 8 moves.
"""

from __future__ import annotations

from functools import cache

from benchmark.api.policy import Action, Observation, RobotContext
from benchmark.api.protocol import MOVES

_BATCH = 512
_FREE = 0


@cache
def _neighbours(shape: tuple[int, int]) -> list[list[tuple[int, int]]]:
    """Each cell's in-map neighbours as (move, flat index), computed once per map shape."""
    h, w = shape
    return [
        [
            (m, (r + dr) * w + c + dc)
            for m, (dr, dc) in enumerate(MOVES)
            if m and 0 <= r + dr < h and 0 <= c + dc < w
        ]
        for r in range(h)
        for c in range(w)
    ]


class RandomWalk:
    def __init__(self, ctx: RobotContext) -> None:
        self.rng = ctx.rng
        self.w = ctx.shape[1]
        self.neighbours = _neighbours(ctx.shape)
        self.draws: list[float] = []
        self.i = 0

    def _uniform(self) -> float:
        # Drawn in batches: one generator call per step costs more than the rest of this policy.
        if self.i == len(self.draws):
            self.draws, self.i = self.rng.random(_BATCH).tolist(), 0
        self.i += 1
        return self.draws[self.i - 1]

    def act(self, obs: Observation) -> Action:
        r, c = obs.position
        cells = obs.local_map.tobytes()  # int8 cells as bytes: fast to index from Python
        known_free = [m for m, k in self.neighbours[r * self.w + c] if cells[k] == _FREE]
        options = known_free or list(range(1, 9))
        return Action(move=options[int(self._uniform() * len(options))])


def make_policy(ctx: RobotContext) -> RandomWalk:
    return RandomWalk(ctx)
