"""`mre-bench leaderboard build`: a static site from the scores of real runs of the baselines."""

from __future__ import annotations

import csv
import hashlib
import json
import re
import shutil
import xml.etree.ElementTree as ET
from html import unescape
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import numpy as np
import pytest
import typer
from matplotlib.figure import Figure
from shared_inputs import REFERENCE_BASELINES, baseline_records, made_once
from typer.testing import CliRunner

from benchmark import PACKAGE_ROOT
from benchmark.cli.leaderboard import app as leaderboard_app
from benchmark.harness.records import PROVENANCE_FILE
from benchmark.harness.submission import code_digest, read_manifest
from benchmark.leaderboard import build, build_from_scores, plot_style, plots
from benchmark.leaderboard import builder as leaderboard_builder
from benchmark.leaderboard.builder import (
    COLUMNS,
    SITE_MARKER,
    GifJob,
    draw_gifs,
    method_page,
    replay_choices,
    slug,
    sorted_page,
)
from benchmark.leaderboard.csv_tables import _text as csv_text
from benchmark.leaderboard.markdown import render as render_markdown
from benchmark.leaderboard.plot_style import BASELINE_COLOURS, OTHER_COLOURS, method_styles
from benchmark.leaderboard.readmes import readme_page
from benchmark.leaderboard.text import track_page
from benchmark.scoring.letters import compact_letters
from benchmark.scoring.scores import Refusal, Scores, read_scores, score, write_scores
from benchmark.sim.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[1]
BASELINES = REFERENCE_BASELINES
HOSTILE = ("<script>alert(1)</script>", '"><img src=x onerror=alert(1)>')
"""Text a submission could put in its manifest to attack the page that shows it."""


# ------------------------------------------------------------------------------- the inputs


