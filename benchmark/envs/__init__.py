"""The simulator as environments for MARL libraries (PettingZoo's ``ParallelEnv``).

Built on the simulator and the datasets; used by learned methods (``benchmark.dme_drl`` trains
on it) and by anyone training with their own library. Never imported by the harness or scoring.
"""

from benchmark.envs.exploration import ExplorationEnv

__all__ = ["ExplorationEnv"]
