"""MRE-Bench: decentralized multi-robot exploration under frozen, seeded, identical conditions.

One subpackage per layer, lowest first; each imports only its own and lower layers
(``docs/architecture.md``, enforced by ``tests/test_architecture.py``):

``api`` the public interface a submission imports; ``sim`` the simulator; ``render`` figures and
``dataset`` frozen datasets; ``envs`` the PettingZoo environment and ``harness`` running and
trusting submissions; ``scoring``; ``leaderboard``; ``dme_drl`` the learned baseline's training;
``perf`` speed measurements; ``cli`` the ``mre-bench`` command line. ``benchmark.policy``,
``.planning``, ``.protocol`` and ``.geometry`` are deprecated aliases of
``benchmark.api``'s modules.
"""

from pathlib import Path

PACKAGE_ROOT = Path(__file__).resolve().parents[1]
"""The folder holding this package: the repository root in a checkout (baselines/, datasets/,
submissions/ beside it)."""
