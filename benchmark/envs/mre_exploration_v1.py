"""``mre_exploration_v1``: the environment under its versioned name, the PettingZoo way.

``parallel_env(**kwargs)`` is an :class:`~benchmark.envs.exploration.ExplorationEnv` (every
keyword its constructor's); ``env(**kwargs)`` is the same environment in PettingZoo's AEC form,
through PettingZoo's own parallel-to-AEC conversion. A change of what an episode is (rules,
observations, rewards by default) ships as ``mre_exploration_v2``, this module left as it is.
"""

from __future__ import annotations

from typing import Any

from pettingzoo import AECEnv
from pettingzoo.utils.conversions import parallel_to_aec

from benchmark.envs.exploration import ExplorationEnv

metadata = ExplorationEnv.metadata


def parallel_env(**kwargs: Any) -> ExplorationEnv:
    return ExplorationEnv(**kwargs)


def env(**kwargs: Any) -> AECEnv:
    return parallel_to_aec(parallel_env(**kwargs))
