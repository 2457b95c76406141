"""The run records committed under submissions/ are complete, current, and replay exactly.

A change to the simulator, a dataset or a baseline that alters results makes this fail: the
records are then regenerated (`mre-bench run baselines/<name> --out
submissions/<name>/runs/<dataset>-test`), never edited.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from benchmark import PACKAGE_ROOT
from benchmark.harness.records import read_provenance
from benchmark.harness.verify import inspect_record, sample_episodes, verify_run
from benchmark.sim.schedule import EpisodeKey

RECORDS = sorted(p.parent for p in (PACKAGE_ROOT / "submissions").glob("*/runs/*/provenance.json"))


def test_every_bundled_baseline_has_a_full_test_record() -> None:
    baselines = sorted(
        p.parent.name for p in (PACKAGE_ROOT / "baselines").glob("*/submission.toml")
    )
    recorded = {p.parents[1].name for p in RECORDS if _full_record_of(p, "usar-v1")}
    assert set(baselines) <= recorded, f"no usar-v1 test record for {set(baselines) - recorded}"


def _full_record_of(record: Path, dataset: str) -> bool:
    """A test record of the dataset: of the default weights, or of training run K (-runK)."""
    return re.fullmatch(rf"{re.escape(dataset)}-test(-run\d+)?", record.name) is not None


def test_every_baseline_meant_for_floorplan_has_a_full_floorplan_record() -> None:
    from benchmark.harness.submission import read_manifest

    # Trained methods bring weights per track (trained_on says which); the rest run anywhere.
    meant = {
        p.parent.name
        for p in (PACKAGE_ROOT / "baselines").glob("*/submission.toml")
        if read_manifest(p.parent).meant_for("floorplan-v1")
    }
    recorded = {p.parents[1].name for p in RECORDS if _full_record_of(p, "floorplan-v1")}
    assert meant <= recorded, f"no floorplan-v1 test record for {meant - recorded}"


LONG_EPISODES = ("large-v1",)
"""Tracks whose episodes run to thousands of steps on 100x100 and 200x200 maps (a learned
method's one episode there is up to 8 minutes of CPU, run to T_max): their records replay one
episode, the record's shortest, in the slow suite."""


def _replays(record: Path) -> int:
    return 1 if record.name.split("-test")[0] in LONG_EPISODES else 4


def _shortest_episode_nonce(record: Path) -> bytes:
    """A nonce whose one-episode sample is the record's episode of fewest recorded steps: the
    replay is then the cheapest the record holds (the sample itself is drawn as ever)."""
    check = inspect_record(record)
    line = min(check.lines, key=lambda line: line.metrics.steps)
    ds = check.dataset
    shortest = EpisodeKey(line.split, line.map, ds.condition_index(line.condition),
                          ds.start_index(line.start), line.replicate)  # fmt: skip
    for i in range(10_000):
        nonce = i.to_bytes(16, "big")
        if sample_episodes(record, check.keys, 1, nonce) == [shortest]:
            return nonce
    raise AssertionError(f"{record}: no nonce samples its shortest episode")


def _params() -> list:  # type: ignore[type-arg]
    marks = {1: [pytest.mark.slow], 4: []}
    return [pytest.param(r, id=str(r.relative_to(PACKAGE_ROOT)), marks=marks[_replays(r)])
            for r in RECORDS]  # fmt: skip


@pytest.mark.parametrize("record", _params())
def test_committed_record_verifies(record: Path) -> None:
    # A contributed method's code is replayed in the sandbox, here as in the pull-request check:
    # this suite also runs on the merge of a pull request. Bundled baselines run as recorded.
    bundled = read_provenance(record).submission.folder.startswith("baselines/")
    replays = _replays(record)
    nonce = _shortest_episode_nonce(record) if replays == 1 else bytes(16)
    verdict = verify_run(record, sample=replays, nonce=nonce,
                         isolated=None if bundled else True)  # fmt: skip
    assert verdict.ok, "\n".join(verdict.problems)
    assert verdict.checked == replays


@pytest.mark.slow
def test_every_committed_record_is_scored() -> None:
    """A record `score` would refuse (not the full protocol, a second record of a method on a
    track, a name that disagrees) drops its method from the published site, so it fails here, and
    in the pull-request workflow, which runs this suite on the merge.

    ``leaderboard/scores.json`` is not compared with the records: the publishing workflow scores
    them on every push to main and commits the file when it changed (CONTRIBUTING.md), so after a
    merge it may lag the records until that workflow has run.
    """
    from benchmark.scoring.scores import score

    root = PACKAGE_ROOT / "submissions"
    scores = score(root)
    assert not scores.refused, "\n".join(
        f"{r.record}: {reason}" for r in scores.refused for reason in r.reasons
    )
    # An entry holds every training run of its method (``records``); a record set aside (default
    # weights beside numbered runs) is not scored, so it fails here too.
    scored = [r for e in scores.entries for r in e.records]
    assert sorted(scored) == [p.relative_to(root).as_posix() for p in RECORDS]


def test_the_committed_scores_file_is_readable() -> None:
    """`mre-bench leaderboard build` reads it as it is in a fresh clone: a change to the scores'
    format regenerates it (`mre-bench score submissions/`) in the same commit."""
    from benchmark.scoring.scores import read_scores

    scores = read_scores(PACKAGE_ROOT / "leaderboard" / "scores.json")
    assert scores.entries