def site_inputs(factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(scores file, records root) of both baselines' full usar-v1 test protocol.

    Made once per test run (:func:`shared_inputs.made_once`), so that this module,
    ``test_browser.py`` and ``test_scoring.py`` share one set of runs, on whichever worker.
    """
    records = baseline_records(factory)

    def write(folder: Path) -> None:
        write_scores(score(records), folder / "scores.json")

    return made_once(factory, "leaderboard-inputs", write) / "scores.json", records


REPLAYS = 1
"""Replays per method in the test site (each costs about two seconds to draw; which episodes a
larger number picks is :func:`test_replay_choices_are_spread_over_conditions`)."""


def built_site(factory: pytest.TempPathFactory) -> Path:
    """The site of :func:`site_inputs`, built once per run."""
    scores_path, records = site_inputs(factory)

    def write(out: Path) -> None:
        assert build(scores_path, out, records, replays_per_method=REPLAYS) == out / "index.html"

    return made_once(factory, "leaderboard-site", write) / "index.html"


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    return site_inputs(tmp_path_factory)


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return built_site(tmp_path_factory).parent


@pytest.fixture(scope="module")
def scores(inputs: tuple[Path, Path]) -> Scores:
    return read_scores(inputs[0])


# ------------------------------------------------------------------------------ HTML reading


class Page(HTMLParser):
    """Every element of a page with its attributes, the ids, and each table's rows."""

    def __init__(self, text: str) -> None:
        super().__init__(convert_charrefs=True)
        self.elements: list[tuple[str, dict[str, str]]] = []
        self.ids: set[str] = set()
        self.tables: dict[str, list[dict[str, str]]] = {}
        self.scripts: list[tuple[dict[str, str], str]] = []
        self._table: str | None = None
        self._row: dict[str, str] | None = None
        self._cell: str | None = None
        self._script: dict[str, str] | None = None
        self._script_text: list[str] = []
        self.feed(text)
        self.close()

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = {k: v or "" for k, v in attrs}
        self.elements.append((tag, a))
        if "id" in a:
            self.ids.add(a["id"])
        if tag == "table" and "data-sortable" in a:
            self._table = a["id"]
            self.tables[a["id"]] = []
        elif tag == "tr" and self._table and "data-method" in a:
            self._row = {"method": a["data-method"], "position": a["data-position"]}
            self.tables[self._table].append(self._row)
        elif tag in ("td", "th") and self._row is not None and "data-key" in a:
            self._row["sort:" + a["data-key"]] = a.get("data-sort", "")
        elif tag == "script":
            self._script, self._script_text = a, []

    def handle_endtag(self, tag: str) -> None:
        if tag == "table":
            self._table = None
        elif tag == "tr":
            self._row = None
        elif tag == "script" and self._script is not None:
            self.scripts.append((self._script, "".join(self._script_text)))
            self._script = None

    def handle_data(self, data: str) -> None:
        if self._script is not None:
            self._script_text.append(data)

    def links(self) -> list[str]:
        return [a[k] for tag, a in self.elements for k in ("href", "src") if k in a]


def read_page(path: Path) -> Page:
    return Page(path.read_text(encoding="utf-8"))


def usar_page(site: Path) -> Path:
    """The usar-v1 track's page, where its rankings and figures are."""
    return site / track_page("usar-v1")


def pages(site: Path) -> list[Path]:
    return sorted(site.glob("*.html"))


def check_links(site: Path) -> None:
    """Every local link and image of every page names a file of the site (and an id in it)."""
    parsed: dict[Path, Page] = {}

    def ids(path: Path) -> set[str]:
        if path not in parsed:
            parsed[path] = read_page(path)
        return parsed[path].ids

    for path in pages(site):
        page = read_page(path)
        for link in page.links():
            parts = urlsplit(link)
            if parts.scheme in ("http", "https"):
                continue
            assert not parts.scheme and not parts.netloc, f"{path.name}: non-local link {link}"
            target = (site / unquote(parts.path)).resolve() if parts.path else path
            assert target.is_file(), f"{path.name}: {link} names no file"
            assert site.resolve() in target.parents, f"{path.name}: {link} leaves the site"
            if parts.fragment:
                assert parts.fragment in ids(target), f"{path.name}: {link}: no such id"


def check_no_injected_markup(site: Path) -> None:
    """No page holds a script but the site's own, an event-handler attribute or a raw payload."""
    for path in pages(site):
        text = path.read_text(encoding="utf-8")
        assert "<script>alert" not in text and "<img src=x" not in text, path.name
        page = read_page(path)
        assert [a for a, _ in page.scripts] == [{"src": "static/sort.js"}], path.name
        assert all(not body.strip() for _, body in page.scripts), path.name
        for tag, attrs in page.elements:
            assert not any(k.startswith("on") for k in attrs), f"{path.name}: <{tag} {attrs}>"
            assert tag != "img" or attrs.get("src", "").startswith(("plots/", "replays/")), (
                f"{path.name}: <img {attrs}>"
            )


# ------------------------------------------------------------------------------------- tests


def test_every_entry_has_a_row_in_every_ranking_and_a_page(site: Path, scores: Scores) -> None:
    index = read_page(usar_page(site))
    assert (site / "protocol.html").is_file() and (site / SITE_MARKER).is_file()
    assert len(scores.entries) == 2 and scores.rankings
    for ranking in scores.rankings:
        table = index.tables[f"{slug(ranking.dataset)}--{slug(ranking.condition)}"]
        assert [r["method"] for r in table] == [r.name for r in ranking.rows]
    for entry in scores.entries:
        page = site / method_page(entry.name)
        assert page.is_file()
        text = page.read_text(encoding="utf-8")
        for field in (entry.code_sha256, entry.dataset_manifest_sha256, entry.package_version):
            assert field in text
        assert entry.git_commit is None or entry.git_commit in text
        ranked = {r.name for rk in scores.rankings for r in rk.rows}
        assert entry.name in ranked
    nf = (site / method_page("nearest_frontier")).read_text(encoding="utf-8")
    assert "Yamauchi" in nf  # the manifest's paper field


def test_rank_ties_and_reference_are_shown(site: Path, scores: Scores) -> None:
    text = (site / "index.html").read_text(encoding="utf-8")
    assert "reference" in text and "not distinguishable at 95 %" in text
    assert f"seed {scores.seed}" in text and "2000 resamples" in text
    index = read_page(usar_page(site))
    for ranking in scores.rankings:
        rows = index.tables[f"{slug(ranking.dataset)}--{slug(ranking.condition)}"]
        for rr, row in zip(ranking.rows, rows, strict=True):
            assert float(row["sort:steps"]) == pytest.approx(rr.mean)
            assert (row["sort:diff_steps"] == "") == (rr.name == scores.reference)


def test_plots_are_valid_svg_and_every_one_is_on_a_page(site: Path) -> None:
    svgs = sorted((site / "plots").glob("*.svg"))
    assert len(svgs) == 5 + 2 * 2 + 1  # five comparison figures, two per method, the profiles
    shown = {link for path in pages(site) for link in read_page(path).links()}
    for svg in svgs:
        root = ET.parse(svg).getroot()
        assert root.tag == "{http://www.w3.org/2000/svg}svg", svg.name
        assert f"plots/{svg.name}" in shown, f"{svg.name} is on no page"
    track = read_page(usar_page(site))
    figures = [a["src"] for tag, a in track.elements if tag == "img"]
    assert len(figures) == 5 and all(src.endswith(".svg") for src in figures)
    index = read_page(site / "index.html")
    assert [a["src"] for tag, a in index.elements if tag == "img"] == [
        "plots/aggregate-profiles.svg"
    ]


def test_links_between_pages_resolve(site: Path) -> None:
    check_links(site)
    index = read_page(site / "index.html")
    for name in BASELINES:
        assert method_page(name) in index.links()
    assert "protocol.html" in index.links()


def test_replays_show_the_same_episodes_for_every_method(site: Path) -> None:
    captions: dict[str, list[str]] = {}
    for name in BASELINES:
        text = (site / method_page(name)).read_text(encoding="utf-8")
        gifs = re.findall(r'src="(replays/[^"]+\.gif)"', text)
        assert len(gifs) == REPLAYS
        for gif in gifs:
            assert (site / gif).read_bytes()[:6] in (b"GIF87a", b"GIF89a")
        captions[name] = re.findall(r'<figure class="replay" data-episode="([^"]+)">', text)
        # replayed identically, in processes of its own
        assert text.count("Known area exact") == REPLAYS
    first, second = captions.values()
    assert first == second == ["test/0/comm-100/top-left/0"]


def test_replay_choices_are_spread_over_conditions() -> None:
    conditions = ["comm-100", "comm-80", "comm-50", "comm-0"]
    assert replay_choices(conditions, 2) == [("comm-100", 0), ("comm-50", 0)]
    assert replay_choices(conditions, 1) == [("comm-100", 0)]
    assert replay_choices(conditions, 4) == [(c, 0) for c in conditions]
    assert replay_choices(conditions, 5)[4] == ("comm-100", 1)
    assert replay_choices(conditions, 0) == [] and replay_choices([], 3) == []


def tiny_trajectory(steps: int, shift: int) -> Trajectory:
    s, n = steps + 1, 3
    path = np.array([[[min(t, 5), (r + shift) % 6] for r in range(n)] for t in range(s)])
    zeros = np.zeros(s, dtype=np.uint32)
    flags = np.zeros((s, n), dtype=bool)
    return Trajectory(
        positions=path.astype(np.int16), known=np.arange(s, dtype=np.int32) + 10,
        n_explorable=36, in_range=zeros, exchanged=zeros, attempt_failed=zeros,
        collisions=flags, act_failed=flags, goal_unreachable=flags,
        messages=np.zeros(s, dtype=np.int32),
    )  # fmt: skip


def test_replays_drawn_by_several_processes_are_the_ones_drawn_by_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(leaderboard_builder, "JOBS_PER_WORKER", 1)  # two jobs, two processes
    grid = np.zeros((6, 6), dtype=np.int8)
    jobs = [GifJob(grid, tiny_trajectory(3, k), tmp_path / f"{k}.gif", None, str(k))
            for k in range(2)]  # fmt: skip
    done: list[str] = []
    draw_gifs(jobs, 2, done.append)
    assert sorted(done) == ["replay 0", "replay 1"]
    here = GifJob(grid, jobs[-1].trajectory, tmp_path / "here.gif", None, "here")
    draw_gifs([here], 1, done.append)
    assert here.path.read_bytes() == jobs[-1].path.read_bytes()
    assert all(job.path.read_bytes()[:6] == b"GIF89a" for job in jobs)


def test_each_column_has_a_page_sorted_without_javascript(site: Path, scores: Scores) -> None:
    index = read_page(usar_page(site))
    heads = [a["href"] for tag, a in index.elements if tag == "a" and "#" in a.get("href", "")]
    for column in COLUMNS:
        page = site / sorted_page(column.key, "usar-v1")
        assert page.is_file()
        assert any(h.startswith(f"{sorted_page(column.key, 'usar-v1')}#") for h in heads)
        for table_id, rows in read_page(page).tables.items():
            assert len(rows) == len(scores.entries), table_id
            values = [r[f"sort:{column.key}"] for r in rows]
            if column.key == "method":
                assert values == sorted(values)
                continue
            present = [float(v) for v in values if v != ""]
            assert values[: len(present)] == [v for v in values if v != ""]  # blanks last
            ordered = sorted(present, reverse=column.order == "desc")
            assert present == ordered, (column.key, table_id, values)
    ranked = read_page(usar_page(site)).tables
    for rows in ranked.values():
        assert [int(r["position"]) for r in rows] == list(range(len(rows)))


def test_building_twice_gives_identical_files(
    site: Path, inputs: tuple[Path, Path], tmp_path: Path
) -> None:
    """Byte for byte, and whether the replays run in processes of their own (the shared site)
    or in this one (here)."""
    scores_path, records = inputs
    again = build(scores_path, tmp_path / "again", records, REPLAYS, isolated=False).parent

    def tree(root: Path) -> dict[str, bytes]:
        return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*")
                if p.is_file()}  # fmt: skip

    first, second = tree(site), tree(again)
    assert sorted(first) == sorted(second)
    for name in first:
        assert first[name] == second[name], f"{name} differs between two builds"


