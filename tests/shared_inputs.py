"""Inputs made once per test run and shared by every test file and xdist worker that needs them.

Each xdist worker is its own process with its own temporary folder, so a session-scoped fixture
would make its input once per worker. :func:`made_once` builds it in the run's temporary folder
instead, under a lock: the first process to ask builds it, any other waits and reuses it.
"""

from __future__ import annotations

import fcntl
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from benchmark import PACKAGE_ROOT
from benchmark.dataset import load_dataset
from benchmark.harness.runner import default_options, run_submission

REFERENCE_BASELINES = ("nearest_frontier", "random_walk")
"""The baselines of :func:`baseline_records`: the reference, and the one it must beat."""


def run_root(factory: pytest.TempPathFactory) -> Path:
    """The temporary folder of the whole run: the parent of a worker's own folder under xdist."""
    base = factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def made_once(factory: pytest.TempPathFactory, name: str, make: Callable[[Path], None]) -> Path:
    """The folder ``name`` in the run's temporary folder, filled by ``make(folder)`` once a run.

    A folder that ``make`` left half-written (it raised) is emptied and built again by the next
    test to ask, so that every test needing the input fails with the error, not on leftovers.
    Tests read the folder and never write into it (they copy it first).
    """
    root = run_root(factory)
    folder, done = root / name, root / f"{name}.complete"  # done: written once the folder is whole
    with (root / f"{name}.lock").open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.is_file():
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            make(folder)
            done.touch()
    return folder


def _play_reference_baselines(root: Path) -> None:
    options = default_options(load_dataset("usar-v1"))
    for name in REFERENCE_BASELINES:
        out = root / name / "runs" / "usar-v1-test"
        run_submission(PACKAGE_ROOT / "baselines" / name, options, out, workers=2)


def baseline_records(factory: pytest.TempPathFactory) -> Path:
    """A submissions-like tree of :data:`REFERENCE_BASELINES`' full usar-v1 test records
    (``<name>/runs/usar-v1-test/``), played once a run."""
    return made_once(factory, "baseline-records", _play_reference_baselines)
