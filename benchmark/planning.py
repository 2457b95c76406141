"""Deprecated alias of :mod:`benchmark.api.planning`, kept so that submissions written against
the 0.1 layout keep working; import from ``benchmark.api`` instead. Removed in 1.0."""

from benchmark.api.planning import *  # noqa: F403
from benchmark.api.planning import __all__ as __all__
