"""Every bundled baseline passes the conformance check, sandboxed.

Apart from tests/test_conformance.py so that the test runner's workers (one file each) share
the two files' minutes. The learned baselines are checked as the pull-request check checks a
submission (``untrusted``: no one-process comparison, which would start PyTorch and the whole
simulator in one more sandbox); the others in the default mode, which a contributor runs.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmark import PACKAGE_ROOT
from benchmark.harness.conformance import ITEMS, check_submission
from benchmark.harness.submission import MANIFEST_NAME

BASELINES = sorted(p.parent for p in (PACKAGE_ROOT / "baselines").glob(f"*/{MANIFEST_NAME}"))
LEARNED = {"dme_drl", "mappo"}


def test_the_check_finds_the_bundled_baselines() -> None:
    assert {"nearest_frontier", "random_walk", "planning"} | LEARNED <= {p.name for p in BASELINES}


@pytest.mark.slow
@pytest.mark.parametrize("folder", BASELINES, ids=[p.name for p in BASELINES])
def test_every_bundled_baseline_passes_the_check(folder: Path) -> None:
    report = check_submission(folder, untrusted=folder.name in LEARNED)
    assert report.ok, report.failures
    assert [item.name for item in report.items] == list(ITEMS)
