"""`mre-bench score` trusts only what it verifies: each forged record is refused with its reason,
genuine ones pass; the code digest covers behaviour (code, weights, data), not documentation."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from pathlib import Path
from typing import Any

import pytest

from benchmark.dataset import load_dataset
from benchmark.harness import sandbox
from benchmark.harness.records import (
    EPISODES_FILE,
    PROVENANCE_FILE,
    read_episodes,
)
from benchmark.harness.runner import default_options, run_submission
from benchmark.harness.submission import SubmissionError, code_digest, digest_files
from benchmark.harness.verify import inspect_record
from benchmark.scoring.scores import Scores, score
from benchmark.scoring.trust import Digests, limit_problems, record_problems

ROOT = Path(__file__).resolve().parents[1]
LIMIT = 6
SUBSET = "not the full protocol"
"""Every record here is a --limit run, so this is always one of its reasons; the tests look for
the others."""


def make_method(where: Path, name: str, folder_name: str | None = None) -> Path:
    """A copy of random_walk named ``name``, in a folder ``folder_name`` (default: the name)."""
    folder = where / (folder_name or name)
    shutil.copytree(ROOT / "baselines" / "random_walk", folder)
    manifest = folder / "submission.toml"
    manifest.write_text(manifest.read_text().replace('"random_walk"', f'"{name}"'))
    return folder


def record(code: Path, subs: Path, as_dir: str | None = None, **options: Any) -> Path:
    """A --limit record of ``code`` in ``subs/<as_dir>/runs/usar-v1-test``, with ``options``."""
    out = subs / (as_dir or code.name) / "runs" / "usar-v1-test"
    run_submission(code, default_options(load_dataset("usar-v1"), limit=LIMIT, **options), out)
    return out


def reasons(scores: Scores, rel: str) -> list[str]:
    """The reasons ``rel`` was refused, less the one every --limit record has."""
    found = next(r for r in scores.refused if r.record == rel)
    assert any(SUBSET in text for text in found.reasons)
    return [text for text in found.reasons if SUBSET not in text]


@pytest.fixture(scope="module")
def genuine(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """subs/ with a record of the real nearest_frontier and one of a contributed method."""
    base = tmp_path_factory.mktemp("genuine")
    walker = make_method(base / "code", "walker")
    record(ROOT / "baselines" / "nearest_frontier", base / "subs")
    record(walker, base / "subs")
    return base / "subs"


@pytest.fixture
def subs(genuine: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(genuine, tmp_path / "subs"))


# ------------------------------------------------------------------------ genuine records


def test_genuine_records_pass_every_check(genuine: Path) -> None:
    scores = score(genuine)
    assert {r.record for r in scores.refused} == {
        "nearest_frontier/runs/usar-v1-test",
        "walker/runs/usar-v1-test",
    }
    for refusal in scores.refused:
        assert reasons(scores, refusal.record) == []
    for folder in (genuine / "nearest_frontier", genuine / "walker"):
        check = inspect_record(folder / "runs" / "usar-v1-test")
        assert record_problems(check, Digests()) == []


# ------------------------------------------------------------------------------ forgeries


def test_zeroed_provenance_is_refused_naming_the_file(subs: Path) -> None:
    nul = subs / "walker" / "runs" / "usar-v1-test" / PROVENANCE_FILE
    nul.write_bytes(b"\0" * nul.stat().st_size)
    fields = subs / "nearest_frontier" / "runs" / "usar-v1-test" / PROVENANCE_FILE
    prov = json.loads(fields.read_text())
    prov["submission"]["code_sha256"] = "0" * 64
    fields.write_text(json.dumps(prov))
    scores = score(subs)
    assert scores.entries == []
    walker = next(r for r in scores.refused if r.record == "walker/runs/usar-v1-test")
    assert walker.reasons == [f"{nul}: not valid JSON: expected value at line 1 column 1"]
    (digest,) = reasons(scores, "nearest_frontier/runs/usar-v1-test")
    assert f"differs from {fields} field 'submission.code_sha256' ({'0' * 64})" in digest


def test_a_record_without_provenance_is_refused_not_skipped(subs: Path) -> None:
    run = subs / "walker" / "runs" / "usar-v1-test"
    (run / PROVENANCE_FILE).unlink()
    expected = [
        f"{run / PROVENANCE_FILE}: missing beside {EPISODES_FILE}; a record without its "
        "provenance is not scored"
    ]
    refused = {r.record: r.reasons for r in score(subs).refused}
    assert refused["walker/runs/usar-v1-test"] == expected
    assert score(run).refused[0].reasons == expected  # the run folder scored on its own


def test_metrics_rewritten_and_resealed_are_refused(subs: Path) -> None:
    run = subs / "walker" / "runs" / "usar-v1-test"
    lines, _ = read_episodes(run)
    third = lines[2]
    halved = dataclasses.replace(third.metrics, distance=third.metrics.distance / 2)
    forged = third.model_copy(update={"metrics": halved})
    lines[2] = forged
    (run / EPISODES_FILE).write_text("".join(line.to_line() for line in lines))
    read_episodes(run)  # resealed: every checksum holds, so only the metric check can tell
    (problem,) = reasons(score(subs), "walker/runs/usar-v1-test")
    assert problem == (
        f"{run / EPISODES_FILE}: 1 of {LIMIT} episodes disagree with their recorded trajectories "
        f"(first: line 3, episode {json.dumps(third.key)}: metrics.distance: recorded "
        f"{third.metrics.distance / 2!r}, recomputed {third.metrics.distance!r})"
    )


def test_a_record_impersonating_nearest_frontier_from_another_folder(tmp_path: Path) -> None:
    impostor = make_method(tmp_path / "elsewhere", "nearest_frontier")
    run = record(impostor, tmp_path / "subs")
    prov = run / PROVENANCE_FILE
    scores = score(tmp_path / "subs")
    assert reasons(scores, "nearest_frontier/runs/usar-v1-test") == [
        f"{prov}: claims the bundled baseline 'nearest_frontier', but field 'submission.folder' "
        f"is {str(impostor)!r}, not baselines/nearest_frontier"
    ]
    # Pointing the provenance at the real baseline does not help: its digest is not the record's.
    data = json.loads(prov.read_text())
    data["submission"]["folder"] = "baselines/nearest_frontier"
    prov.write_text(json.dumps(data))
    found = reasons(score(tmp_path / "subs"), "nearest_frontier/runs/usar-v1-test")
    assert [text.split(":")[0] for text in found] == [
        str(ROOT / "baselines" / "nearest_frontier"),
        str(ROOT / "baselines" / "nearest_frontier" / "submission.toml"),
    ]
    assert "differs from" in found[0] and "field 'submission.code_sha256'" in found[0]


def test_folder_and_manifest_names_must_agree(subs: Path, tmp_path: Path) -> None:
    moved = subs / "other" / "runs" / "usar-v1-test"
    shutil.copytree(subs / "walker" / "runs" / "usar-v1-test", moved)
    misnamed = record(make_method(tmp_path / "code", "walker2", "misnamed"), subs, "walker2")
    scores = score(subs)
    assert reasons(scores, "other/runs/usar-v1-test") == [
        f"{moved}: lies in submission folder 'other', but {moved / PROVENANCE_FILE} field "
        "'submission.name' is 'walker'"
    ]
    assert reasons(scores, "walker2/runs/usar-v1-test") == [
        f"{misnamed / PROVENANCE_FILE}: field 'submission.folder' names folder 'misnamed', its "
        "manifest the method 'walker2'"
    ]


def test_code_changed_after_the_record_is_refused_docs_are_not(tmp_path: Path) -> None:
    code = make_method(tmp_path / "code", "walker")
    record(code, tmp_path / "subs")
    (code / "README.md").write_text("documenting a result does not invalidate its record\n")
    assert reasons(score(tmp_path / "subs"), "walker/runs/usar-v1-test") == []
    with (code / "policy.py").open("a") as f:
        f.write("\n# a change of behaviour, however small\n")
    (problem,) = reasons(score(tmp_path / "subs"), "walker/runs/usar-v1-test")
    assert problem.startswith(f"{code}: code digest {code_digest(code)} differs from ")
    assert problem.endswith("code, weights or data changed since the run")
    (code / "linked.py").symlink_to(code / "policy.py")
    (problem,) = reasons(score(tmp_path / "subs"), "walker/runs/usar-v1-test")
    assert f"{code / 'linked.py'}: a symlink" in problem


def test_a_record_made_under_other_limits_is_refused_naming_each(tmp_path: Path) -> None:
    # In process the limits bind nothing, so the record is otherwise genuine: only its options
    # say that it was not made under the protocol's limits.
    limits = {"decision_timeout": 0.5, "memory_mb": 1, "setup_timeout": 600.0}
    run = record(ROOT / "baselines" / "nearest_frontier", tmp_path / "subs", **limits)
    prov = run / PROVENANCE_FILE
    protocol = {"decision_timeout": 10.0, "memory_mb": 4096, "setup_timeout": 120.0}
    assert reasons(score(tmp_path / "subs"), "nearest_frontier/runs/usar-v1-test") == [
        f"{prov}: field 'options.{name}' is {value!r}, the protocol's is {protocol[name]!r}: a "
        "record made under other limits is not scored"
        for name, value in limits.items()
    ]
    # Hand-editing the provenance to lift a limit is refused too (None: no memory limit at all).
    data = json.loads(prov.read_text())
    data["options"].update(decision_timeout=10.0, memory_mb=None, setup_timeout=120.0)
    prov.write_text(json.dumps(data))
    assert reasons(score(tmp_path / "subs"), "nearest_frontier/runs/usar-v1-test") == [
        f"{prov}: field 'options.memory_mb' is None, the protocol's is 4096: a record made under "
        "other limits is not scored"
    ]


@pytest.mark.slow
@pytest.mark.skipif(sandbox.sandbox_problem() is not None, reason="needs the sandbox")
def test_nearest_frontier_starved_of_memory_is_refused(tmp_path: Path) -> None:
    # The sabotage: `run --isolated --memory-mb 1` fails every episode at once, and such
    # a record replays identically; every other check passes it, so without the limit check
    # the reference would be scored at T_max and no coverage.
    run = record(
        ROOT / "baselines" / "nearest_frontier", tmp_path / "subs", isolated=True, memory_mb=1
    )
    lines, _ = read_episodes(run)
    assert len(lines) == LIMIT and all(line.error for line in lines)
    check = inspect_record(run)
    assert record_problems(check, Digests()) == limit_problems(check)
    assert reasons(score(tmp_path / "subs"), "nearest_frontier/runs/usar-v1-test") == [
        f"{run / PROVENANCE_FILE}: field 'options.memory_mb' is 1, the protocol's is 4096: a "
        "record made under other limits is not scored"
    ]


# ------------------------------------------------------------------------------ the digest


def test_digest_covers_code_weights_and_data_not_docs_records_or_caches(tmp_path: Path) -> None:
    folder = tmp_path / "method"
    files = {
        "submission.toml": "covered",
        "policy.py": "covered",
        "usar-v1/weights.pt": "covered",
        "usar-v1/training.toml": "covered",
        "data/table.csv": "covered",
        "README.md": "documentation",
        "notes/DESIGN.md": "documentation",
        "usar-v1/training/log.csv": "documentation",
        "usar-v1/training/learning_curve.png": "documentation",
        "runs/usar-v1-test/episodes.jsonl": "record",
        "__pycache__/policy.cpython-311.pyc": "cache",
    }
    for rel in files:
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_text(rel)
    covered = [rel for rel, kind in files.items() if kind == "covered"]
    assert [p.as_posix() for p in digest_files(folder)] == sorted(covered)
    before = code_digest(folder)
    for rel, kind in files.items():
        (folder / rel).write_text(rel + " edited")
        assert (code_digest(folder) != before) == (kind == "covered"), rel
        (folder / rel).write_text(rel)
    assert code_digest(folder) == before


@pytest.mark.parametrize("target", ["policy.py", "usar-v1"])
def test_a_symlink_anywhere_in_the_folder_is_refused_naming_it(tmp_path: Path, target: str) -> None:
    folder = tmp_path / "method"
    (folder / "usar-v1").mkdir(parents=True)
    (folder / "policy.py").write_text("")
    link = folder / "deep" / "link"
    link.parent.mkdir()
    os.symlink(folder / target, link)
    with pytest.raises(SubmissionError, match=f"^{link}: a symlink"):
        code_digest(folder)
