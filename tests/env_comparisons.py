"""Comparing what a wrapper of the batched environment hands out with what the ParallelEnv
does: nested dicts of arrays, key for key, shape, dtype and value."""

from __future__ import annotations

from typing import Any

import numpy as np


def assert_same(ours: Any, theirs: Any, where: str, dtype: bool = True) -> None:
    """``ours`` equals ``theirs`` (dicts key for key, arrays in shape, value and, with
    ``dtype``, dtype); ``where`` names the place in the failure."""
    if isinstance(theirs, dict):
        assert set(ours) == set(theirs), where
        for key in theirs:
            assert_same(ours[key], theirs[key], f"{where}/{key}", dtype)
        return
    a, b = np.asarray(ours), np.asarray(theirs)
    assert a.shape == b.shape and np.array_equal(a, b), where
    assert not dtype or a.dtype == b.dtype, f"{where}: {a.dtype} against {b.dtype}"
