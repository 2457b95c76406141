"""``mre-bench train`` and ``train-compare`` dispatch on ``training.toml``'s ``algorithm``: MAPPO's
submission trains with TorchRL, and without the ``marl`` extra the command says which module is
missing and how to install it (this file needs no TorchRL; the training's own tests are in
``tests/test_mappo_training.py``)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from benchmark import PACKAGE_ROOT
from benchmark.cli.app import app
from benchmark.cli.train_mappo import is_mappo
from benchmark.mappo.config import MappoConfigError, load_config
from benchmark.mappo.extra import MissingExtraError, require_marl

MAPPO = PACKAGE_ROOT / "baselines" / "mappo"


def test_the_dispatch_reads_the_algorithm_field(tmp_path: Path) -> None:
    assert is_mappo(MAPPO / "usar-v1")
    (dme_track,) = list((PACKAGE_ROOT / "baselines" / "dme_drl").glob("usar-*/training.toml"))
    assert not is_mappo(dme_track.parent)
    assert not is_mappo(tmp_path)  # no training.toml: the DME-DRL path reports it
    (tmp_path / "training.toml").write_text("algorithm = [")
    assert not is_mappo(tmp_path)


def test_without_torchrl_training_names_the_missing_extra(monkeypatch, tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "torchrl", None)  # import torchrl now raises ImportError
    with pytest.raises(MissingExtraError, match=r"needs the 'marl' extra \(torchrl is not"):
        require_marl()
    result = CliRunner().invoke(app, ["train", str(MAPPO), "--dataset", "usar-v1",
                                      "--out", str(tmp_path / "run")])  # fmt: skip
    output = " ".join(result.output.split())  # as written, whatever width the console wraps at
    assert result.exit_code == 2
    assert "needs the 'marl' extra (torchrl is not installed" in output
    assert "pip install -e '.[marl]'" in output


def test_a_bad_mappo_config_names_file_and_field(tmp_path: Path) -> None:
    (tmp_path / "training.toml").write_text('algorithm = "mappo"\nlr = -1\nbatch = 3\n')
    with pytest.raises(MappoConfigError) as info:
        load_config(tmp_path)
    message = str(info.value)
    assert "training.toml" in message and "lr" in message and "batch" in message
    result = CliRunner().invoke(app, ["train", str(MAPPO), "--dataset", "usar-v1",
                                      "--device", "cuda"])  # fmt: skip
    assert result.exit_code == 2 and "MAPPO trains on the CPU" in " ".join(result.output.split())


def test_the_shipped_config_is_the_runs(tmp_path: Path) -> None:
    config = load_config(MAPPO / "usar-v1")
    assert (config.dataset, config.reward, config.algorithm) == ("usar-v1", "explore-team", "mappo")
    assert (config.observation_format, config.action_format) == ("flat", "directions")
    rows = (MAPPO / "usar-v1" / "training" / "log.csv").read_text().splitlines()
    assert len(rows) == 1 + config.iterations
