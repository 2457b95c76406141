"""The simulator as environments for MARL libraries (PettingZoo's ``ParallelEnv`` and AEC).

Built on the simulator and the datasets (and the renderer, for ``render()``); used by learned
methods (``benchmark.dme_drl`` trains on it) and by anyone training with their own library.
Never imported by the harness or scoring. ``mre_exploration_v2`` is the current versioned
module with PettingZoo's ``parallel_env()`` and ``env()``, also importable from here;
``mre_exploration_v1`` keeps v1's default reward (``docs/env.md``).
"""

from benchmark.envs import mre_exploration_v1, mre_exploration_v2
from benchmark.envs.exploration import ExplorationEnv
from benchmark.envs.mre_exploration_v2 import env, parallel_env

__all__ = ["ExplorationEnv", "env", "mre_exploration_v1", "mre_exploration_v2", "parallel_env"]
