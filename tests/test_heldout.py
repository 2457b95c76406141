"""Held-out rounds: built from a secret seed outside the repository, run, scored, shown beside the
public results with a flag, and reproduced from a revealed seed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from test_dataset_cli import TINY_SPEC
from typer.testing import CliRunner

from benchmark import PACKAGE_ROOT
from benchmark.cli.heldout import app
from benchmark.dataset import (
    SPECS,
    build_dataset,
    load_dataset,
)
from benchmark.dataset.heldout import (
    SEED_ENV,
    HeldoutError,
    build_heldout,
    regenerate_digest,
    secret_seed,
)
from benchmark.dataset.heldout_rounds import (
    ROUNDS_FILE,
    HeldoutRound,
    HeldoutRounds,
    check_revealed,
    read_rounds,
    write_rounds,
)
from benchmark.dataset.store import ENV_EXTRA, ENV_ROOT, UnknownDatasetError
from benchmark.harness import heldout_run
from benchmark.harness.heldout_run import default_budget, is_bundled, run_bounded
from benchmark.harness.records import read_provenance
from benchmark.harness.runner import default_options, run_submission
from benchmark.leaderboard import build_from_scores
from benchmark.scoring.heldout import HeldoutComparison, compare, unpaired_difference
from benchmark.scoring.scores import Entry, Scores, read_scores, score, write_scores

runner = CliRunner()
SEED = "7355608123456789012"
"""The test's secret: a seed of the accepted size that no real round uses."""
BASELINES = ("nearest_frontier", "random_walk")
"""A track of 8 test episodes (2 maps, 1 condition, 4 starts, 1 replicate)."""


def invoke(*args: str | Path):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture
def env(monkeypatch: pytest.MonkeyPatch) -> pytest.MonkeyPatch:
    """The secret set; the extra dataset roots restored after the test (commands extend them)."""
    monkeypatch.setenv(SEED_ENV, SEED)
    monkeypatch.setenv(ENV_EXTRA, "")
    return monkeypatch


# ------------------------------------------------------------------------------- the secret


def test_a_missing_or_weak_seed_is_a_clear_error(env: pytest.MonkeyPatch, tmp_path: Path) -> None:
    with pytest.raises(HeldoutError, match=f"^{SEED_ENV} is not set"):
        secret_seed({})
    with pytest.raises(HeldoutError, match="not a decimal integer"):
        secret_seed({SEED_ENV: "0x1f"})
    with pytest.raises(HeldoutError, match="too few bits") as weak:
        secret_seed({SEED_ENV: "12345"})
    assert "12345" not in str(weak.value)  # no message shows the value
    env.delenv(SEED_ENV)
    rounds = tmp_path / "heldout.toml"
    rounds.write_text(ROUNDS_FILE.read_text())
    result = invoke("build", "--out", tmp_path / "ho", "--rounds", rounds)
    assert result.exit_code == 2 and f"{SEED_ENV} is not set" in result.output, result.output
    assert not (tmp_path / "ho").exists()


