"""The claims check: the READMEs and the site state only what the committed scores support.

The claims panel is rebuilt from the committed ``leaderboard/scores.json``; every README's claims
block must be the one the scores give, and no sentence of the READMEs, ``docs/leaderboard.md``
or the panel as the site renders it may state a number, a direction or a setting the scores do
not support. Planted wrong sentences show that each kind of error is caught.
"""

from __future__ import annotations

import math
import re
from html import unescape
from pathlib import Path

import pytest
from typer.testing import CliRunner

from benchmark import PACKAGE_ROOT
from benchmark.cli.leaderboard import app as leaderboard_app
from benchmark.leaderboard.claims import (
    CONFIRMED,
    CONTRADICTED,
    NOT_ESTABLISHED,
    ClaimView,
    claims_of,
    state_of,
)
from benchmark.leaderboard.claims_text import (
    BEGIN,
    END,
    check_files,
    check_text,
    claims_markdown,
    stale_blocks,
)
from benchmark.leaderboard.pages import _environment
from benchmark.scoring.scores import Scores, read_scores

SCORES = PACKAGE_ROOT / "leaderboard" / "scores.json"
CHECKED = [
    PACKAGE_ROOT / "README.md",
    *sorted((PACKAGE_ROOT / "baselines").glob("*/README.md")),
    PACKAGE_ROOT / "docs" / "leaderboard.md",
]
"""Every file that states the claims' numbers, or may."""


@pytest.fixture(scope="module")
def scores() -> Scores:
    return read_scores(SCORES)


@pytest.fixture(scope="module")
def views(scores: Scores) -> list[ClaimView]:
    return claims_of(scores)


def _panel_text(views: list[ClaimView], reference: str) -> str:
    """The claims panel as the site renders it, as text (tags dropped)."""
    env = _environment()
    html = env.from_string(
        '{% from "_macros.html.j2" import claims_panel %}{{ claims_panel(claims, ref) }}'
    ).render(claims=views, ref=reference)
    text = re.sub(r"<(li|p|tr|h3)\b[^>]*>", "\n\n", html)
    return unescape(re.sub(r"<[^>]+>", " ", text))


def test_the_claims_rest_on_every_committed_record(scores: Scores) -> None:
    """The panel is made from the scores: their DME-DRL and Nearest Frontier entries of the
    claims' tracks hold exactly the committed run records (a run added without scoring, or
    removed, would leave the sentences stating numbers of other records)."""
    root = PACKAGE_ROOT / "submissions"
    for name in ("dme_drl", "nearest_frontier"):
        for track in ("usar-v1", "floorplan-v1"):
            entry = next(e for e in scores.entries if (e.name, e.dataset) == (name, track))
            folders = sorted(p.relative_to(root).as_posix()
                             for p in (root / name / "runs").glob(f"{track}-test*"))  # fmt: skip
            assert sorted(entry.records or [entry.record]) == folders, (name, track)


def test_every_readme_and_the_site_state_what_the_scores_give(
    views: list[ClaimView], scores: Scores
) -> None:
    assert all(v.rows for v in views), [v.missing for v in views]
    blocks = [p for p in CHECKED if BEGIN in p.read_text(encoding="utf-8")]
    assert {p.name for p in blocks} == {"README.md"} and len(blocks) == 2  # main and DME-DRL's
    problems = check_files(CHECKED, views, PACKAGE_ROOT)
    problems += check_text(_panel_text(views, scores.reference), views, "the site's claims panel")
    assert not problems, "\n".join(map(str, problems))


def test_the_thesis_is_asked_in_its_own_setting(views: list[ClaimView]) -> None:
    thesis, paper = views
    assert thesis.rows[0].condition == "comm-100" and paper.rows[0].condition == "ideal"
    assert "communication always works" in thesis.rows[0].words
    assert "communication failures" not in thesis.claim.question
    assert "no failures at all" in paper.rows[0].words


