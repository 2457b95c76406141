"""Deprecated alias of :mod:`benchmark.api.protocol`, kept so that submissions written against
MRE-Bench 1.x keep working; import from ``benchmark.api`` instead. Removed in 2.0."""

from benchmark.api.protocol import *  # noqa: F403
from benchmark.api.protocol import __all__ as __all__
