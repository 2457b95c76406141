"""The generator an environment draws its episodes from, as Gymnasium's ``Env`` keeps it: a
mixin for :class:`~benchmark.envs.exploration.ExplorationEnv` (PettingZoo's ``ParallelEnv``
has no ``np_random`` of its own)."""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding


class EpisodeGenerator:
    """``np_random``, seeded from OS entropy on first use unless :meth:`seed_generator` seeded
    it; ``np_random_seed``, its seed (-1 if a generator was set directly)."""

    _np_random: np.random.Generator | None = None
    _np_random_seed: int | None = None

    def seed_generator(self, seed: int | np.integer) -> None:
        # default_rng(seed) is exactly the generator reset(seed) has always drawn from.
        self._np_random = np.random.default_rng(seed)
        self._np_random_seed = int(seed) if isinstance(seed, int | np.integer) else -1

    @property
    def np_random(self) -> np.random.Generator:
        """The generator that draws episodes (as Gymnasium's ``Env.np_random``)."""
        if self._np_random is None:
            self._np_random, self._np_random_seed = seeding.np_random()
        return self._np_random

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        self._np_random, self._np_random_seed = value, -1

    @property
    def np_random_seed(self) -> int:
        """The seed of ``np_random`` (-1 if a generator was set directly)."""
        if self._np_random_seed is None:
            self.np_random  # noqa: B018  (draws the seed, as Gymnasium does)
        assert self._np_random_seed is not None
        return self._np_random_seed
