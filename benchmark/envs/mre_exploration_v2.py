"""``mre_exploration_v2``: the environment with the ``score`` reward by default (issue 27), the
PettingZoo way: ``parallel_env(**kwargs)`` is an
:class:`~benchmark.envs.exploration.ExplorationEnv` as its constructor makes it, ``env(**kwargs)``
the same in PettingZoo's AEC form. What changed from v1: the default reward only (the rules,
observations and actions of an episode are v1's). The package's ``parallel_env`` and ``env`` are
this module's.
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