def test_the_heldout_set_is_the_test_protocol_on_new_maps(
    env: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    public = load_dataset("usar-v1")
    ds = build_heldout("usar-v1", 1, secret_seed(), tmp_path)
    assert ds.id == "usar-v1-heldout-v1" and ds.root == tmp_path / ds.id
    assert ds.split_size("train") == 0 and ds.split_size("test") == public.split_size("test")
    for field in ("rules", "conditions", "start_corners", "replicates", "protocol"):
        assert getattr(ds.manifest, field) == getattr(public.manifest, field), field
    assert ds.n_episodes() == public.n_episodes() == 480
    assert all(
        (ds.map("test", i) != public.map("test", i)).any() for i in range(ds.split_size("test"))
    )
    key = ds.episode_keys()[0]
    assert ds.episode(key).dataset == "usar-v1"  # a policy sees the track, not the round
    assert ds.episode(key).schedule_seed != public.episode(key).schedule_seed
    # Found by id once its folder is named, and only then.
    with pytest.raises(UnknownDatasetError, match="usar-v1-heldout-v1"):
        load_dataset("usar-v1-heldout-v1")
    env.setenv(ENV_EXTRA, str(tmp_path))
    assert load_dataset("usar-v1-heldout-v1").root == ds.root
    with pytest.raises(HeldoutError, match="inside the repository"):
        build_heldout("usar-v1", 1, secret_seed(), PACKAGE_ROOT / "datasets")


# ------------------------------------------------------------------------- start and reveal


def test_a_revealed_seed_rebuilds_the_rounds_manifest(
    env: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    rounds = tmp_path / "heldout.toml"
    rounds.write_text(ROUNDS_FILE.read_text())  # round 1 of usar-v1 declared, not started
    assert invoke("start", "--track", "usar-v1", "--rounds", rounds).exit_code == 0
    listed = read_rounds(rounds).find("usar-v1-heldout-v1")
    assert listed.manifest_sha256 is not None and listed.seed is None
    assert SEED not in rounds.read_text()
    built = invoke("build", "--out", tmp_path / "ho", "--rounds", rounds)
    assert built.exit_code == 0 and listed.manifest_sha256 in built.output, built.output
    assert SEED not in built.output
    # Another seed is not this round's: refused, naming the field.
    wrong = invoke("reveal", "--round", listed.id, "--seed", "9" * 19, "--rounds", rounds)
    assert wrong.exit_code == 2 and "not this round's seed" in wrong.output, wrong.output
    assert read_rounds(rounds).find(listed.id).seed is None
    assert invoke("reveal", "--round", listed.id, "--rounds", rounds).exit_code == 0
    revealed = read_rounds(rounds).find(listed.id)
    assert revealed.seed == SEED and revealed.manifest_sha256 == listed.manifest_sha256
    # Anyone reproduces it now, with no secret.
    env.delenv(SEED_ENV)
    assert check_revealed(revealed, where=rounds) == listed.manifest_sha256
    again = invoke("build", "--round", listed.id, "--out", tmp_path / "again", "--rounds", rounds)
    assert again.exit_code == 0 and listed.manifest_sha256 in again.output, again.output
    assert invoke("verify", "--rounds", rounds).exit_code == 0
    forged = rounds.read_text().replace(SEED, "1" + SEED)
    rounds.write_text(forged)
    assert "not this round's seed" in invoke("verify", "--rounds", rounds).output


def test_the_committed_rounds_parse_and_every_revealed_seed_reproduces() -> None:
    rounds = read_rounds(ROUNDS_FILE)
    assert rounds.round, f"{ROUNDS_FILE}: no round"
    assert {r.track for r in rounds.round} <= set(SPECS)
    for r in rounds.round:
        if r.seed is not None:
            check_revealed(r)


# ------------------------------------------------------------------------------- seed reuse

SEED2 = "8355608123456789012"
"""A second test secret."""


def _tiny_root(env: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """The frozen track of 8 test episodes, found by id."""
    root = tmp_path / "datasets"
    build_dataset(TINY_SPEC, root / TINY_SPEC.id)
    env.setenv(ENV_ROOT, str(root))


def _round(number: int, seed: str, revealed: bool = False) -> HeldoutRound:
    return HeldoutRound(
        id=f"tiny-v1-heldout-v{number}", track=TINY_SPEC.id, started="2025-01-01",
        manifest_sha256=regenerate_digest(TINY_SPEC.id, number, int(seed)),
        seed=seed if revealed else None,
    )  # fmt: skip


def test_a_seed_already_used_by_a_round_is_refused(env: pytest.MonkeyPatch, tmp_path: Path) -> None:
    _tiny_root(env, tmp_path)
    rounds = tmp_path / "heldout.toml"
    assert invoke("start", "--track", TINY_SPEC.id, "--rounds", rounds).exit_code == 0
    before = rounds.read_text()
    # The next round from the same secret (a seed not renewed): the same maps. Refused, though
    # the file holds no seed: the seed rebuilds round 1's listed manifest.
    again = invoke("start", "--track", TINY_SPEC.id, "--rounds", rounds)
    assert again.exit_code == 2, again.output
    line = _flat(again.output)  # a long path wraps anywhere, mid-word too
    assert _flat(f"{rounds}: round 'tiny-v1-heldout-v2': this seed is already round ") in line
    assert "'tiny-v1-heldout-v1''s" in line and SEED not in again.output
    assert rounds.read_text() == before
    env.setenv(SEED_ENV, SEED2)
    assert invoke("start", "--track", TINY_SPEC.id, "--rounds", rounds).exit_code == 0
    # Round 1 revealed: its seed, now public, is refused for round 3 (compared in clear).
    assert invoke("reveal", "--round", "tiny-v1-heldout-v1", "--seed", SEED,
                  "--rounds", rounds).exit_code == 0  # fmt: skip
    env.setenv(SEED_ENV, SEED)
    revealed = invoke("start", "--track", TINY_SPEC.id, "--rounds", rounds)
    assert revealed.exit_code == 2
    assert _flat("already round 'tiny-v1-heldout-v1''s") in _flat(revealed.output)
    assert len(read_rounds(rounds).round) == 2


def _flat(text: str) -> str:
    return "".join(text.split())


def test_a_round_listed_with_a_reused_seed_is_neither_built_nor_verified(
    env: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """A file written by hand (or before the check): round 2 drawn from round 1's seed."""
    _tiny_root(env, tmp_path)
    rounds = tmp_path / "heldout.toml"
    write_rounds(HeldoutRounds(round=(_round(1, SEED), _round(2, SEED))), rounds)
    built = invoke("build", "--track", TINY_SPEC.id, "--out", tmp_path / "ho", "--rounds", rounds)
    assert built.exit_code == 2, built.output
    assert _flat(
        "round 'tiny-v1-heldout-v2': this seed is already round 'tiny-v1-heldout-v1''s"
    ) in (_flat(built.output))
    assert not (tmp_path / "ho" / "tiny-v1-heldout-v2").exists()
    write_rounds(HeldoutRounds(round=(_round(1, SEED, revealed=True), _round(2, SEED))), rounds)
    verified = invoke("verify", "--rounds", rounds)
    assert verified.exit_code == 2
    assert _flat("already round 'tiny-v1-heldout-v2''s") in _flat(verified.output)
    # Distinct seeds pass both.
    write_rounds(HeldoutRounds(round=(_round(1, SEED2, revealed=True), _round(2, SEED))), rounds)
    assert invoke("verify", "--rounds", rounds).exit_code == 0
    assert invoke("build", "--track", TINY_SPEC.id, "--out", tmp_path / "ho",
                  "--rounds", rounds).exit_code == 0  # fmt: skip


# ------------------------------------------------------------- one method's failure, budgets


def _tiny_round(env: pytest.MonkeyPatch, tmp_path: Path) -> tuple[Path, Path]:
    """Round 1 of the tiny track built from the test secret; (rounds file, held-out folder)."""
    _tiny_root(env, tmp_path)
    rounds, ho = tmp_path / "heldout.toml", tmp_path / "ho"
    write_rounds(HeldoutRounds(round=(_round(1, SEED),)), rounds)
    build_heldout(TINY_SPEC.id, 1, int(SEED), ho)
    env.setenv(ENV_EXTRA, str(ho))
    return rounds, ho


def _run(rounds: Path, ho: Path, records: Path, *folders: Path, budget: float | None = None):
    extra = [] if budget is None else ["--budget", str(budget)]
    return invoke("run", *folders, "--datasets", ho, "--records", records,
                  "--track", TINY_SPEC.id, "--rounds", rounds, *extra)  # fmt: skip


def _record(records: Path, name: str) -> Path:
    return records / name / "runs" / "tiny-v1-heldout-v1-test"


def _said(result, text: str) -> bool:
    """Whether a command printed ``text``; whitespace aside, as the console wraps long lines
    (paths included)."""
    return "".join(text.split()) in "".join(result.output.split())


def _episodes(out: Path) -> int:
    return len((out / "episodes.jsonl").read_text().splitlines())


def test_a_method_whose_run_raises_does_not_stop_the_others(
    env: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    rounds, ho = _tiny_round(env, tmp_path)
    real = heldout_run.run_submission

    def crashes_the_host(folder: Path, *args, **kwargs):  # as a reply nested 100,000 deep did
        if folder.name == "random_walk":
            raise RecursionError("maximum recursion depth exceeded while decoding")
        return real(folder, *args, **kwargs)

    env.setattr(heldout_run, "run_submission", crashes_the_host)
    records = tmp_path / "records"
    broken = tmp_path / "broken"  # no manifest at all: refused before it runs
    broken.mkdir()
    folders = [PACKAGE_ROOT / "baselines" / n for n in ("random_walk", "nearest_frontier")]
    ran = _run(rounds, ho, records, folders[0], broken, folders[1])
    assert ran.exit_code == 1, ran.output
    assert ran.exception is None or isinstance(ran.exception, SystemExit)
    assert _said(ran, "each within 240 s")  # 30 s per episode, 8 episodes, 1 worker
    assert _said(ran, f"failed: random_walk ({folders[0]}): RecursionError: maximum recursion")
    assert _said(ran, "nearest_frontier: 8 episodes, 0 failed")
    assert _episodes(_record(records, "nearest_frontier")) == 8
    assert _said(ran, f"failed: broken ({broken}): SubmissionError")
    failed = "error: 2 of 3 method(s) failed: random_walk (RecursionError), broken (Submission"
    assert _said(ran, failed)
    assert default_budget(480, 4) == 3600


def test_a_method_over_its_budget_is_stopped_and_a_rerun_resumes_it(
    env: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    rounds, ho = _tiny_round(env, tmp_path)
    real = heldout_run.run_submission

    def hangs_after_three(folder: Path, options, out: Path, **kwargs):
        def progress(done: int, total: int, failed: int) -> None:
            if done == 3:
                time.sleep(600)

        return real(folder, options, out, progress=progress, **kwargs)

    env.setattr(heldout_run, "run_submission", hangs_after_three)
    records, nf = tmp_path / "records", PACKAGE_ROOT / "baselines" / "nearest_frontier"
    began = time.monotonic()
    ran = _run(rounds, ho, records, nf, budget=3)
    assert time.monotonic() - began < 30
    assert ran.exit_code == 1, ran.output
    out = _record(records, "nearest_frontier")
    assert _said(ran, "failed: nearest_frontier")
    assert _said(ran, "over its budget of 3 s: stopped after 3 of 8 episodes")
    assert _said(ran, f"its partial record is kept in {out} (a rerun resumes it)")
    assert _said(ran, "1 of 1 method(s) failed: nearest_frontier (over budget)")
    assert _episodes(out) == 3 and read_provenance(out).sessions[-1].interrupted
    env.setattr(heldout_run, "run_submission", real)
    again = _run(rounds, ho, records, nf)
    assert again.exit_code == 0, again.output
    assert _episodes(out) == 8 and len(read_provenance(out).sessions) == 2


def test_a_method_that_ignores_the_stop_is_killed_with_its_processes(
    env: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    _tiny_round(env, tmp_path)
    pid_file = tmp_path / "grandchild"

    def deaf(folder: Path, *args, **kwargs):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        pid_file.write_text(str(subprocess.Popen(["sleep", "600"]).pid))
        while True:
            time.sleep(1)

    env.setattr(heldout_run, "run_submission", deaf)
    env.setattr(heldout_run, "STOP_GRACE_S", 0.5)
    began = time.monotonic()
    outcome = run_bounded(PACKAGE_ROOT / "baselines" / "nearest_frontier",
                          load_dataset("tiny-v1-heldout-v1"), tmp_path / "records",
                          isolated=False, workers=1, budget_s=1.0)  # fmt: skip
    assert time.monotonic() - began < 20
    assert outcome.cause == "over budget" and not outcome.ok
    assert outcome.failure == "over its budget of 1 s: stopped"
    grandchild = int(pid_file.read_text())
    for _ in range(50):  # killed with the group; reaped by whoever adopted it
        stat = Path(f"/proc/{grandchild}/stat")
        if not stat.exists() or stat.read_text().split(") ")[1].startswith("Z"):
            break
        time.sleep(0.1)
    else:
        os.kill(grandchild, signal.SIGKILL)
        pytest.fail("the method's own child outlived its stop")


def test_without_fork_the_budget_stops_the_run_after_an_episode(
    env: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    _tiny_round(env, tmp_path)
    env.delattr(os, "fork")
    nf, records = PACKAGE_ROOT / "baselines" / "nearest_frontier", tmp_path / "records"
    ds = load_dataset("tiny-v1-heldout-v1")
    stopped = run_bounded(nf, ds, records, isolated=False, workers=1, budget_s=0.0)
    assert stopped.cause == "over budget" and stopped.record == _record(records, "nearest_frontier")
    assert stopped.failure == "over its budget of 0 s: stopped after 1 of 8 episodes"
    assert _episodes(_record(records, "nearest_frontier")) == 1
    resumed = run_bounded(nf, ds, records, isolated=False, workers=1, budget_s=60.0)
    assert resumed.ok and resumed.summary is not None and resumed.summary.already_done == 1
    assert _episodes(_record(records, "nearest_frontier")) == 8


def test_ctrl_c_stops_the_whole_loop(env: pytest.MonkeyPatch, tmp_path: Path) -> None:
    rounds, ho = _tiny_round(env, tmp_path)
    parent = os.getpid()

    def presses_ctrl_c(folder: Path, *args, **kwargs):
        os.kill(parent, signal.SIGINT)  # as a terminal does: to the loop, not to the method
        time.sleep(600)

    env.setattr(heldout_run, "run_submission", presses_ctrl_c)
    records = tmp_path / "records"
    folders = [PACKAGE_ROOT / "baselines" / n for n in ("random_walk", "nearest_frontier")]
    began = time.monotonic()
    ran = _run(rounds, ho, records, *folders)
    assert time.monotonic() - began < 30
    assert ran.exit_code == 130, ran.output
    assert _said(ran, f"stopped: Ctrl-C during {folders[0]}")
    assert _said(ran, f"not run: {folders[1]}")
    assert not _record(records, "nearest_frontier").exists()


# -------------------------------------------------------------------------------- end to end


def _tiny_track(env: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    """A frozen track of 8 test episodes, and both baselines' public records on it."""
    root = tmp_path / "datasets"
    build_dataset(TINY_SPEC, root / TINY_SPEC.id)
    env.setenv(ENV_ROOT, str(root))
    public = tmp_path / "public"
    options = default_options(load_dataset(TINY_SPEC.id))
    for name in BASELINES:
        out = public / name / "runs" / f"{TINY_SPEC.id}-test"
        run_submission(PACKAGE_ROOT / "baselines" / name, options, out)
    return public


@pytest.mark.slow
def test_heldout_end_to_end(env: pytest.MonkeyPatch, tmp_path: Path) -> None:
    public_records = _tiny_track(env, tmp_path)
    rounds, ho, records = tmp_path / "heldout.toml", tmp_path / "ho", tmp_path / "ho-records"
    assert invoke("start", "--track", TINY_SPEC.id, "--rounds", rounds).exit_code == 0
    assert invoke("build", "--track", TINY_SPEC.id, "--out", ho, "--rounds", rounds).exit_code == 0
    baselines = [PACKAGE_ROOT / "baselines" / name for name in BASELINES]
    ran = invoke("run", *baselines, "--datasets", ho, "--records", records,
                 "--track", TINY_SPEC.id, "--rounds", rounds)  # fmt: skip
    assert ran.exit_code == 0, ran.output
    scored = invoke("score", records, "--datasets", ho, "--out", tmp_path / "ho.json")
    assert scored.exit_code == 0, scored.output
    for name in BASELINES:  # bundled baselines may run in process; contributed ones never
        provenance = read_provenance(records / name / "runs" / "tiny-v1-heldout-v1-test")
        assert provenance.options.isolated is False
    assert is_bundled(baselines[0]) and not is_bundled(tmp_path / "nearest_frontier")
    heldout = read_scores(tmp_path / "ho.json")
    assert sorted(e.name for e in heldout.entries) == sorted(BASELINES)
    assert {e.dataset for e in heldout.entries} == {"tiny-v1-heldout-v1"}
    write_scores(score(public_records), tmp_path / "public.json")
    site = tmp_path / "site"
    built = invoke("site", tmp_path / "ho.json", "--scores", tmp_path / "public.json",
                   "--records", public_records, "--out", site, "--rounds", rounds,
                   "--replays", "0")  # fmt: skip
    assert built.exit_code == 0, built.output
    index = (site / "index.html").read_text()
    assert 'id="heldout-tiny-v1-heldout-v1"' in index
    section = index.split('<section class="heldout"')[1].split("</section>")[0]
    for name in BASELINES:
        assert f'<tr data-method="{name}"' in section
    shown = HeldoutComparison.model_validate_json((site / "heldout.json").read_bytes())
    assert [len(t.rows) for t in shown.tracks] == [2] and not shown.refused
    # A held-out record of a round whose listed digest it does not have is not shown.
    text = rounds.read_text()
    digest = read_rounds(rounds).round[0].manifest_sha256
    assert digest is not None
    rounds.write_text(text.replace(digest, "0" * 64))
    refused = compare(read_scores(tmp_path / "public.json"), heldout, read_rounds(rounds))
    assert not refused.tracks and len(refused.refused) == 2
    assert "is not round 'tiny-v1-heldout-v1''s" in refused.refused[0].reasons[0]


# -------------------------------------------------------------------- the flag and the site


def _usar(scores: Scores) -> Scores:
    """The committed scores cut to two usar-v1 entries (a site of them builds in seconds)."""
    keep = {(n, "usar-v1") for n in BASELINES}
    entries = [e for e in scores.entries if (e.name, e.dataset) in keep]
    rankings = [
        r.model_copy(update={"rows": [row for row in r.rows if row.name in BASELINES]})
        for r in scores.rankings
        if r.dataset == "usar-v1"
    ]
    return scores.model_copy(update={"entries": entries, "rankings": rankings, "refused": []})


def _as_heldout(entry: Entry, extra_steps: float) -> Entry:
    """``entry`` as if run on held-out round 1, every map ``extra_steps`` slower."""
    conditions = []
    for c in entry.conditions:
        steps = c.metrics["steps"]
        shifted = steps.model_copy(update={"per_map": [v + extra_steps for v in steps.per_map]})
        conditions.append(c.model_copy(update={"metrics": {**c.metrics, "steps": shifted}}))
    return entry.model_copy(update={"dataset": "usar-v1-heldout-v1", "conditions": conditions})


@pytest.mark.slow
def test_a_method_much_better_on_public_maps_is_flagged(tmp_path: Path) -> None:
    public = _usar(read_scores(PACKAGE_ROOT / "leaderboard" / "scores.json"))
    memoriser, honest = (next(e for e in public.entries if e.name == n) for n in BASELINES)
    heldout = public.model_copy(update={
        "entries": [_as_heldout(memoriser, 60.0), _as_heldout(honest, 0.0)], "rankings": [],
    })  # fmt: skip
    comparison = compare(public, heldout)
    rows = {r.name: r for t in comparison.tracks for r in t.rows}
    assert rows[memoriser.name].flagged and rows[memoriser.name].difference.low > 0
    assert not rows[honest.name].flagged and rows[honest.name].difference.mean == 0
    # Another code digest is another method: not compared.
    other = _as_heldout(honest, 0.0).model_copy(update={"code_sha256": "f" * 64})
    mixed = compare(public, heldout.model_copy(update={"entries": [other]}))
    assert not mixed.tracks and "not the same method" in mixed.refused[0].reasons[0]

    flagged = build_from_scores(public, tmp_path / "flagged", tmp_path, 0, heldout=comparison)
    section = flagged.read_text().split('<section class="heldout"')[1].split("</section>")[0]
    assert f'<tr data-method="{memoriser.name}" class="flagged">' in section
    assert f'<tr data-method="{honest.name}">' in section
    assert f'<span class="tag warn">flagged</span> {memoriser.name}:' in section


@pytest.mark.slow
def test_a_site_without_heldout_results_is_unchanged(tmp_path: Path) -> None:
    public = _usar(read_scores(PACKAGE_ROOT / "leaderboard" / "scores.json"))
    plain = build_from_scores(public, tmp_path / "plain", tmp_path, 0).parent
    empty = HeldoutComparison(tracks=[], refused=[])
    with_none = build_from_scores(public, tmp_path / "none", tmp_path, 0, heldout=empty).parent
    files = sorted(p.relative_to(plain) for p in plain.rglob("*") if p.is_file())
    assert files == sorted(
        p.relative_to(with_none) for p in with_none.rglob("*")
        if p.is_file() and p.name != "heldout.json"
    )  # fmt: skip
    for rel in files:
        assert (plain / rel).read_bytes() == (with_none / rel).read_bytes(), rel
    assert "heldout" not in (plain / "index.html").read_text()
    assert json.loads((with_none / "heldout.json").read_text())["tracks"] == []


def test_the_unpaired_interval_is_seeded_and_unpaired() -> None:
    import numpy as np

    a, b = np.array([10.0, 12, 11, 13]), np.array([10.0, 11, 12])  # different numbers of maps
    first = unpaired_difference(a, b, np.random.default_rng(1))
    assert first == unpaired_difference(a, b, np.random.default_rng(1))
    assert first.low < first.mean < first.high and first.mean == pytest.approx(11.5 - 11.0)
