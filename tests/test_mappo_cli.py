"""``mre-bench train`` and ``train-compare`` dispatch on ``training.toml``'s ``algorithm``:
MAPPO's submission trains with PyTorch alone; a bad configuration names the file and field, and
a device this machine lacks is refused by name before anything is built."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from benchmark import PACKAGE_ROOT
from benchmark.cli.app import app
from benchmark.cli.train_mappo import is_mappo
from benchmark.mappo.config import MappoConfigError, load_config

MAPPO = PACKAGE_ROOT / "baselines" / "mappo"


def _output(result) -> str:  # type: ignore[no-untyped-def]
    # As written, whatever width the console wraps its error box at.
    return " ".join(result.output.replace("│", " ").split())


def test_the_dispatch_reads_the_algorithm_field(tmp_path: Path) -> None:
    assert is_mappo(MAPPO / "usar-v2")
    (dme_track,) = list((PACKAGE_ROOT / "baselines" / "dme_drl").glob("usar-*/training.toml"))
    assert not is_mappo(dme_track.parent)
    assert not is_mappo(tmp_path)  # no training.toml: the DME-DRL path reports it
    (tmp_path / "training.toml").write_text("algorithm = [")
    assert not is_mappo(tmp_path)


def test_a_bad_mappo_config_names_file_and_field(tmp_path: Path) -> None:
    (tmp_path / "training.toml").write_text('algorithm = "mappo"\nlr = -1\nbatch = 3\n')
    with pytest.raises(MappoConfigError) as info:
        load_config(tmp_path)
    message = str(info.value)
    assert "training.toml" in message and "lr" in message and "batch" in message


@pytest.mark.parametrize(("device", "says"), [("cuda:7", "sees no CUDA device"),
                                              ("tpu", "is not a PyTorch device")])  # fmt: skip
def test_a_device_this_machine_lacks_is_refused_by_name(
    tmp_path: Path, device: str, says: str
) -> None:
    pytest.importorskip("torch")
    import torch

    if torch.cuda.is_available() and device.startswith("cuda"):
        pytest.skip("this machine has a CUDA device")
    result = CliRunner().invoke(app, ["train", str(MAPPO), "--dataset", "usar-v2", "--device",
                                      device, "--out", str(tmp_path / "run")])  # fmt: skip
    assert result.exit_code == 2
    assert "--device" in _output(result) and repr(device) in _output(result)
    assert says in _output(result)
    assert not (tmp_path / "run" / "log.csv").exists()


def test_the_shipped_config_is_the_runs() -> None:
    config = load_config(MAPPO / "usar-v2")
    assert (config.dataset, config.reward, config.algorithm) == ("usar-v2", "score", "mappo")
    for run in sorted((MAPPO / "usar-v2" / "training").glob("run-*")):
        rows = (run / "log.csv").read_text().splitlines()
        assert 1 < len(rows) <= 1 + config.iterations, run
