"""A submission's several training runs: declared in its manifest, played one at a time by
``mre-bench run --training-run K`` (the robots told ``RobotContext.training_run``), recorded in
the run's options, and for DME-DRL each run's weights under ``TRACK/run-K/``."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from benchmark import PACKAGE_ROOT
from benchmark.api.policy import RobotContext
from benchmark.cli.app import app
from benchmark.cli.run import default_folder
from benchmark.dataset import load_dataset
from benchmark.harness.records import PROVENANCE_FILE, Provenance, read_episodes, read_provenance
from benchmark.harness.runner import RunError, default_options, run_submission
from benchmark.harness.submission import SubmissionError, read_manifest
from benchmark.harness.verify import verify_run

# A policy whose every move is its training run (None: stay), so runs leave different tracks.
POLICY = """
from benchmark.api import Action


class Mover:
    def __init__(self, move):
        self.move = move

    def act(self, obs):
        return Action(move=self.move)


def make_policy(ctx):
    return Mover(0 if ctx.training_run is None else 1 + ctx.training_run % 4)
"""

MANIFEST = """name = "mover"
version = "1.0.0"
authors = ["tests"]
description = "Moves one way, the way its training run says."
entry_point = "policy:make_policy"
trained = true
trained_on = "usar-v1/train"
"""


def mover(where: Path, runs: str = 'training_runs = {"usar-v1" = [0, 1]}\n') -> Path:
    folder = where / "mover"
    folder.mkdir(parents=True)
    (folder / "policy.py").write_text(POLICY)
    (folder / "submission.toml").write_text(MANIFEST + runs)
    return folder


def tracks(folder: Path) -> list[str]:
    return [line.trajectory_sha256 for line in read_episodes(folder)[0]]


# ------------------------------------------------------------------------------ the manifest


@pytest.mark.parametrize(
    ("runs", "message"),
    [
        ('training_runs = {"usar-v1" = []}', "'usar-v1' lists no run"),
        ('training_runs = {"usar-v1" = [1, 1]}', "lists a seed twice"),
        ('training_runs = {"usar-v1" = [-1]}', "training_runs.usar-v1.0"),
        ('training_runs = {"usar-v1" = [true]}', "training_runs.usar-v1.0"),
        ('training_runs = {"floorplan-v1" = [0]}', "dataset 'floorplan-v1' is not one"),
        ('training_runs = ["usar-v1"]', "field 'training_runs'"),
    ],
)
def test_bad_training_runs_are_errors_naming_the_file_and_field(
    tmp_path: Path, runs: str, message: str
) -> None:
    folder = mover(tmp_path, runs + "\n")
    with pytest.raises(SubmissionError) as caught:
        read_manifest(folder)
    text = str(caught.value)
    assert str(folder / "submission.toml") in text and message in text and "training_runs" in text


def test_an_untrained_method_declares_no_training_runs(tmp_path: Path) -> None:
    folder = mover(tmp_path, 'training_runs = {"usar-v1" = [0]}\n')
    manifest = folder / "submission.toml"
    manifest.write_text(manifest.read_text().replace("trained = true", "trained = false"))
    with pytest.raises(SubmissionError, match="field 'training_runs': an untrained method"):
        read_manifest(folder)


def test_committed_records_read_and_write_back_byte_for_byte() -> None:
    """Neither new field is written where it is unset: every record made before keeps its
    bytes, and reads as the default weights' run; a record of a training run writes both."""
    paths = sorted((PACKAGE_ROOT / "submissions").glob("*/runs/*/provenance.json"))
    assert paths
    defaults = 0
    for path in paths:
        data = path.read_bytes()
        prov = Provenance.model_validate_json(data)
        run, runs = prov.options.training_run, prov.submission.manifest.training_runs
        assert (b'"training_run":' in data) == (run is not None), path
        assert (b'"training_runs":' in data) == (runs is not None), path
        assert run is None or runs is not None, path  # a run is one its manifest declares
        defaults += run is None and runs is None
        assert (prov.model_dump_json(indent=2) + "\n").encode() == data, path
    assert defaults  # records made before the fields existed are still among them