def hostile_records(records: Path, tmp_path: Path) -> Path:
    """Both records, and a copy of random walk's, made by a copy of its code under a manifest
    full of markup (score refuses a record whose manifest differs from its code folder's)."""
    root = tmp_path / "records"
    shutil.copytree(records, root)
    code = tmp_path / "code" / "hostile_walk"
    shutil.copytree(PACKAGE_ROOT / "baselines" / "random_walk", code)
    manifest = read_manifest(code).model_copy(
        update={"name": "hostile_walk", "description": f"A walk {HOSTILE[0]} and {HOSTILE[1]}",
                "authors": list(HOSTILE), "paper": HOSTILE[1], "code": "javascript:alert(1)"}
    )  # fmt: skip
    fields = manifest.model_dump(exclude_none=True, exclude_defaults=True)
    (code / "submission.toml").write_text(
        "".join(f"{k} = {json.dumps(v)}\n" for k, v in fields.items()), encoding="utf-8"
    )
    folder = root / "hostile_walk" / "runs" / "usar-v1-test"
    shutil.copytree(records / "random_walk" / "runs" / "usar-v1-test", folder)
    provenance = json.loads((folder / PROVENANCE_FILE).read_text(encoding="utf-8"))
    sub = provenance["submission"]
    sub["name"] = "hostile_walk"
    sub["folder"] = code.as_posix()
    sub["manifest"] = read_manifest(code).model_dump()
    sub["code_sha256"] = code_digest(code)
    (folder / PROVENANCE_FILE).write_text(json.dumps(provenance), encoding="utf-8")
    return root