def test_three_states_from_the_interval_and_the_claimed_sign() -> None:
    assert state_of(1.0, 5.0, 0.06) == CONFIRMED
    assert state_of(-5.0, -1.0, 0.06) == CONTRADICTED
    assert state_of(-1.0, 5.0, 0.06) == NOT_ESTABLISHED  # on the claimed side, but holds 0
    assert state_of(-5.0, 1.0, -0.03) == NOT_ESTABLISHED
    assert state_of(-5.0, -1.0, -0.03) == CONFIRMED


def _plant(views: list[ClaimView], sentence: str) -> list[str]:
    readme = (PACKAGE_ROOT / "baselines" / "dme_drl" / "README.md").read_text(encoding="utf-8")
    return [p.why for p in check_text(readme + "\n\n" + sentence + "\n", views, "planted")]


def test_a_planted_wrong_sentence_fails(views: list[ClaimView]) -> None:
    row = views[0].rows[0]  # usar-v1 comm-100
    rel = 100 * row.relative_value
    right = f"Over five runs DME-DRL needs {rel:.1f} % more steps than Nearest Frontier, comm-100."
    assert _plant(views, right) == []
    wrong_number = right.replace(f"{rel:.1f} %", f"{rel - 2:.1f} %")
    assert any("not the measured difference" in w for w in _plant(views, wrong_number))
    wrong_direction = right.replace("more steps than", "fewer steps than")
    assert any("not the measured difference" in w for w in _plant(views, wrong_direction))
    # The relative difference is right, but not for the setting the sentence names.
    other = views[0].rows[-1]  # comm-0
    assert abs(100 * other.relative_value - rel) > 0.1
    assert _plant(views, right.replace("comm-100", "comm-0"))
    # The thesis' figure said of communication failures, as the panel once asked it.
    setting = ("The thesis found DME-DRL 6 % behind Nearest Frontier on cluttered maps with scan, "
               "action and communication failures.")  # fmt: skip
    assert any("without communication failures" in w for w in _plant(views, setting))
    # An interval said to reach a figure it does not hold: its end, rounded, is not the figure
    # (the panel once said "reaching down to 6 %" of an interval starting at 6.4 %).
    low, high = 100 * row.relative_low, 100 * row.relative_high
    below = math.floor(low - 0.6)  # under the interval's end, whichever way that end rounds
    reach = (f"DME-DRL is {rel:.0f} % behind Nearest Frontier with perfect communication, its "
             f"interval [{low:.0f} %, {high:.0f} %] reaching down to {below} %.")  # fmt: skip
    assert _plant(views, reach) == [f"the interval does not reach {below} %"]
    inside = f"{math.ceil(low * 10) / 10:.1f}"  # unrounded, a figure the interval holds
    assert _plant(views, reach.replace(f"down to {below} %", f"down to {inside} %")) == []
    assert any("no setting" in w for w in _plant(views, "DME-DRL is 10 % behind Nearest Frontier."))
    # A sentence about another version of the method, or one training run, is not checked.
    assert _plant(views, "1.1.0 put DME-DRL 15 % behind Nearest Frontier at comm-100.") == []


def test_an_edited_block_is_stale_and_the_command_rewrites_it(
    views: list[ClaimView], tmp_path: Path
) -> None:
    block = claims_markdown(views)
    row = views[0].rows[0]
    edited = block.replace(row.relative, "+6.0 %", 1)
    assert edited != block and stale_blocks(edited, views) == 1 and stale_blocks(block, views) == 0
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n{BEGIN}\n{END}\n\nafter\n", encoding="utf-8")
    runner = CliRunner()
    checked = runner.invoke(leaderboard_app, ["claims", "--check", str(readme)])
    assert checked.exit_code == 1 and "claims block is not the scores'" in checked.output
    assert runner.invoke(leaderboard_app, ["claims", "--write", str(readme)]).exit_code == 0
    assert block in readme.read_text(encoding="utf-8")
    assert runner.invoke(leaderboard_app, ["claims", "--check", str(readme)]).exit_code == 0
