"""The simulator as environments for MARL libraries (PettingZoo's ``ParallelEnv`` and AEC).

Built on the simulator and the datasets (and the renderer, for ``render()``); used by learned
methods (``benchmark.dme_drl`` trains on it) and by anyone training with their own library.
Never imported by the harness or scoring. ``mre_exploration_v1`` is the versioned module with
PettingZoo's ``parallel_env()`` and ``env()``, also importable from here (``docs/env.md``).
"""

from benchmark.envs import mre_exploration_v1
from benchmark.envs.exploration import ExplorationEnv
from benchmark.envs.mre_exploration_v1 import env, parallel_env

__all__ = ["ExplorationEnv", "env", "mre_exploration_v1", "parallel_env"]
