"""Deprecated alias of :mod:`benchmark.api.geometry`, kept so that submissions written against
the 0.1 layout keep working; import from ``benchmark.api`` instead. Removed in 1.0."""

import warnings

from benchmark.api.geometry import *  # noqa: F403
from benchmark.api.geometry import __all__ as __all__

warnings.warn(
    "benchmark.geometry is deprecated: import from benchmark.api (or benchmark.api.geometry)",
    DeprecationWarning,
    stacklevel=2,
)