def test_manifest_fields_are_escaped(inputs: tuple[Path, Path], tmp_path: Path) -> None:
    root = hostile_records(inputs[1], tmp_path)
    scores = score(root)
    assert not scores.refused and "hostile_walk" in {e.name for e in scores.entries}
    scores_path = tmp_path / "scores.json"
    write_scores(scores, scores_path)
    site = build(scores_path, tmp_path / "site", root, replays_per_method=0).parent
    text = (site / method_page("hostile_walk")).read_text(encoding="utf-8")
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in text
    assert "&#34;&gt;&lt;img src=x onerror=alert(1)&gt;" in text
    assert "javascript:alert(1)" in text and 'href="javascript:' not in text
    index = (site / "index.html").read_text(encoding="utf-8")
    assert "A walk &lt;script&gt;alert(1)&lt;/script&gt;" in index
    check_no_injected_markup(site)
    check_links(site)


def test_a_hostile_name_in_the_scores_is_escaped_everywhere(
    scores: Scores, inputs: tuple[Path, Path], tmp_path: Path
) -> None:
    """The manifest's pattern forbids such a name; the templates must not rely on it."""
    name = "".join(HOSTILE) + " $x$ _hidden"
    walk = next(e for e in scores.entries if e.name == "random_walk")
    hostile = walk.model_copy(update={
        "name": name, "description": HOSTILE[0], "code": "https://example.org/a?b=1&c=2",
    })  # fmt: skip
    rankings = []
    for ranking in scores.rankings:
        extra = ranking.rows[-1].model_copy(update={"name": name, "rank": len(ranking.rows) + 1})
        rankings.append(ranking.model_copy(update={"rows": [*ranking.rows, extra]}))
    forged = scores.model_copy(update={
        "entries": [*scores.entries, hostile], "rankings": rankings,
        "refused": [Refusal(record=HOSTILE[1], reasons=[HOSTILE[0]])],
    })  # fmt: skip
    site = build_from_scores(forged, tmp_path / "site", inputs[1], replays_per_method=0).parent
    page = method_page(name)
    assert re.fullmatch(r"method-[a-z0-9_-]+\.html", page) and (site / page).is_file()
    text = (site / page).read_text(encoding="utf-8")
    assert (
        "&lt;script&gt;alert(1)&lt;/script&gt;&#34;&gt;&lt;img src=x onerror=alert(1)&gt;" in text
    )
    assert 'href="https://example.org/a?b=1&amp;c=2"' in text
    files = [p.relative_to(site).as_posix() for p in site.rglob("*") if p.is_file()]
    assert all(re.fullmatch(r"[a-z0-9_./-]+", f) for f in files if f != SITE_MARKER), files
    index = read_page(usar_page(site))
    for rows in index.tables.values():
        assert name in [r["method"] for r in rows]
    check_no_injected_markup(site)
    check_links(site)


