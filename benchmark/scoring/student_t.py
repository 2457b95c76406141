"""Quantiles of Student's t distribution, for the run component of an interval over a few
training runs (:mod:`benchmark.scoring.seeds`).

Computed here rather than taken from a statistics package (the install has none): the
distribution function is the integral of the density from 0, by Simpson's rule on a fine grid,
and the quantile is found by Newton's method from 0, which approaches it from below because the
distribution function is concave to the right of 0. Degrees of freedom need not be whole
numbers (Welch-Satterthwaite gives fractional ones); infinite ones give the normal quantile.
"""

from __future__ import annotations

import functools
import math
from statistics import NormalDist

import numpy as np

_GRID = 4000
"""Simpson intervals per integral: the quantiles are then exact to about 1e-9."""
_NORMAL_BEYOND = 1e6
"""Degrees of freedom past which the normal quantile is used: it is within 1e-6 of t's there,
and the log-gamma difference of the density's constant would lose its digits."""


def _density(x: np.ndarray, df: float) -> np.ndarray:
    log_norm = math.lgamma((df + 1) / 2) - math.lgamma(df / 2) - 0.5 * math.log(df * math.pi)
    return np.exp(log_norm - (df + 1) / 2 * np.log1p(x * x / df))


def _cdf_above_half(x: float, df: float) -> float:
    """P(T <= x) for x >= 0: one half plus the density's integral over [0, x]."""
    f = _density(np.linspace(0.0, x, _GRID + 1), df)
    odd, even = f[1:-1:2].sum(), f[2:-1:2].sum()
    return float(0.5 + x / _GRID / 3 * (f[0] + 4 * odd + 2 * even + f[-1]))


@functools.lru_cache(maxsize=1024)  # scoring asks for the same few (p, df) thousands of times
def t_quantile(p: float, df: float) -> float:
    """The ``p`` quantile of Student's t with ``df`` degrees of freedom (``df > 0``, possibly
    fractional; ``math.inf``: the standard normal's)."""
    if not 0 < p < 1:
        raise ValueError(f"a quantile's probability lies in (0, 1), got {p}")
    if not df > 0:
        raise ValueError(f"degrees of freedom must be positive, got {df}")
    if df > _NORMAL_BEYOND:
        return NormalDist().inv_cdf(p)
    if p < 0.5:
        return -t_quantile(1 - p, df)
    x = 0.0
    for _ in range(100):
        step = (p - _cdf_above_half(x, df)) / float(_density(np.array(x), df))
        x += step
        if step < 1e-12 * max(1.0, x):
            break
    return x