# ------------------------------------------------------------------------------ running one


def test_each_training_run_plays_as_its_own_robots_and_is_recorded(tmp_path: Path) -> None:
    code = mover(tmp_path / "code")
    ds = load_dataset("usar-v1")
    outs = {}
    for run in (None, 0, 1):
        out = tmp_path / f"run-{run}"
        run_submission(code, default_options(ds, limit=3, training_run=run), out)
        outs[run] = out
        assert read_provenance(out).options.training_run == run
    # Robots saw their run: three runs, three different sets of tracks.
    assert len({tuple(tracks(out)) for out in outs.values()}) == 3
    # The default run's options are written as they always were; a numbered run's name it.
    assert '"training_run"' not in (outs[None] / PROVENANCE_FILE).read_text()
    assert json.loads((outs[1] / PROVENANCE_FILE).read_text())["options"]["training_run"] == 1
    # Played again, a run gives the same record: its weights are chosen by the run alone.
    again = tmp_path / "again"
    run_submission(code, default_options(ds, limit=3, training_run=1), again)
    assert tracks(again) == tracks(outs[1])


def test_verify_replays_the_training_run_the_record_names(tmp_path: Path) -> None:
    code = mover(tmp_path / "code")
    out = tmp_path / "out"
    run_submission(code, default_options(load_dataset("usar-v1"), limit=2, training_run=1), out)
    assert verify_run(out, sample=None).ok
    # Relabelled as another run, its episodes are not what that run plays.
    prov = json.loads((out / PROVENANCE_FILE).read_text())
    prov["options"]["training_run"] = 0
    (out / PROVENANCE_FILE).write_text(json.dumps(prov, indent=2))
    verdict = verify_run(out, sample=None)
    assert not verdict.ok and any("trajectory differs" in p for p in verdict.problems)


def test_a_resume_must_ask_for_the_same_training_run(tmp_path: Path) -> None:
    code = mover(tmp_path / "code")
    ds = load_dataset("usar-v1")
    for recorded, asked in ((1, 0), (None, 1), (1, None)):
        out = tmp_path / f"from-{recorded}-to-{asked}"
        run_submission(code, default_options(ds, limit=1, training_run=recorded), out)
        with pytest.raises(RunError, match=r"options\.training_run: recorded"):
            run_submission(code, default_options(ds, limit=2, training_run=asked), out)


def test_a_run_the_manifest_does_not_declare_is_refused(tmp_path: Path) -> None:
    ds = load_dataset("usar-v1")
    code = mover(tmp_path / "code")
    with pytest.raises(SubmissionError, match=r"field 'training_runs' has runs \[0, 1\]"):
        run_submission(code, default_options(ds, limit=1, training_run=5), tmp_path / "out")
    nearest = PACKAGE_ROOT / "baselines" / "nearest_frontier"
    with pytest.raises(SubmissionError, match="declares no training run"):
        run_submission(nearest, default_options(ds, limit=1, training_run=0), tmp_path / "nf")
    assert not (tmp_path / "out" / PROVENANCE_FILE).exists()


def test_cli_names_the_run_folder_after_the_training_run(tmp_path: Path) -> None:
    assert default_folder("mover", "usar-v1", "test").name == "usar-v1-test"
    assert default_folder("mover", "usar-v1", "test", 3).name == "usar-v1-test-run3"
    code = mover(tmp_path / "code")
    out = tmp_path / "out"
    runner = CliRunner()
    args = ["run", str(code), "--limit", "1", "--workers", "1", "--out", str(out)]
    result = runner.invoke(app, [*args, "--training-run", "7"])
    assert result.exit_code == 2 and "no run 7" in result.output
    result = runner.invoke(app, [*args, "--training-run", "1"])
    assert result.exit_code == 0, result.output
    assert read_provenance(out).options.training_run == 1


