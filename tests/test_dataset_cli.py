"""``mre-bench dataset``: the commands, their exit codes, and their messages for user mistakes."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from benchmark.cli import dataset as cli_dataset
from benchmark.dataset import (
    MANIFEST_NAME,
    SPECS,
    USAR_V1,
    DatasetSpec,
    GeneratorSpec,
    datasets_root,
    load_dataset,
)

runner = CliRunner()
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
TINY_SPEC = DatasetSpec(
    id="tiny-v1",
    version=1,
    protocol=USAR_V1.protocol,
    generator=GeneratorSpec(
        name="usar-cluttered", seed=3, shape=(6, 9), density_range=(0.1, 0.2), n_train=1, n_test=2
    ),
    rules=USAR_V1.rules,
    conditions=USAR_V1.conditions[:1],
    start_corners=USAR_V1.start_corners,
    replicates=1,
)


def invoke(*args: str):
    return runner.invoke(cli_dataset.app, list(args))


def test_list_shows_every_dataset() -> None:
    result = invoke("list")
    assert result.exit_code == 0, result.output
    assert "usar-v1" in result.output and "480" in result.output


def test_show_summarises_a_split() -> None:
    result = invoke("show", "usar-v1")
    assert result.exit_code == 0, result.output
    assert "seed 20261214" in result.output and "maps/test/009.txt" in result.output
    result = invoke("show", "usar-v1", "--split", "train", "--map", "42")
    assert result.exit_code == 0, result.output
    assert "maps/train/042.txt" in result.output
    assert (datasets_root() / "usar-v1/maps/train/042.txt").read_text() in result.output


def test_show_writes_a_png(tmp_path: Path) -> None:
    png = tmp_path / "map.png"
    result = invoke("show", "usar-v1", "--map", "3", "--png", str(png))
    assert result.exit_code == 0, result.output
    assert png.read_bytes()[:8] == PNG_SIGNATURE


def test_show_rejects_mistakes_without_a_traceback() -> None:
    for args, message in [
        (("show", "usar-v9"), "available: floorplan-v1, floorplan-v2, large-v1, usar-v1, usar-v2"),
        (("show", "usar-v1", "--split", "val"), "--split must be one of train, validation, test"),
        (("show", "usar-v1", "--map", "10"), "test has maps 0..9"),
        (("show", "usar-v1", "--png", "x.png"), "--png needs --map"),
    ]:
        result = invoke(*args)
        assert result.exit_code == 2, result.output
        assert message in result.output and "Traceback" not in result.output


def test_verify_passes_on_the_frozen_copy() -> None:
    result = invoke("verify", "usar-v1")
    assert result.exit_code == 0, result.output
    assert "OK usar-v1" in result.output and "5280 failure schedules" in result.output


def test_verify_fails_on_a_tampered_copy(tmp_path: Path) -> None:
    root = tmp_path / "usar-v1"
    shutil.copytree(datasets_root() / "usar-v1", root)
    path = root / "maps/test/007.txt"
    path.write_text(path.read_text().replace(".", "#", 1))
    result = invoke("verify", str(root))
    assert result.exit_code == 1, result.output
    assert "FAILED" in result.output and "maps/test/007.txt" in result.output


def test_verify_fails_on_a_broken_manifest(tmp_path: Path) -> None:
    root = tmp_path / "usar-v1"
    shutil.copytree(datasets_root() / "usar-v1", root)
    text = (root / MANIFEST_NAME).read_text()
    (root / MANIFEST_NAME).write_text(text.replace('"replicates"', '"replicate"'))
    result = invoke("verify", str(root))
    assert result.exit_code == 1, result.output
    assert "manifest.json: field 'replicate'" in result.output
    assert "Traceback" not in result.output


def test_build_proves_the_frozen_copy_reproducible(tmp_path: Path) -> None:
    result = invoke("build", "usar-v1", "--out", str(tmp_path / "rebuilt"))
    assert result.exit_code == 0, result.output
    assert "IDENTICAL usar-v1" in result.output


def test_build_names_the_files_that_differ(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(SPECS, TINY_SPEC.id, TINY_SPEC)
    frozen = tmp_path / "tiny-v1"
    assert invoke("build", TINY_SPEC.id, "--freeze", "--out", str(frozen)).exit_code == 0
    assert load_dataset(frozen, verify=True).manifest.spec() == TINY_SPEC
    (frozen / "maps/test/001.txt").write_text("#\n")
    result = invoke("build", str(frozen))
    assert result.exit_code == 1, result.output
    assert "DIFFERENT" in result.output and "maps/test/001.txt: differs" in result.output


def test_freeze_never_overwrites() -> None:
    result = invoke("build", "usar-v1", "--freeze")
    assert result.exit_code == 2, result.output
    assert "already exists; a frozen dataset never changes" in result.output
    result = invoke("build", "nope-v1", "--freeze")
    assert result.exit_code == 2 and "defined: " in result.output
    assert "usar-v1" in result.output.split("defined: ")[1]
