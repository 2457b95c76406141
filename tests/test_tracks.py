"""The tracks beyond usar-v1: the floor-plan generator, manifests of several generators and
shapes, and every bundled baseline playing on every frozen dataset."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from benchmark import PACKAGE_ROOT
from benchmark.api.protocol import START_CORNERS, Rules, corner_starts
from benchmark.dataset import (
    MANIFEST_NAME,
    SPECS,
    USAR_V1,
    DatasetError,
    DatasetSpec,
    build_dataset,
    list_datasets,
    load_dataset,
)
from benchmark.dataset.floorplan import Layout, generate_floorplan
from benchmark.dataset.generate import FLOORPLAN_LAYOUT, IDEAL
from benchmark.dataset.manifest import ClutteredPart, FloorplanPart, MixedGenerator
from benchmark.harness.submission import MANIFEST_NAME as SUBMISSION_MANIFEST
from benchmark.harness.submission import load_submission, read_manifest
from benchmark.sim.episode import run_episode
from benchmark.sim.maps import FREE, OBSTACLE, check_map, free_components

LAYOUT = FLOORPLAN_LAYOUT.to_layout()


def corners(h: int, w: int) -> list[tuple[int, int]]:
    return [cell for corner in START_CORNERS for cell in corner_starts(h, w, corner)]


# ------------------------------------------------------------------------------ floor plans


@pytest.mark.parametrize("shape", [(40, 40), (23, 57), (64, 48)])
def test_floor_plans_are_valid_and_reproducible(shape: tuple[int, int]) -> None:
    for seed in range(8):
        a, _ = generate_floorplan(np.random.default_rng(seed), shape, LAYOUT, corners(*shape))
        b, _ = generate_floorplan(np.random.default_rng(seed), shape, LAYOUT, corners(*shape))
        assert a.shape == shape and a.dtype == np.int8
        assert a.tobytes() == b.tobytes()
        check_map(a, corners(*shape))
    other, _ = generate_floorplan(np.random.default_rng(99), shape, LAYOUT)
    assert other.tobytes() != a.tobytes()


def corridor_bands(grid: np.ndarray, width: int) -> list[int]:
    """Rows k such that rows k..k+width-1 are free end to end and the rows either side are
    mostly wall: a corridor across the whole map."""
    free_rows = (grid == FREE).all(axis=1)
    walls = (grid == OBSTACLE).mean(axis=1)
    h = grid.shape[0]
    return [
        k
        for k in range(1, h - width)
        if free_rows[k : k + width].all() and walls[k - 1] > 0.5 and walls[k + width] > 0.5
    ]


def test_large_plans_have_a_corridor_across_and_small_plans_none() -> None:
    for seed in range(6):
        grid, _ = generate_floorplan(np.random.default_rng(seed), (40, 40), LAYOUT)
        bands = corridor_bands(grid, LAYOUT.corridor_width) + corridor_bands(
            grid.T, LAYOUT.corridor_width
        )
        assert len(bands) >= 1, seed
    small = Layout(min_room=4, max_room=9, corridor_min=60, corridor_width=3)
    grid, _ = generate_floorplan(np.random.default_rng(0), (40, 40), small)
    assert corridor_bands(grid, 3) == corridor_bands(grid.T, 3) == []


def test_doors_join_every_room_into_a_tree_without_extra_doors() -> None:
    layout = dataclasses.replace(LAYOUT, extra_doors=0.0, corridor_min=200, door_width=1)
    grid, _ = generate_floorplan(np.random.default_rng(3), (30, 30), layout)
    # A door of width 1 is a wall-line cell left free with free cells on two opposite sides;
    # closing all of them must leave one free component per room, rooms = doors + 1 (a tree).
    h, w = grid.shape
    doors = []
    for r in range(h):
        for c in range(w):
            if grid[r, c] != FREE:
                continue
            ns = 0 < r < h - 1 and grid[r - 1, c] == FREE == grid[r + 1, c]
            ew = 0 < c < w - 1 and grid[r, c - 1] == FREE == grid[r, c + 1]
            side_walls_ew = 0 < c < w - 1 and grid[r, c - 1] == OBSTACLE == grid[r, c + 1]
            side_walls_ns = 0 < r < h - 1 and grid[r - 1, c] == OBSTACLE == grid[r + 1, c]
            if (ns and side_walls_ew) or (ew and side_walls_ns):
                doors.append((r, c))
    closed = grid.copy()
    for cell in doors:
        closed[cell] = OBSTACLE
    rooms = int(free_components(closed).max())
    assert rooms > 3 and rooms == len(doors) + 1


def test_layout_parameters_are_checked() -> None:
    with pytest.raises(ValueError, match="max_room must be at least"):
        Layout(min_room=5, max_room=9)
    with pytest.raises(ValueError, match="min_room must be at least 2"):
        Layout(min_room=1, max_room=9)


# ------------------------------------------------------------------------------ manifests

MIXED = DatasetSpec(
    id="mixed-v1",
    version=1,
    protocol=USAR_V1.protocol,
    generator=MixedGenerator(
        name="mixed",
        seed=5,
        parts=(
            ClutteredPart(
                name="cluttered", shape=(9, 7), density_range=(0.2, 0.3), n_train=1, n_test=2
            ),
            FloorplanPart(
                name="floorplan",
                shape=(14, 16),
                layout=FLOORPLAN_LAYOUT.model_copy(update={"min_room": 2, "max_room": 6}),
                n_train=1,
                n_test=1,
            ),
        ),
    ),
    rules=USAR_V1.rules.model_copy(update={"t_max": 15}),
    conditions=USAR_V1.conditions[:1],
    start_corners=START_CORNERS,
    replicates=1,
)


def test_a_dataset_of_several_kinds_and_shapes_builds_and_verifies(tmp_path: Path) -> None:
    ds = load_dataset(build_dataset(MIXED, tmp_path / "mixed-v1"), verify=True)
    shapes = [ds.map("test", i).shape for i in range(3)]
    assert shapes == [(9, 7), (9, 7), (14, 16)] == [ds.map_shape("test", i) for i in range(3)]
    assert ds.map("train", 1).shape == (14, 16)
    assert ds.episode(ds.episode_keys("test")[-1]).starts == corner_starts(14, 16, "bottom-right")
    with pytest.raises(DatasetError, match=r"several shapes \(9x7, 14x16\)"):
        _ = ds.manifest.generator.shape
    # Training needs one shape (fixed observation spaces): the env says so, naming the dataset.
    from benchmark.envs.exploration import ExplorationEnv

    with pytest.raises(DatasetError, match=r"mixed-v1: ExplorationEnv needs maps of one shape"):
        ExplorationEnv(ds)


def test_map_metadata_is_checked_by_how_the_map_was_made(tmp_path: Path) -> None:
    root = build_dataset(MIXED, tmp_path / "mixed-v1")
    manifest = json.loads((root / MANIFEST_NAME).read_text())
    floorplan = manifest["maps"][1]  # train map 1, a floor plan: density is its obstacle share
    floorplan["density"] += 0.01
    clutter = manifest["maps"][2]  # test map 0, clutter: density drawn within the range
    clutter["density"] = 0.5
    (root / MANIFEST_NAME).write_text(json.dumps(manifest, indent=2) + "\n")
    with pytest.raises(DatasetError) as exc:
        load_dataset(root).verify()
    message = str(exc.value)
    assert "maps/train/001.txt (maps entry train/1): field 'density' is not obstacles / 224" in (
        message
    )
    assert "maps/test/000.txt (maps entry test/0): field 'density' 0.5 outside [0.2, 0.3)" in (
        message
    )


def test_a_bad_generator_field_names_the_field(tmp_path: Path) -> None:
    root = tmp_path / "floorplan-v1"
    shutil.copytree(PACKAGE_ROOT / "datasets" / "floorplan-v1", root)
    text = (root / MANIFEST_NAME).read_text()
    (root / MANIFEST_NAME).write_text(text.replace('"min_room": 4', '"min_room": 9', 1))
    with pytest.raises(DatasetError, match=r"field 'generator\.layout': .*max_room must be"):
        load_dataset(root)
    (root / MANIFEST_NAME).write_text(text.replace('"name": "floorplan"', '"name": "maze"', 1))
    with pytest.raises(DatasetError, match=r"field 'generator': .*'usar-cluttered', 'floorplan'"):
        load_dataset(root)


def test_the_new_tracks_are_defined_as_frozen() -> None:
    for name in ("floorplan-v1", "large-v1"):
        ds = load_dataset(name)
        assert ds.manifest.spec() == SPECS[name]
    fp = load_dataset("floorplan-v1")
    assert fp.conditions[0] == IDEAL and [c.name for c in fp.conditions[1:]] == [
        "comm-100",
        "comm-80",
        "comm-50",
        "comm-0",
    ]
    large = load_dataset("large-v1")
    sizes = sorted({large.map_shape("test", i) for i in range(large.split_size("test"))})
    assert sizes == [(100, 100), (200, 200)]


# --------------------------------------------------------------- every baseline, every track

BASELINES = sorted(p.parent for p in (PACKAGE_ROOT / "baselines").glob(f"*/{SUBMISSION_MANIFEST}"))
DATASETS = [d for d in list_datasets() if d not in ("usar-v1", "usar-v2", "floorplan-v2")]
"""Every track but usar-v1, whose short episodes of every baseline are in test_baselines.py, and
the v2 versions, whose maps are v1's (tests/test_validation_split.py)."""