def test_cli_builds_the_site_and_refuses_a_folder_that_is_not_one(
    inputs: tuple[Path, Path], tmp_path: Path
) -> None:
    app = typer.Typer()
    app.add_typer(leaderboard_app, name="leaderboard")
    runner = CliRunner()
    scores_path, records = inputs
    out = tmp_path / "site"
    args = ["leaderboard", "build", "--scores", str(scores_path), "--records", str(records)]
    result = runner.invoke(app, [*args, "--out", str(out), "--replays", "0"])
    assert result.exit_code == 0, result.output
    assert (out / "index.html").is_file() and not list((out / "replays").iterdir())
    again = runner.invoke(app, [*args, "--out", str(out), "--replays", "0"])
    assert again.exit_code == 0, again.output  # a site it built may be replaced

    other = tmp_path / "not-a-site"
    other.mkdir()
    (other / "notes.txt").write_text("mine", encoding="utf-8")
    refused = runner.invoke(app, [*args, "--out", str(other)])
    assert refused.exit_code == 2 and "not a site built here" in " ".join(refused.output.split())
    assert (other / "notes.txt").read_text(encoding="utf-8") == "mine"

    missing = runner.invoke(app, ["leaderboard", "build", "--scores", str(tmp_path / "no.json"),
                                  "--out", str(tmp_path / "x")])  # fmt: skip
    assert missing.exit_code == 2 and "mre-bench score" in " ".join(missing.output.split())


def test_empty_scores_build_a_site_that_says_so(scores: Scores, tmp_path: Path) -> None:
    empty = scores.model_copy(update={"entries": [], "rankings": [], "refused": []})
    index = build_from_scores(empty, tmp_path / "site", tmp_path)
    assert "No scored submissions yet" in index.read_text(encoding="utf-8")
    check_links(index.parent)


def test_protocol_page_holds_the_protocol_and_the_statistics(site: Path) -> None:
    text = (site / "protocol.html").read_text(encoding="utf-8")
    source = (ROOT / "docs" / "protocol.md").read_text(encoding="utf-8")
    for heading in re.findall(r"^#{2,3} (.+)$", source, flags=re.M):
        words = re.sub(r"`", "", heading)
        assert re.sub(r"<[^>]+>", "", text).count(words.split(" (")[0]) >= 1, heading
    assert 'id="statistics"' in text and "stratified percentile bootstrap" in text
    assert "1 414 214" in text  # a detail from deep inside the document


def test_markdown_escapes_and_keeps_pipes_inside_code() -> None:
    doc = render_markdown(
        "# T\n\n<b>x</b> **bold** `a|b`\n\n| h | i |\n| --- | --- |\n"
        "| `x | y` | [l](javascript:z) |\n\n- one\n  two\n- [ok](https://example.org)\n"
    )  # fmt: skip
    html = str(doc.html)
    assert "&lt;b&gt;x&lt;/b&gt; <strong>bold</strong> <code>a|b</code>" in html
    assert "<td><code>x | y</code></td><td>l</td>" in html
    assert "<li>one two</li>" in html and '<a href="https://example.org">ok</a>' in html
    assert [h.text for h in doc.headings] == ["T"]


def test_a_method_trained_per_track_shows_each_tracks_training_split(
    scores: Scores, inputs: tuple[Path, Path], tmp_path: Path
) -> None:
    """One method scored on two datasets with weights from two training splits: the page says
    'per track' and names each entry's split, not the first one's for all."""
    walk = next(e for e in scores.entries if e.name == "random_walk")
    usar = walk.model_copy(update={"trained": True, "trained_on": "usar-v1/train"})
    other = usar.model_copy(update={"dataset": "usar-v1-copy", "trained_on": "floorplan-v1/train"})
    entries = [e for e in scores.entries if e.name != "random_walk"] + [usar, other]
    scores_path = tmp_path / "scores.json"
    write_scores(scores.model_copy(update={"entries": entries}), scores_path)
    site = build(scores_path, tmp_path / "site", inputs[1], replays_per_method=0).parent
    text = (site / method_page("random_walk")).read_text(encoding="utf-8")
    assert '<th scope="row">trained</th><td>yes, per track (below)</td>' in text
    # Each split marked as the track's own family's (usar-v1's) or a transfer (usar-v1-copy's).
    for split, kind in (("usar-v1/train", "own"), ("floorplan-v1/train", "transfer")):
        assert f'<th scope="row">trained on</th><td>{split} <span class="tag {kind}"' in text


