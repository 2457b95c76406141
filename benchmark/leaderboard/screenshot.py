"""A screenshot of a built site's index (``mre-bench leaderboard build --screenshot FILE``), and
the record of what it shows, so that a test can tell when the picture no longer matches.

The picture is taken by headless Chromium at 1,280 x 1,500 px. Beside it, ``FILE.inputs`` lists
the sha256 of everything the index's first screen is made from: the scores file and every
template and static file of the site. :func:`stale` recomputes them; a changed scores file or
template makes the screenshot stale until it is taken again. (Chromium's rendering differs
between versions and fonts, so the picture itself is not compared.)
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import tempfile
from pathlib import Path

from benchmark.leaderboard.builder import LeaderboardError
from benchmark.leaderboard.pages import STATIC, TEMPLATES

WINDOW = "1280,1500"
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--hide-scrollbars")  # fmt: skip


class ScreenshotError(LeaderboardError):
    """No screenshot: no Chromium on PATH, or it failed."""


def inputs_file(png: Path) -> Path:
    return png.with_name(png.name + ".inputs")


def inputs(scores: Path) -> list[str]:
    """``<sha256>  <name>`` of the scores file and each template and static file."""
    files = [("scores.json", scores)]
    files += [(f"templates/{p.name}", p) for p in sorted(TEMPLATES.iterdir()) if p.is_file()]
    files += [(f"static/{p.name}", p) for p in sorted(STATIC.iterdir()) if p.is_file()]
    return [f"{hashlib.sha256(p.read_bytes()).hexdigest()}  {name}" for name, p in files]


def stale(png: Path, scores: Path) -> list[str]:
    """The inputs that changed since ``png`` was taken (every one if it has no record)."""
    record = inputs_file(png)
    now = inputs(scores)
    if not png.is_file() or not record.is_file():
        return now
    then = set(record.read_text(encoding="utf-8").splitlines())
    return [line for line in now if line not in then]


def take(index: Path, png: Path, scores: Path) -> Path:
    """Screenshot the built ``index`` into ``png`` and record its inputs beside it."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        raise ScreenshotError("--screenshot needs Chromium on PATH (apt-get install chromium)")
    with tempfile.TemporaryDirectory() as profile:
        shot = f"--screenshot={png.resolve()}"
        args = [chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", shot,
                f"--window-size={WINDOW}", index.as_uri()]  # fmt: skip
        done = subprocess.run(args, capture_output=True, text=True, timeout=120, check=False)
    if done.returncode != 0 or not png.is_file():
        raise ScreenshotError(f"{chromium} could not take the screenshot: {done.stderr[-400:]}")
    inputs_file(png).write_text("\n".join(inputs(scores)) + "\n", encoding="utf-8")
    return png