@pytest.mark.parametrize("dataset", DATASETS)
@pytest.mark.parametrize("folder", BASELINES, ids=[p.name for p in BASELINES])
def test_every_baseline_plays_every_track(folder: Path, dataset: str) -> None:
    manifest = read_manifest(folder)
    if not manifest.meant_for(dataset):
        pytest.skip(f"{manifest.name} has no weights for {dataset} (trained_on)")
    sub = load_submission(folder)
    ds = load_dataset(dataset)
    sizes = [ds.map("test", i).size for i in range(ds.split_size("test"))]
    largest = int(np.argmax(sizes))
    key = next(k for k in ds.episode_keys("test") if k.map_index == largest)
    # Ten steps on the track's largest test map: a shorter schedule, so not the frozen digest.
    spec = dataclasses.replace(ds.episode(key), rules=Rules(t_max=10), schedule_digest=None)
    result = run_episode(sub.factory, spec)
    assert result.error is None, result.error
    assert result.trajectory.steps == 10
    moved = np.abs(np.diff(result.trajectory.positions, axis=0)).sum()
    assert moved > 0, "no robot moved in ten steps"


def test_speed_per_track_covers_every_map_size_and_every_episode(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from benchmark.cli.app import app
    from benchmark.perf.tracks import protocol_time, specs_by_shape, track_rates

    ds = load_dataset(build_dataset(MIXED, tmp_path / "mixed-v1"))
    groups = specs_by_shape(ds)
    assert {shape: len(specs) for shape, specs in groups.items()} == {(9, 7): 8, (14, 16): 4}
    assert all(s.grid.shape == shape for shape, specs in groups.items() for s in specs)
    nf = load_submission(PACKAGE_ROOT / "baselines" / "nearest_frontier").factory
    rates = track_rates(ds, nf, "nf", repeats=1, every=2)
    assert [(r.label, r.episodes) for r in rates] == [
        ("nf, mixed-v1 9x7", 4),
        ("nf, mixed-v1 14x16", 2),
    ]
    walk = protocol_time(PACKAGE_ROOT / "baselines" / "random_walk", ds)
    assert (walk.episodes, walk.team_steps) == (12, 12 * 15)  # never done in 15 steps: T_max each

    runner = CliRunner()
    root = str(ds.root)
    result = runner.invoke(app, ["dataset", "speed", root, "--protocol", "random_walk"])
    assert result.exit_code == 0 and "random_walk" in result.output, result.output
    # A method with weights per track only is skipped on another dataset, saying why.
    result = runner.invoke(app, ["dataset", "speed", root, "--protocol", "dme_drl"],
                           env={"COLUMNS": "400"})  # fmt: skip
    assert result.exit_code == 0
    assert "skipped dme_drl" in result.output and "none for dataset 'mixed-v1'" in result.output
    result = runner.invoke(app, ["dataset", "speed", root, "--protocol", "nope"])
    assert result.exit_code == 1 and "no baseline 'nope'" in result.output
    png = tmp_path / "sheet.png"
    result = runner.invoke(app, ["dataset", "sheet", root, "--png", str(png), "--count", "9"])
    assert result.exit_code == 0, result.output
    from PIL import Image

    with Image.open(png) as image:
        assert image.width > image.height  # the three test maps in one row
