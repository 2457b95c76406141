"""Deprecated alias of :mod:`benchmark.api.policy`, kept so that submissions written against
the 0.1 layout keep working; import from ``benchmark.api`` instead. Removed in 1.0."""

import warnings

from benchmark.api.policy import *  # noqa: F403
from benchmark.api.policy import __all__ as __all__

warnings.warn(
    "benchmark.policy is deprecated: import from benchmark.api (or benchmark.api.policy)",
    DeprecationWarning,
    stacklevel=2,
)