# ----------------------------------------------------------------- reading it as a researcher


def test_compact_letters_do_not_chain() -> None:
    """a ~ b and b ~ c but a differs from c: a "a", b "ab", c "b", not one shared rank."""
    pairs = {frozenset(("a", "c"))}
    assert compact_letters(["a", "b", "c"], pairs) == {"a": ("a",), "b": ("a", "b"), "c": ("b",)}
    assert compact_letters(["a", "b"], set()) == {"a": ("a",), "b": ("a",)}
    every = {frozenset(p) for p in (("a", "b"), ("a", "c"), ("b", "c"))}
    assert compact_letters(["a", "b", "c"], every) == {"a": ("a",), "b": ("b",), "c": ("c",)}
    # Each pair shares a letter exactly when it is not in the set, whatever the set.
    rng = np.random.default_rng(3)
    names = [f"m{i}" for i in range(7)]
    for _ in range(30):
        different = {frozenset((a, b)) for i, a in enumerate(names) for b in names[i + 1 :]
                     if rng.random() < 0.5}  # fmt: skip
        letters = compact_letters(names, different)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                shared = bool(set(letters[a]) & set(letters[b]))
                assert shared == (frozenset((a, b)) not in different), (a, b, different)


def test_rank_cells_show_letters_from_every_pair(site: Path, scores: Scores) -> None:
    text = usar_page(site).read_text(encoding="utf-8")
    assert not re.search(r'<td class="rank"[^>]*>=', text)  # no "=" ranks
    for ranking in scores.rankings:
        table = re.search(rf'<table class="ranking" id="{slug(ranking.dataset)}--'
                          rf'{slug(ranking.condition)}".*?</table>', text, flags=re.S)  # fmt: skip
        assert table
        letters = re.findall(r'<span class="letters"[^>]*>([a-z]+)</span>', table.group(0))
        assert len(letters) == len(ranking.rows) and letters[0] == "a"
        walk = next(e for e in scores.entries if e.name == "random_walk")
        cond = next(c for c in walk.conditions if c.condition == ranking.condition)
        apart = cond.metrics["steps"].vs_reference.distinguishable  # the only pair here
        assert (letters[0] != letters[1]) == apart


def test_every_method_of_a_site_has_its_own_colour() -> None:
    bundled = sorted(BASELINE_COLOURS)
    assert {"mappo", "minpos"} <= set(bundled)  # once near-identical oranges
    before = method_styles([*bundled, "alpha_method", "zeta"])
    after = method_styles([*bundled, "alpha_method", "zeta", "aaa_new", "b"])
    assert all(before[n].colour == after[n].colour == BASELINE_COLOURS[n] for n in bundled)
    assert before["nearest_frontier"].colour == "#0072B2"
    for styles in (before, after):  # no two methods share a colour while colours last
        assert len({s.colour for s in styles.values()}) == len(styles)
    # A method whose name's colour no one before it has keeps it.
    digest = hashlib.sha256(b"alpha_method").digest()
    assert after["alpha_method"].colour == OTHER_COLOURS[digest[0] % len(OTHER_COLOURS)]
    assert not set(OTHER_COLOURS) & set(BASELINE_COLOURS.values())
    # Within one site no two methods share both colour and line style, or colour and marker.
    many = method_styles([*bundled, *(f"method_{i}" for i in range(30))])
    looks = [(s.colour, repr(s.linestyle)) for s in many.values()]
    assert len(set(looks)) == len(looks)
    assert len({(s.colour, s.marker) for s in many.values()}) == len(many)


