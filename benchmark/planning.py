"""Deprecated alias of :mod:`benchmark.api.planning`, kept so that submissions written against
the 0.1 layout keep working; import from ``benchmark.api`` instead. Removed in 1.0."""

import warnings

from benchmark.api.planning import *  # noqa: F403
from benchmark.api.planning import __all__ as __all__

warnings.warn(
    "benchmark.planning is deprecated: import from benchmark.api (or benchmark.api.planning)",
    DeprecationWarning,
    stacklevel=2,
)
