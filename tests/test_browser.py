"""The leaderboard in a real browser: headless Chromium opens the site from disk.

Chromium is run as a plain command (``--screenshot``, ``--dump-dom``), with no driver library. A
page's console is read from Chromium's own log on stderr (``--enable-logging=stderr --v=0``):
every message a page logs, whatever its level (an uncaught exception, a Content Security Policy
violation such as an inline script, a ``console.error``), is written there as a line holding
``:CONSOLE`` and the page's address. The site logs nothing of its own, so any such line from one
of its pages is a failure. On top of that, ``static/sort.js`` marks ``<html>`` with
``data-sortable="ready"`` as its last act, so a script that stopped half-way shows in the DOM.

Without ``chromium`` on PATH the tests are skipped, unless the ``CI`` environment variable is set:
there they fail. ``MRE_SAVE_SCREENSHOT=1`` copies the screenshot of the index to
``docs/leaderboard.png``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from test_leaderboard import Page, built_site, site_inputs

from benchmark.leaderboard import build_from_scores
from benchmark.leaderboard.builder import method_page, slug
from benchmark.leaderboard.text import track_page
from benchmark.scoring.scores import Scores, read_scores

pytestmark = pytest.mark.slow  # each page opened in a real browser: seconds a page

ROOT = Path(__file__).resolve().parents[1]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--hide-scrollbars",
    "--enable-logging=stderr",
    "--v=0",
)


@pytest.fixture(scope="module")
def chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("CI is set but chromium is not on PATH: apt-get install -y chromium")
        pytest.skip("chromium is not on PATH (apt-get install -y chromium); set CI to require it")
    return exe


def open_page(chromium: str, profile: Path, url: str, *args: str) -> subprocess.CompletedProcess:
    """Run Chromium once on ``url``; fails the test on a non-zero exit or a console message."""
    profile.mkdir(parents=True, exist_ok=True)
    result = subprocess.run(
        [chromium, *FLAGS, f"--user-data-dir={profile}", *args, url],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    console = [line for line in result.stderr.splitlines() if ":CONSOLE" in line]
    assert not console, "the page logged to its console:\n" + "\n".join(console)
    return result


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return built_site(tmp_path_factory).parent


@pytest.fixture(scope="module")
def scores(tmp_path_factory: pytest.TempPathFactory) -> Scores:
    return read_scores(site_inputs(tmp_path_factory)[0])


def test_index_renders_to_a_screenshot(chromium: str, site: Path, tmp_path: Path) -> None:
    shot = tmp_path / "index.png"
    open_page(chromium, tmp_path / "profile", (site / "index.html").as_uri(),
              f"--screenshot={shot}", "--window-size=1400,1800")  # fmt: skip
    data = shot.read_bytes()
    assert data[:8] == PNG_SIGNATURE and len(data) > 50_000  # tables, text and figures


def test_pages_load_with_their_script_and_every_row_and_figure(
    chromium: str, site: Path, scores: Scores, tmp_path: Path
) -> None:
    track = site / track_page("usar-v1")
    result = open_page(chromium, tmp_path / "profile", track.as_uri(), "--dump-dom")
    dom = Page(result.stdout)
    html = next(a for tag, a in dom.elements if tag == "html")
    assert html.get("data-sortable") == "ready", "sort.js did not run to its end"
    assert len(dom.tables) == len(scores.rankings)
    for ranking in scores.rankings:
        rows = dom.tables[f"{slug(ranking.dataset)}--{slug(ranking.condition)}"]
        assert [row["method"] for row in rows] == [r.name for r in ranking.rows]
    images = [a["src"] for tag, a in dom.elements if tag == "img"]
    expected = sorted(
        p.relative_to(site).as_posix() for p in (site / "plots").glob("usar-v1-*.svg")
    )
    assert sorted(images) == expected
    for page in ("index.html", "protocol.html", *(method_page(e.name) for e in scores.entries)):
        open_page(chromium, tmp_path / "profile", (site / page).as_uri(), "--dump-dom")


def three_methods(scores: Scores) -> Scores:
    """The scores with a third method whose distance is the lowest, so that sorting by distance
    gives an order other than the ranking's."""
    walk = next(e for e in scores.entries if e.name == "random_walk")
    conditions = []
    for cond in walk.conditions:
        d = cond.metrics["distance"]
        low = d.model_copy(update={"estimate": d.estimate.model_copy(
            update={"mean": 10.0, "low": 9.0, "high": 11.0})})  # fmt: skip
        conditions.append(cond.model_copy(update={"metrics": {**cond.metrics, "distance": low}}))
    short = walk.model_copy(update={"name": "short_walk", "conditions": conditions})
    rankings = []
    for ranking in scores.rankings:
        extra = ranking.rows[-1].model_copy(
            update={"name": "short_walk", "tied_with_previous": True}
        )
        rankings.append(ranking.model_copy(update={"rows": [*ranking.rows, extra]}))
    return scores.model_copy(update={"entries": [*scores.entries, short], "rankings": rankings})