def test_overview_comes_first_and_every_track_is_there(site: Path, scores: Scores) -> None:
    text = (site / "index.html").read_text(encoding="utf-8")
    tracks = [text.index(f'id="{t}--overview"') for t in ("usar-v1", "floorplan-v1", "large-v1")]
    assert tracks == sorted(tracks)
    assert tracks[-1] < text.index("<figure") and 'class="ranking"' not in text
    # The track's page opens on its leaders, then its overview, rankings and figures.
    page = usar_page(site).read_text(encoding="utf-8")
    order = [
        page.index(s)
        for s in (
            'id="usar-v1--leaders"',
            'id="usar-v1--overview"',
            'class="ranking"',
            "<figure",
            'id="usar-v1--compute"',
        )
    ]
    assert order == sorted(order)
    assert "No record of large-v1 is scored here" in text and "docs/datasets.md" in text
    assert "usar-v2 is usar-v1 with a validation split" in text
    assert "byte for byte, so methods are ranked on usar-v1." in text
    assert "Overall rank: the mean over the track" in text
    overview = read_page(site / "index.html")
    rows = [a["data-method"] for tag, a in overview.elements
            if tag == "tr" and "data-method" in a]  # fmt: skip
    assert rows[:2] == ["nearest_frontier", "random_walk"]  # the overview's rows come first
    # random walk needs significantly more steps in every usar-v1 condition: marked worse.
    usar = re.search(r'id="usar-v1--overview-table".*?</table>', text, flags=re.S)
    assert usar and usar.group(0).count('class="num worse') == 4


def test_claims_are_measured_from_the_scores(scores: Scores, inputs: tuple[Path, Path],
                                             tmp_path: Path) -> None:  # fmt: skip
    """With random walk's scores under dme_drl's name, the thesis' claim is answered from them."""
    renamed = [e.model_copy(update={"name": "dme_drl"}) if e.name == "random_walk" else e
               for e in scores.entries]  # fmt: skip
    rankings = [
        rk.model_copy(
            update={
                "rows": [
                    r.model_copy(update={"name": "dme_drl"}) if r.name == "random_walk" else r
                    for r in rk.rows
                ]
            }
        )
        for rk in scores.rankings
    ]
    forged = scores.model_copy(update={"entries": renamed, "rankings": rankings})
    site = build_from_scores(forged, tmp_path / "site", inputs[1]).parent
    text = (site / "index.html").read_text(encoding="utf-8")
    claim = re.search(r'id="claim-thesis".*?</article>', text, flags=re.S)
    assert claim
    walk = next(e for e in renamed if e.name == "dme_drl")
    vs = walk.conditions[0].metrics["steps"].vs_reference
    assert f"{100 * vs.relative:+.1f} %" in claim.group(0)
    # Random walk is far behind: the thesis' direction, its interval excluding 0.
    assert 'data-state="confirmed"' in claim.group(0) and "more steps than Nearest Frontier" in text
    assert "No answer: no scored record of dme_drl on floorplan-v1" in text
    rows = list(csv.DictReader((site / "csv" / "claims.csv").open(encoding="utf-8")))
    assert [r["condition"] for r in rows] == ["comm-100", "comm-80", "comm-50", "comm-0"]
    assert {r["state"] for r in rows} == {"confirmed"}
    assert rows[0]["condition_words"].endswith("communication always works (every exchange in "
                                               "range succeeds)")  # fmt: skip
    words = unescape(claim.group(0))
    assert "dme_drl's answer is one training run: the intervals cover the episodes'" in words
    # With several runs, the panel says over how many and which seeds.
    several = [e.model_copy(update={"training_runs": [0, 3]}) if e.name == "dme_drl" else e
               for e in renamed]  # fmt: skip
    forged = forged.model_copy(update={"entries": several})
    text = (
        build_from_scores(forged, tmp_path / "runs", inputs[1]).parent / "index.html"
    ).read_text(encoding="utf-8")
    assert "over 2 training runs (seeds 0, 3): the intervals include the variation" in text


def test_every_table_has_its_csv(site: Path, scores: Scores) -> None:
    for path in pages(site):
        page = read_page(path)
        tables = sum(tag == "table" and "fields" not in a.get("class", "")
                     for tag, a in page.elements)  # fmt: skip
        links = [a["href"] for tag, a in page.elements if tag == "a" and
                 a.get("href", "").endswith(".csv")]  # fmt: skip
        assert len(links) >= tables - page_tables_without_csv(path), path.name
        for link in links:
            assert (site / link).is_file(), link
    ranking = scores.rankings[0]
    rows = list(csv.DictReader((site / "csv" / f"usar-v1--{ranking.condition}.csv").open()))
    assert [r["method"] for r in rows] == [r.name for r in ranking.rows]
    assert float(rows[0]["steps_mean"]) == ranking.rows[0].mean
    assert csv_text("=1+1") == "'=1+1" and csv_text("-x") == "'-x" and csv_text(1.5) == "1.5"