@pytest.mark.slow
def test_an_isolated_run_tells_its_robots_the_training_run(tmp_path: Path) -> None:
    code = mover(tmp_path / "code")
    ds = load_dataset("usar-v1")
    inside, isolated = tmp_path / "inside", tmp_path / "isolated"
    run_submission(code, default_options(ds, limit=1, training_run=1), inside)
    run_submission(code, default_options(ds, limit=1, training_run=1, isolated=True), isolated)
    assert tracks(isolated) == tracks(inside)
    default = tmp_path / "default"
    run_submission(code, default_options(ds, limit=1, isolated=True), default)
    assert tracks(default) != tracks(inside)


# ------------------------------------------------------------------------------ DME-DRL

_DME_TABLE = read_manifest(PACKAGE_ROOT / "baselines" / "dme_drl").trained_on
assert isinstance(_DME_TABLE, dict)
DME_USAR_TRACK = _DME_TABLE["usar-v1"].split("/")[0]
"""The track folder whose weights DME-DRL plays on usar-v1."""


def dme_copy(where: Path, runs: list[int], listed: list[int]) -> Path:
    """baselines/dme_drl with ``runs`` of usar-v1 declared (in place of any it declares), a copy
    of its default usar-v1 weights as each, and the weights of ``listed`` runs under
    ``[files]``."""
    folder = Path(shutil.copytree(PACKAGE_ROOT / "baselines" / "dme_drl", where / "dme_drl"))
    track = DME_USAR_TRACK
    weights = folder / track / "weights.pt"
    digest = hashlib.sha256(weights.read_bytes()).hexdigest()
    text = (folder / "submission.toml").read_text()
    head, _, files = text.partition("[files]\n")
    head = re.sub(r"^training_runs = .*\n", "", head, flags=re.M)
    head = head.replace("[trained_on]", f'training_runs = {{"usar-v1" = {runs}}}\n\n[trained_on]')
    files = "".join(f"{line}\n" for line in files.splitlines() if "/run-" not in line)
    for shipped in (folder / track).glob("run-*"):
        shutil.rmtree(shipped)
    for run in runs:
        (folder / track / f"run-{run}").mkdir()
        shutil.copy(weights, folder / track / f"run-{run}" / "weights.pt")
    files += "".join(f'"{track}/run-{run}/weights.pt" = "{digest}"\n' for run in listed)
    (folder / "submission.toml").write_text(f"{head}[files]\n{files}")
    return folder


def context(training_run: int | None, dataset: str = "usar-v1") -> RobotContext:
    return RobotContext(0, 3, (20, 20), 4, 4, 300, np.random.default_rng(0), dataset, training_run)


def test_dme_drl_takes_each_runs_weights_from_its_track(tmp_path: Path) -> None:
    from benchmark.dme_drl.acting import shipped_factory, track_weights
    from benchmark.dme_drl.weights import WeightsError

    table = {"usar-v1": "usar-v1/train", "large-v1": "floorplan-v1/train"}
    assert track_weights(tmp_path, table, "usar-v1") == tmp_path / "usar-v1" / "weights.pt"
    assert track_weights(tmp_path, table, "usar-v1", 3) == tmp_path / "usar-v1/run-3/weights.pt"
    assert track_weights(tmp_path, table, "large-v1", 0) == (
        tmp_path / "floorplan-v1" / "run-0" / "weights.pt"
    )
    folder = dme_copy(tmp_path, [3, 4], [3, 4])
    read_manifest(folder)
    factory = shipped_factory(folder)
    assert factory(context(3)) is not None and factory(context(None)) is not None
    (folder / DME_USAR_TRACK / "run-4" / "weights.pt").unlink()
    with pytest.raises(WeightsError, match=r"run-4/weights\.pt: missing"):
        factory(context(4))
    with pytest.raises(SubmissionError, match="no run 5"):
        factory(context(5))


def test_dme_drl_refuses_a_run_whose_weights_files_does_not_list(tmp_path: Path) -> None:
    from benchmark.dme_drl.acting import shipped_factory

    folder = dme_copy(tmp_path, [3, 4], [3])
    with pytest.raises(ValueError, match=rf"does not list '{DME_USAR_TRACK}/run-4/weights\.pt'"):
        shipped_factory(folder)
