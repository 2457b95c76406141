"""Settings every test process needs: the suite runs on pytest-xdist workers (``-n auto --dist
loadfile``, ``pyproject.toml``), and a worker must see the environment a serial run sees.

Inputs that several test files need and that take seconds to make (the baselines' full-protocol
records, the leaderboard site) are made once per run, by whichever worker asks first:
``shared_inputs.py``.
"""

from __future__ import annotations

import os

from benchmark.numerics import pin_cpu_numerics

# xdist's workers start with COLUMNS=80 in their environment, where a plain `pytest` has none.
# rich fixes a console's width when it is created with COLUMNS set, so the CLI's module-level
# consoles would wrap at 80 columns whatever width a test's CliRunner asks for, and a temporary
# path (longer under a worker's own folder) would break across lines. Without COLUMNS, the
# consoles read it at each print, as in a serial run.
if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ.pop("COLUMNS", None)

# The CPU code path every mre-bench process runs on, set before any test imports torch, so that
# the tests train and play on the path the command line and the committed records use.
pin_cpu_numerics()