def page_tables_without_csv(path: Path) -> int:
    """Tables that are not data: the protocol's own, and the held-out ones (their JSON file)."""
    return 99 if path.name.startswith(("protocol", "readme")) else 0


def test_the_protocol_page_gives_each_tracks_own_rules(site: Path) -> None:
    text = (site / "protocol.html").read_text(encoding="utf-8")
    section = re.search(r'<section id="tracks">.*?</section>', text, flags=re.S)
    assert section
    for track, t_max in (("usar-v1", 300), ("floorplan-v1", 1000), ("large-v1", 30000)):
        row = re.search(rf"<code>{track}</code>.*?</tr>", section.group(0), flags=re.S)
        assert row and f'<td class="num">{t_max}</td>' in row.group(0), track


def test_each_method_is_listed_once_and_links_its_readme(
    scores: Scores, inputs: tuple[Path, Path], tmp_path: Path
) -> None:
    copies = [e.model_copy(update={"dataset": "usar-v1-copy"}) for e in scores.entries]
    rankings = [rk.model_copy(update={"dataset": "usar-v1-copy"}) for rk in scores.rankings]
    both = scores.model_copy(update={"entries": [*scores.entries, *copies],
                                     "rankings": [*scores.rankings, *rankings]})  # fmt: skip
    site = build_from_scores(both, tmp_path / "site", inputs[1]).parent
    text = (site / "index.html").read_text(encoding="utf-8")
    methods = re.search(r'<section id="methods">.*?</section>', text, flags=re.S)
    assert methods and methods.group(0).count("<dt>") == 2
    assert "on usar-v1 test; usar-v1-copy test" in methods.group(0)
    nf = (site / method_page("nearest_frontier")).read_text(encoding="utf-8")
    assert f'href="{readme_page("nearest_frontier")}"' in nf
    assert (site / readme_page("nearest_frontier")).is_file()
    check_links(site)


def test_readme_images_only_from_inside_the_folder(tmp_path: Path) -> None:
    seen: list[str] = []

    def image(src: str) -> str | None:
        seen.append(src)
        return "plots/readme-x-1.png" if src == "curve.png" else None

    doc = render_markdown("![a curve](curve.png) ![x](../secret.png) ![y](bad&quot;.png)",
                          images=image)  # fmt: skip
    html = str(doc.html)
    assert '<img class="doc-image" src="plots/readme-x-1.png" alt="a curve">' in html
    assert html.count("<img") == 1 and seen[:2] == ["curve.png", "../secret.png"]


def captured_figures(monkeypatch: pytest.MonkeyPatch) -> list[Figure]:
    """Every figure the plots save, kept (drawn) for the test to inspect."""
    figures: list[Figure] = []
    save = plot_style._save

    def keep(fig: Figure, path: Path) -> tuple[float, float]:
        size = save(fig, path)
        figures.append(fig)
        return size

    monkeypatch.setattr(plots, "_save", keep)
    return figures


def test_figures_keep_legends_and_titles_inside_and_conditions_apart(
    scores: Scores, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With an `ideal` condition beside comm-100 (both p_comm 0) and eight methods."""
    figures = captured_figures(monkeypatch)
    base = scores.entries[0]
    ideal = base.conditions[0].model_copy(update={"condition": "ideal"})
    entries = [base.model_copy(update={"name": name, "conditions": [ideal, *base.conditions]})
               for name in BASELINE_COLOURS]  # fmt: skip
    styles = method_styles(list(BASELINE_COLOURS))
    plots.degradation(entries, styles, tmp_path / "d.svg")
    plots.metric_bars(entries, ["steps", "distance"], styles, tmp_path / "b.svg")
    plots.method_per_map(entries[0], styles[entries[0].name], tmp_path / "m.svg")
    plots.method_coverage(entries[0], styles[entries[0].name], tmp_path / "c.svg")
    plots.coverage_by_distance(entries, styles, tmp_path / "cd.svg")
    ax = figures[0].axes[0]
    assert len(set(ax.get_xticks())) == 5  # ideal and comm-100 apart
    for fig in figures:
        renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
        box = fig.bbox
        parts = [*fig.legends, *(a.get_legend() for a in fig.axes if a.get_legend()),
                 *(a.title for a in fig.axes)]  # fmt: skip
        for part in parts:
            extent = part.get_window_extent(renderer)
            assert extent.x0 >= box.x0 - 1 and extent.x1 <= box.x1 + 1, part
            assert extent.y0 >= box.y0 - 1 and extent.y1 <= box.y1 + 1, part
