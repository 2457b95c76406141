"""Deprecated alias of :mod:`benchmark.api.protocol`, kept so that submissions written against
the 0.1 layout keep working; import from ``benchmark.api`` instead. Removed in 1.0."""

import warnings

from benchmark.api.protocol import *  # noqa: F403
from benchmark.api.protocol import __all__ as __all__

warnings.warn(
    "benchmark.protocol is deprecated: import from benchmark.api (or benchmark.api.protocol)",
    DeprecationWarning,
    stacklevel=2,
)
