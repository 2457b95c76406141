"""Deprecated alias of :mod:`benchmark.api.protocol`, kept so that submissions written against
the 0.1 layout keep working; import from ``benchmark.api`` instead. Removed in 1.0."""

from benchmark.api.protocol import *  # noqa: F403
from benchmark.api.protocol import __all__ as __all__
