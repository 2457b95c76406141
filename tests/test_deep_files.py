"""A file nested deeper than the interpreter's recursion limit is refused by its reader with that
reader's own error, naming the file, never a ``RecursionError`` (issue 26: a ``submission.toml``
nested 30,000 deep crashed the loader)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from submission_folders import manifest_text, write_submission

from benchmark.dataset import DatasetError
from benchmark.dataset.heldout import HeldoutError
from benchmark.dataset.heldout_rounds import read_rounds
from benchmark.dataset.manifest import read_manifest as read_dataset_manifest
from benchmark.dme_drl import config as dme_config
from benchmark.harness.records import (
    EPISODES_FILE,
    PROVENANCE_FILE,
    RecordError,
    read_episodes,
    read_provenance,
)
from benchmark.harness.submission import SubmissionError, read_manifest
from benchmark.learning import checkpoints
from benchmark.mappo import config as mappo_config
from benchmark.scoring.scores import read_scores

DEPTH = 30_000
ARRAYS = "[" * DEPTH + "]" * DEPTH
"""60 kB: under every size limit, and far deeper than Python's recursion limit."""
INLINE_TABLES = "{a = " * DEPTH + "1" + "}" * DEPTH


def _toml(folder: Path, name: str, value: str = ARRAYS) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / name).write_text(f"deep = {value}\n", encoding="utf-8")
    return folder / name


def _json(folder: Path, name: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / name).write_text(ARRAYS + "\n", encoding="utf-8")
    return folder / name


@pytest.mark.parametrize("value", [ARRAYS, INLINE_TABLES], ids=["arrays", "inline tables"])
def test_a_submission_manifest_nested_30000_deep_is_a_manifest_error(
    tmp_path: Path, value: str
) -> None:
    sub = write_submission(tmp_path / "sub", manifest=manifest_text() + f"deep = {value}\n")
    if value is INLINE_TABLES:  # 120 kB: the size limit refuses it first, which is fine too
        with pytest.raises(SubmissionError, match="over the 65536-byte limit"):
            read_manifest(sub)
        sub.joinpath("submission.toml").write_text(
            manifest_text() + "deep = " + "{a = " * 9000 + "1" + "}" * 9000 + "\n"
        )
    with pytest.raises(SubmissionError) as caught:
        read_manifest(sub)
    assert str(caught.value) == (
        f"{sub / 'submission.toml'}: not valid TOML: values nested too deeply to read"
    )


def test_the_run_command_refuses_a_deep_manifest_in_one_line(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from benchmark.cli.app import app

    sub = write_submission(tmp_path / "sub", manifest=manifest_text() + f"deep = {ARRAYS}\n")
    result = CliRunner().invoke(app, ["run", str(sub), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    assert not isinstance(result.exception, RecursionError)
    assert "nested too deeply" in result.output and "Traceback" not in result.output


READERS: dict[str, tuple[Callable[[Path], Path], Callable[[Path], object], type[Exception]]] = {
    "dme training.toml": (
        lambda tmp: _toml(tmp, "training.toml").parent,
        dme_config.load_config,
        dme_config.TrainingConfigError,
    ),
    "mappo training.toml": (
        lambda tmp: _toml(tmp, "training.toml").parent,
        mappo_config.load_config,
        mappo_config.MappoConfigError,
    ),
    "heldout.toml": (lambda tmp: _toml(tmp, "heldout.toml"), read_rounds, HeldoutError),
    "dataset manifest": (
        lambda tmp: _json(tmp, "manifest.json"),
        read_dataset_manifest,
        DatasetError,
    ),
    "run provenance": (
        lambda tmp: _json(tmp, PROVENANCE_FILE).parent,
        read_provenance,
        RecordError,
    ),
    "records line": (lambda tmp: _json(tmp, EPISODES_FILE).parent, read_episodes, RecordError),
    "scores": (lambda tmp: _json(tmp, "scores.json"), read_scores, RecordError),
}


@pytest.mark.parametrize("reader", list(READERS))
def test_every_reader_of_a_written_file_refuses_deep_nesting_naming_the_file(
    tmp_path: Path, reader: str
) -> None:
    make, read, error = READERS[reader]
    where = make(tmp_path / "files")
    with pytest.raises(error) as caught:
        read(where)
    assert str(tmp_path / "files") in str(caught.value)
    assert "deep" in str(caught.value) or "recursion limit" in str(caught.value)


def test_the_mappo_algorithm_probe_leaves_a_deep_file_to_its_loader(tmp_path: Path) -> None:
    _toml(tmp_path, "training.toml")
    assert mappo_config.read_algorithm(tmp_path) is None


def test_a_deep_training_setting_is_a_setting_error() -> None:
    config = dme_config.TrainingConfig()
    with pytest.raises(dme_config.TrainingConfigError, match="is not a TOML value"):
        dme_config.with_settings(config, [f"gamma={ARRAYS}"])


def test_a_deep_checkpoint_metadata_file_is_a_checkpoint_error(tmp_path: Path) -> None:
    _json(tmp_path / checkpoints.CHECKPOINT, checkpoints.META)
    with pytest.raises(ValueError, match="not a checkpoint's metadata"):
        checkpoints.read(tmp_path, 0, lambda config: True, ValueError)
