"""`mre-bench dataset import`: users' own maps become a dataset every command takes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from benchmark import PACKAGE_ROOT
from benchmark.cli.app import app
from benchmark.dataset import DatasetError, load_dataset, rebuild_and_compare
from benchmark.dataset.importer import ImportOptions, import_dataset, read_map_file
from benchmark.sim.maps import MapError, to_text

TINY = ImportOptions(conditions="ideal", start_corners=("top-left",), replicates=1, t_max=60)


def room(h: int, w: int, wall_col: int | None = None) -> np.ndarray:
    """An open room, optionally split by a wall with a door two cells from the bottom."""
    grid = np.zeros((h, w), dtype=np.int8)
    if wall_col is not None:
        grid[:, wall_col] = 1
        grid[h - 3, wall_col] = 0
    return grid


def save_png(grid: np.ndarray, path: Path, dark: int = 0, light: int = 255) -> None:
    pixels = np.where(grid == 1, dark, light).astype(np.uint8)
    Image.fromarray(np.stack([pixels] * 3, axis=-1)).save(path)


def test_each_format_reads_as_the_same_grid(tmp_path: Path) -> None:
    grid = room(6, 9, wall_col=4)
    save_png(grid, tmp_path / "a.png", dark=90, light=200)  # mid-grey threshold, not pure black
    np.save(tmp_path / "b.npy", grid.astype(bool))
    (tmp_path / "c.txt").write_text(to_text(grid))
    for name in ("a.png", "b.npy", "c.txt"):
        np.testing.assert_array_equal(read_map_file(tmp_path / name), grid)
    np.save(tmp_path / "bad.npy", grid * 2)
    with pytest.raises(MapError, match=r"only 0 \(free\) and 1"):
        read_map_file(tmp_path / "bad.npy")
    np.save(tmp_path / "cube.npy", np.zeros((2, 2, 2)))
    with pytest.raises(MapError, match="2-D array"):
        read_map_file(tmp_path / "cube.npy")
    (tmp_path / "fake.png").write_text("not an image")
    with pytest.raises(MapError, match="not a readable PNG"):
        read_map_file(tmp_path / "fake.png")


def test_invalid_maps_are_reported_by_file_and_nothing_is_written(tmp_path: Path) -> None:
    src = tmp_path / "maps"
    src.mkdir()
    np.save(src / "good.npy", room(8, 8))
    np.save(src / "again.npy", room(8, 8))
    blocked = room(8, 8)
    blocked[0, 0] = 1
    np.save(src / "blocked.npy", blocked)
    walled = room(8, 8, wall_col=4)
    walled[5, 4] = 1  # the door closed: two rooms, no way between
    np.save(src / "walled.npy", walled)
    out = tmp_path / "out"
    with pytest.raises(DatasetError) as exc:
        import_dataset(src, "mine", out, TINY)
    lines = str(exc.value).splitlines()
    assert lines == [
        f"{src}: 3 map(s) refused",
        f"{src / 'blocked.npy'}: start cell (0, 0) is an obstacle; --repair clears start cells "
        "and fills walled-off cells",
        f"{src / 'good.npy'}: the same map as {src / 'again.npy'}",
        f"{src / 'walled.npy'}: free cells must form one 8-connected component, found 2; "
        "--repair clears start cells and fills walled-off cells",
    ]
    assert not out.exists()


def test_repair_only_when_asked_and_recorded(tmp_path: Path) -> None:
    src = tmp_path / "maps"
    src.mkdir()
    enclave = room(8, 10)
    enclave[3:6, 3:6] = 1
    enclave[4, 4] = 0  # one free cell inside a block
    enclave[0, 0] = 1  # and a start cell blocked
    np.save(src / "enclave.npy", enclave)
    with pytest.raises(DatasetError, match=r"enclave\.npy: start cell"):
        import_dataset(src, "mine", tmp_path / "out", TINY)
    repair = ImportOptions(**{**TINY.__dict__, "repair": True})
    ds = load_dataset(import_dataset(src, "mine", tmp_path / "out", repair), verify=True)
    fixed = ds.map("test", 0)
    assert fixed[4, 4] == 1 and fixed[0, 0] == 0 and int(fixed.sum()) == int(enclave.sum())
    assert ds.manifest.generator.test[0].repaired  # type: ignore[union-attr]
    apart = room(8, 10, wall_col=5)
    apart[5, 5] = 1
    np.save(src / "enclave.npy", apart)
    with pytest.raises(DatasetError, match="cannot repair: the start corners lie in separate"):
        import_dataset(src, "mine", tmp_path / "again", ImportOptions(repair=True))


def test_splits_from_subfolders_and_a_byte_identical_rebuild(tmp_path: Path) -> None:
    src = tmp_path / "maps"
    (src / "train").mkdir(parents=True)
    (src / "test").mkdir()
    np.save(src / "train" / "t0.npy", room(7, 9, wall_col=3))
    save_png(room(12, 10, wall_col=6), src / "test" / "b.png")
    (src / "test" / "a.txt").write_text(to_text(room(9, 9, wall_col=5)))
    (src / "test" / "notes.md").write_text("not a map: ignored")
    root = import_dataset(src, "mine-v2", tmp_path / "mine-v2", ImportOptions())
    ds = load_dataset(root, verify=True)
    m = ds.manifest
    assert (m.id, m.version, ds.split_size("train"), ds.split_size("test")) == ("mine-v2", 2, 1, 2)
    assert [e.source for e in m.generator.test] == ["test/a.txt", "test/b.png"]  # type: ignore[union-attr]
    assert ds.map_shape("test", 1) == (12, 10) and ds.map_shape("train", 0) == (7, 9)
    assert [c.name for c in ds.conditions] == ["ideal", "comm-100", "comm-80", "comm-50", "comm-0"]
    assert ds.rules.t_max == 300 and ds.n_episodes("test") == 2 * 5 * 4 * 3
    assert rebuild_and_compare(root) == []
    # The maps are their own source: a changed map rebuilds into a manifest that differs.
    (root / "maps/test/000.txt").write_text(to_text(room(9, 9)))
    assert rebuild_and_compare(root) == [
        "manifest.json: differs from the frozen copy (fields files, maps)"
    ]


def test_an_imported_dataset_runs_scores_and_builds_a_leaderboard(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    src = tmp_path / "maps"
    src.mkdir()
    np.save(src / "one.npy", room(10, 12, wall_col=6))
    save_png(room(11, 11, wall_col=4), src / "two.png")
    datasets = tmp_path / "datasets"
    monkeypatch.setenv("MRE_BENCH_DATASETS", str(datasets))
    runner = CliRunner()

    def ok(*args: str) -> str:
        result = runner.invoke(app, list(args))
        assert result.exit_code == 0, result.output
        return result.output

    args = ["--name", "mine", "--conditions", "ideal", "--corners", "top-left"]
    assert "IMPORTED mine-v1" in ok("dataset", "import", str(src), *args, "--replicates", "1")
    assert "mine-v1" in ok("dataset", "list")
    ok("dataset", "verify", "mine-v1")
    ok("dataset", "build", "mine-v1")
    subs = tmp_path / "subs"
    for name in ("nearest_frontier", "random_walk"):
        out = subs / name / "runs" / "mine-v1-test"
        ok("run", str(PACKAGE_ROOT / "baselines" / name), "--dataset", "mine-v1",
           "--workers", "1", "--out", str(out))  # fmt: skip
        ok("verify", str(out), "--all")
    scores = tmp_path / "scores.json"
    ok("score", str(subs), "--out", str(scores))
    data = json.loads(scores.read_text())
    assert {(e["name"], e["dataset"]) for e in data["entries"]} == {
        ("nearest_frontier", "mine-v1"),
        ("random_walk", "mine-v1"),
    }
    assert [(r["dataset"], r["condition"]) for r in data["rankings"]] == [("mine-v1", "ideal")]
    assert [r["name"] for r in data["rankings"][0]["rows"]] == ["nearest_frontier", "random_walk"]
    site = tmp_path / "site"
    ok("leaderboard", "build", "--scores", str(scores), "--records", str(subs), "--out",
       str(site), "--replays", "0", "--in-process", "--workers", "1")  # fmt: skip
    assert "mine-v1" in (site / "index.html").read_text()
