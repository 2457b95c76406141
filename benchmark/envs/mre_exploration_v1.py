"""``mre_exploration_v1``: the environment under its first versioned name, the PettingZoo way.

``parallel_env(**kwargs)`` is an :class:`~benchmark.envs.exploration.ExplorationEnv` with v1's
default reward, ``explore`` (v2's is ``score``); every keyword is the constructor's, and a
reward (or the thesis weights) given by name is taken as it is. ``env(**kwargs)`` is the same
environment in PettingZoo's AEC form, through PettingZoo's own parallel-to-AEC conversion. v1's
episodes are what they were; it gained only what refused less than before (a masked direction
goes to the nearest open sector unless ``strict=True``, where it was an error) and what its
infos add.
"""

from __future__ import annotations

from typing import Any

from pettingzoo import AECEnv
from pettingzoo.utils.conversions import parallel_to_aec

from benchmark.envs.exploration import ExplorationEnv

NAME = "mre_exploration_v1"
metadata = {**ExplorationEnv.metadata, "name": NAME}


def parallel_env(**kwargs: Any) -> ExplorationEnv:
    if not {"reward", "w_new", "w_dist"} & set(kwargs):
        kwargs["reward"] = "explore"
    env = ExplorationEnv(**kwargs)
    env.metadata = metadata  # type: ignore[misc]  # its own name, on this instance only
    return env


def env(**kwargs: Any) -> AECEnv:
    return parallel_to_aec(parallel_env(**kwargs))
