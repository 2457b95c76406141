"""The benchmark's metrics of a finished episode, as the environment's infos carry them.

Every step's infos hold the same keys, :data:`EPISODE_INFO_KEYS`, each a float: -1 on every
step but the one an episode ends on (terminated or truncated), where they hold
:func:`~benchmark.sim.metrics.episode_metrics` of the world's trajectory. Libraries that build
their specs from the first step's infos (TorchRL, BenchMARL) then see fixed keys and shapes, and
a learning curve can plot the benchmark's own score from the steps that end an episode (their
done flags, or ``episode_steps >= 0``). -1, not NaN: no metric is negative, so it cannot pass
for a value, and it equals itself, as PettingZoo's ``parallel_seed_test`` asks of infos.
"""

from __future__ import annotations

from types import MappingProxyType

from benchmark.api.protocol import Rules
from benchmark.sim.metrics import episode_metrics
from benchmark.sim.trajectory import Trajectory

EPISODE_INFO_KEYS = (
    "episode_steps",
    "episode_distance",
    "episode_local_interactions",
    "episode_objective",
    "episode_completed",
    "episode_coverage",
)
"""The infos' metric keys: ``episode_`` and a field of
:class:`~benchmark.sim.metrics.EpisodeMetrics` (``completed`` as 1.0 or 0.0)."""

NOT_ENDED = -1.0
EMPTY_EPISODE_INFO = MappingProxyType(dict.fromkeys(EPISODE_INFO_KEYS, NOT_ENDED))
"""The metric keys on a step that ends no episode (and at reset): all -1."""


def episode_info(trajectory: Trajectory, rules: Rules) -> dict[str, float]:
    """The metric keys of an episode that ended with ``trajectory``, played under ``rules``.
    ``episode_steps`` is the steps played: the benchmark's score of a completed episode."""
    m = episode_metrics(trajectory, rules)
    return {
        "episode_steps": float(m.steps),
        "episode_distance": m.distance,
        "episode_local_interactions": float(m.local_interactions),
        "episode_objective": m.objective,
        "episode_completed": float(m.completed),
        "episode_coverage": m.coverage,
    }