HARNESS = """
(function () {
  "use strict";
  var table = document.querySelector("table[data-sortable]");
  function order() {
    return Array.prototype.map.call(table.tBodies[0].rows, function (row) {
      return row.getAttribute("data-method");
    });
  }
  function click(key) {
    table.querySelector('th[data-key="' + key + '"] a').click();
    var th = table.querySelector('th[data-key="' + key + '"]');
    return {order: order(), aria: th.getAttribute("aria-sort")};
  }
  var out = {initial: order()};
  out.distance = click("distance");
  out.distanceAgain = click("distance");
  out.objective = click("objective");
  out.rank = click("rank");
  out.page = window.location.pathname.split("/").pop();
  var pre = document.createElement("pre");
  pre.id = "harness-result";
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
})();
"""


def test_clicking_a_header_sorts_the_table(chromium: str, scores: Scores, tmp_path: Path) -> None:
    scores = three_methods(scores)
    index = build_from_scores(scores, tmp_path / "site", tmp_path, replays_per_method=0)
    (index.parent / "static" / "harness.js").write_text(HARNESS, encoding="utf-8")
    index = index.parent / track_page("usar-v1")  # the rankings are on the track's page
    text = index.read_text(encoding="utf-8")
    tag = '<script src="static/sort.js"></script>'
    assert text.count(tag) == 1
    harness = index.parent / "harness.html"
    harness.write_text(text.replace(tag, tag + '\n<script src="static/harness.js"></script>'),
                       encoding="utf-8")  # fmt: skip
    result = open_page(chromium, tmp_path / "profile", harness.as_uri(), "--dump-dom")
    found = re.search(r'<pre id="harness-result">(.*?)</pre>', result.stdout, flags=re.S)
    assert found, "the harness did not run"
    out = json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    ranking = [r.name for r in scores.rankings[0].rows]
    assert out["page"] == "harness.html"  # the click sorted in place, it did not follow the link
    assert out["initial"] == ranking == ["nearest_frontier", "random_walk", "short_walk"]
    assert out["distance"] == {"order": ["short_walk", "nearest_frontier", "random_walk"],
                               "aria": "ascending"}  # fmt: skip
    assert out["distanceAgain"] == {"order": ["random_walk", "nearest_frontier", "short_walk"],
                                    "aria": "descending"}  # fmt: skip
    objective = sorted(ranking, key=lambda n: -_objective(scores, n))
    assert out["objective"] == {"order": objective, "aria": "descending"}
    assert out["rank"] == {"order": ranking, "aria": "ascending"}


def _objective(scores: Scores, name: str) -> float:
    entry = next(e for e in scores.entries if e.name == name)
    return entry.conditions[0].metrics["objective"].estimate.mean


