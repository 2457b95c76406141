"""Deprecated alias of :mod:`benchmark.api.planning`, kept so that submissions written against
MRE-Bench 1.x keep working; import from ``benchmark.api`` instead. Removed in 2.0."""

from benchmark.api.planning import *  # noqa: F403
from benchmark.api.planning import __all__ as __all__