LAYOUT = """
(function () {
  "use strict";
  var root = document.documentElement;
  var out = {scrollWidth: root.scrollWidth, clientWidth: root.clientWidth, clipped: []};
  Array.prototype.forEach.call(document.querySelectorAll("div.svg"), function (div) {
    var svg = div.querySelector("svg");
    var box = svg.getBoundingClientRect();
    var parts = svg.querySelectorAll('g[id^="legend"], g[id^="text_"]');
    Array.prototype.forEach.call(parts, function (g) {
      var r = g.getBoundingClientRect();
      if (r.width === 0 && r.height === 0) { return; }
      if (r.left < box.left - 1 || r.right > box.right + 1 || r.top < box.top - 1 ||
          r.bottom > box.bottom + 1) {
        out.clipped.push(div.getAttribute("data-file") + " " + g.id);
      }
    });
  });
  out.wide = [];
  Array.prototype.forEach.call(document.querySelectorAll("main *"), function (el) {
    var r = el.getBoundingClientRect();
    var sideways = el.scrollWidth > el.clientWidth + 1 &&
      /(auto|scroll)/.test(getComputedStyle(el).overflowX);
    if (r.right > root.clientWidth + 1 || sideways) {
      out.wide.push(el.tagName + (el.id ? "#" + el.id : "") + "." + el.className);
    }
  });
  var first = document.querySelector("main section, main table");
  out.first = first ? first.id : "";
  var pre = document.createElement("pre");
  pre.id = "harness-result";
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
})();
"""


def run_layout(chromium: str, page: Path, tmp_path: Path, width: int = 1280) -> dict:
    """Open a copy of ``page`` with the layout harness at ``width`` px; its findings."""
    # Both files go again afterwards: the site is shared with tests that compare its files.
    harness = page.parent / f"layout-{page.name}"
    script = page.parent / "static" / "layout.js"
    script.write_text(LAYOUT, encoding="utf-8")
    tag = '<script src="static/sort.js"></script>'
    text = page.read_text(encoding="utf-8")
    harness.write_text(text.replace(tag, tag + '\n<script src="static/layout.js"></script>'),
                       encoding="utf-8")  # fmt: skip
    try:
        result = open_page(chromium, tmp_path / "profile", harness.as_uri(), "--dump-dom",
                           f"--window-size={width},900")  # fmt: skip
    finally:
        harness.unlink()
        script.unlink()
    found = re.search(r'<pre id="harness-result">(.*?)</pre>', result.stdout, flags=re.S)
    assert found, "the layout harness did not run"
    return json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))


def test_no_page_scrolls_sideways_at_1280_px_and_the_overview_is_first(
    chromium: str, site: Path, scores: Scores, tmp_path: Path
) -> None:
    pages = ("index.html", track_page("usar-v1"), "protocol.html",
             method_page(scores.entries[0].name))  # fmt: skip
    for page in pages:
        out = run_layout(chromium, site / page, tmp_path)
        assert out["scrollWidth"] <= out["clientWidth"], (page, out)
        assert out["wide"] == [], (page, out["wide"][:5])
        if page == "index.html":
            assert out["first"] == "overview", out
        if page == track_page("usar-v1"):  # which method is best, by how much: first
            assert out["first"] == "usar-v1--leaders", out


def test_no_figure_clips_its_legend_or_a_title(chromium: str, site: Path, tmp_path: Path) -> None:
    """Every SVG of the site, inline in one page: each legend and text box inside its viewBox."""
    parts = []
    for svg in sorted((site / "plots").glob("*.svg")):
        body = svg.read_text(encoding="utf-8")
        body = body[body.index("<svg") :]
        parts.append(f'<div class="svg" data-file="{svg.name}">{body}</div>')
    page = site / "svgs.html"
    page.write_text(
        '<!DOCTYPE html><html><head><meta charset="utf-8"><title>svgs</title></head><body>'
        + "\n".join(parts) + '\n<script src="static/sort.js"></script></body></html>',
        encoding="utf-8",
    )  # fmt: skip
    try:
        out = run_layout(chromium, page, tmp_path, width=1400)
    finally:
        page.unlink()
    assert len(parts) >= 5 and out["clipped"] == [], out["clipped"]
