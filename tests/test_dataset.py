"""The frozen datasets: every file pinned, every map valid, every schedule reproducible.

Tests that hold for any dataset run on every folder :func:`list_datasets` finds, so adding a
dataset adds its checks; the tests of ``usar-v1`` pin its definition. Tampering happens in copies
under ``tmp_path``, never in ``datasets/``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import shutil
from pathlib import Path

import numpy as np
import pytest

from benchmark.api.geometry import sight_table
from benchmark.api.protocol import (
    PROTOCOL_VERSION,
    START_CORNERS,
    USAR_CONDITIONS,
    Rules,
    corner_starts,
)
from benchmark.dataset import (
    MANIFEST_NAME,
    SPLITS,
    USAR_V1,
    Dataset,
    DatasetError,
    DatasetSpec,
    GeneratorSpec,
    build_dataset,
    datasets_root,
    diff_trees,
    list_datasets,
    load_dataset,
    rebuild_and_compare,
)
from benchmark.dataset.generate import keep_free, map_stream, record_problems, schedule_id
from benchmark.sim.maps import check_map, explorable_mask, from_text, generate_cluttered, to_text
from benchmark.sim.schedule import EpisodeKey

REPO = Path(__file__).resolve().parents[1]
DATASETS = list_datasets()

TINY = DatasetSpec(
    id="tiny-v1",
    version=1,
    protocol=PROTOCOL_VERSION,
    generator=GeneratorSpec(
        name="usar-cluttered", seed=7, shape=(8, 8), density_range=(0.2, 0.3), n_train=3, n_test=2
    ),
    rules=USAR_V1.rules.model_copy(update={"t_max": 20}),
    conditions=USAR_V1.conditions[:2],
    start_corners=START_CORNERS[:2],
    replicates=2,
)
"""A dataset small enough to build in milliseconds."""


@pytest.fixture(scope="module")
def usar() -> Dataset:
    return load_dataset("usar-v1")


@pytest.fixture(scope="module", params=DATASETS)
def dataset(request: pytest.FixtureRequest) -> Dataset:
    return load_dataset(request.param)


def copy_of(ds: Dataset, tmp: Path) -> Path:
    dst = tmp / ds.id
    shutil.copytree(ds.root, dst)
    return dst


def replace_in(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert text.count(old) == 1, f"{old!r} should occur once in {path}"
    path.write_text(text.replace(old, new))


# ------------------------------------------------------------------------------ registry


def test_datasets_are_found_in_the_repository() -> None:
    assert datasets_root() == REPO / "datasets"
    assert "usar-v1" in DATASETS


def test_datasets_root_follows_the_environment(tmp_path: Path, monkeypatch, usar) -> None:
    copy_of(usar, tmp_path)
    monkeypatch.setenv("MRE_BENCH_DATASETS", str(tmp_path))
    assert datasets_root() == tmp_path.resolve()
    assert list_datasets() == ["usar-v1"]
    assert load_dataset("usar-v1").root == tmp_path.resolve() / "usar-v1"


def test_unknown_dataset_lists_the_available_ones() -> None:
    with pytest.raises(DatasetError, match=r"unknown dataset 'usar-v9'.*available: .*usar-v1"):
        load_dataset("usar-v9")


# ------------------------------------------------------------------------- every dataset


def test_every_file_hash_matches(dataset: Dataset) -> None:
    listed = set(dataset.manifest.files)
    assert {m.path for m in dataset.manifest.maps} == listed
    for rel, digest in dataset.manifest.files.items():
        assert hashlib.sha256((dataset.root / rel).read_bytes()).hexdigest() == digest, rel


def test_every_map_is_valid_and_matches_its_metadata(dataset: Dataset) -> None:
    m = dataset.manifest
    for split in SPLITS:
        for i in range(dataset.split_size(split)):
            grid, rec = dataset.map(split, i), dataset.record(split, i)
            assert grid.shape == dataset.map_shape(split, i) and grid.dtype == np.int8
            check_map(grid, keep_free(m, grid.shape))
            assert int(grid.sum()) == rec.obstacles
            assert int(explorable_mask(grid).sum()) == rec.explorable
            assert record_problems(m, rec, grid) == []


def test_splits_are_disjoint(dataset: Dataset) -> None:
    def maps(split: str) -> set[bytes]:
        return {dataset.map(split, i).tobytes() for i in range(dataset.split_size(split))}

    train, test = maps("train"), maps("test")
    assert len(train) == dataset.split_size("train") and len(test) == dataset.split_size("test")
    assert not train & test


def test_verify_passes_on_the_frozen_copy(dataset: Dataset) -> None:
    calls: list[tuple[int, int]] = []
    dataset.verify(progress=lambda done, total: calls.append((done, total)))
    assert calls[-1] == (len(dataset.manifest.schedules),) * 2


def test_build_reproduces_the_frozen_copy_byte_for_byte(dataset: Dataset, tmp_path: Path) -> None:
    assert rebuild_and_compare(dataset.root, tmp_path / "rebuilt") == []
    assert (tmp_path / "rebuilt" / MANIFEST_NAME).read_bytes() == (
        dataset.root / MANIFEST_NAME
    ).read_bytes()


# -------------------------------------------------------------------------------- usar-v1


def test_usar_v1_is_the_protocol_dataset(usar: Dataset) -> None:
    m = usar.manifest
    assert (m.id, m.version, m.protocol) == ("usar-v1", 1, PROTOCOL_VERSION)
    assert m.spec() == USAR_V1, "the frozen manifest and its definition in code disagree"
    assert m.generator.shape == (20, 20) and m.generator.density_range == (0.30, 0.40)
    assert (usar.split_size("train"), usar.split_size("test")) == (100, 10)
    assert usar.rules == Rules()
    assert usar.conditions == USAR_CONDITIONS
    assert m.start_corners == START_CORNERS and m.replicates == 3
    assert len(m.files) == 110 and len(m.schedules) == 5280
    assert [f.name for f in dataclasses.fields(Rules)] == list(type(m.rules).model_fields)


def test_maps_are_text_files_regenerable_from_their_own_stream(usar: Dataset) -> None:
    text = (usar.root / "maps/test/004.txt").read_text()
    assert text == to_text(usar.map("test", 4)) and set(text) == {".", "#", "\n"}
    np.testing.assert_array_equal(from_text(text), usar.map("test", 4))
    g, rec = usar.manifest.generator, usar.record("test", 4)
    grid, density, rejected = generate_cluttered(
        map_stream(g.seed, "test", 4, rec.attempt),
        g.shape,
        g.density_range,
        keep_free(usar.manifest),
    )
    np.testing.assert_array_equal(grid, usar.map("test", 4))
    assert (density, rejected) == (rec.density, rec.rejected)


def test_episode_keys_cover_the_test_protocol(usar: Dataset) -> None:
    keys = usar.episode_keys("test")
    assert len(keys) == len(set(keys)) == 480 == usar.n_episodes("test")
    assert keys[0] == EpisodeKey("test", 0, 0, 0, 0)
    assert keys[-1] == EpisodeKey("test", 9, 3, 3, 2)
    assert keys == sorted(keys, key=lambda k: (k.map_index, k.condition, k.start, k.replicate))
    assert len(usar.episode_keys("train")) == 4800


def test_episode_schedules_match_the_manifest(usar: Dataset) -> None:
    for key in usar.episode_keys("test"):
        spec = usar.episode(key)
        assert spec.schedule().digest() == usar.manifest.schedules[schedule_id(usar.manifest, key)]
    assert (
        schedule_id(usar.manifest, EpisodeKey("test", 3, 1, 0, 1)) == "test/003/comm-80/top-left/1"
    )


def test_episode_spec_is_complete(usar: Dataset) -> None:
    key = EpisodeKey("test", 2, usar.condition_index("comm-50"), 3, 1)
    spec = usar.episode(key)
    np.testing.assert_array_equal(spec.grid, usar.map("test", 2))
    assert spec.starts == corner_starts(20, 20, "bottom-right")
    assert spec.condition == USAR_CONDITIONS[2] and spec.rules == Rules()
    assert spec.schedule_seed.spawn_key == key.schedule_seed(usar.seed).spawn_key
    assert [s.spawn_key for s in spec.policy_seeds] == [
        key.policy_seed(usar.seed, r).spawn_key for r in range(3)
    ]
    assert spec.sight is not None
    np.testing.assert_array_equal(spec.sight, sight_table(spec.grid, 4))
    spec.grid[0, 0] = 1  # each episode gets its own copy; the dataset's cache is read-only
    assert usar.map("test", 2)[0, 0] == 0 and not usar.map("test", 2).flags.writeable


def test_lookups_fail_clearly(usar: Dataset) -> None:
    with pytest.raises(DatasetError, match=r"unknown condition 'comm-90'.*comm-80"):
        usar.condition_index("comm-90")
    with pytest.raises(DatasetError, match="unknown split 'val'"):
        usar.episode_keys("val")
    with pytest.raises(DatasetError, match="no test map 10"):
        usar.map("test", 10)
    with pytest.raises(DatasetError, match="replicate=3"):
        usar.episode(EpisodeKey("test", 0, 0, 0, 3))


# ----------------------------------------------------------------------------- tampering


def test_verify_reports_every_problem_by_name(usar: Dataset, tmp_path: Path) -> None:
    root = copy_of(usar, tmp_path)
    tampered = root / "maps/test/003.txt"
    data = bytearray(tampered.read_bytes())
    data[5] = ord("#") if data[5] == ord(".") else ord(".")
    tampered.write_bytes(bytes(data))
    (root / "maps/train/050.txt").unlink()
    (root / "maps/test/extra.txt").write_text("....\n")
    sid = "test/003/comm-80/top-left/1"
    replace_in(root / MANIFEST_NAME, usar.manifest.schedules[sid], "0" * 64)

    ds = load_dataset(root)
    with pytest.raises(DatasetError, match=r"maps/test/003\.txt: sha256") as exc:
        ds.map("test", 3)
    with pytest.raises(DatasetError) as exc:
        ds.verify()
    lines = str(exc.value).splitlines()
    assert lines[0].startswith(f"{root}: ") and "problem(s)" in lines[0]
    assert any("maps/test/003.txt: sha256 does not match" in line for line in lines)
    assert any("maps/test/003.txt (maps entry test/3)" in line for line in lines)  # obstacle count
    assert any("maps/train/050.txt: listed in files, but missing" in line for line in lines)
    assert any("maps/test/extra.txt: not listed" in line for line in lines)
    assert any(f"schedule {sid}: regenerated digest" in line for line in lines)


def test_unknown_manifest_field_is_named(usar: Dataset, tmp_path: Path) -> None:
    root = copy_of(usar, tmp_path)
    replace_in(root / MANIFEST_NAME, '"seed": 20261214,', '"sead": 20261214,')
    with pytest.raises(DatasetError) as exc:
        load_dataset(root)
    message = str(exc.value)
    assert str(root / MANIFEST_NAME) in message
    assert "field 'generator.sead': Extra inputs are not permitted" in message
    assert "field 'generator.seed': Field required" in message


def test_wrong_type_in_the_manifest_is_named(usar: Dataset, tmp_path: Path) -> None:
    root = copy_of(usar, tmp_path)
    replace_in(root / MANIFEST_NAME, '"replicates": 3,', '"replicates": "3",')
    with pytest.raises(DatasetError, match=r"manifest\.json: field 'replicates': .*valid integer"):
        load_dataset(root)


def test_truncated_manifest_is_named(usar: Dataset, tmp_path: Path) -> None:
    root = copy_of(usar, tmp_path)
    text = (root / MANIFEST_NAME).read_text()
    (root / MANIFEST_NAME).write_text(text[: len(text) // 2])
    with pytest.raises(DatasetError, match=r"manifest\.json: not valid JSON: EOF .* line \d+"):
        load_dataset(root)


def test_a_missing_manifest_is_named(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match=r"empty/manifest\.json: no such manifest"):
        load_dataset(tmp_path / "empty")


def test_folder_name_must_match_the_id(usar: Dataset, tmp_path: Path) -> None:
    shutil.copytree(usar.root, tmp_path / "usar-v2")
    with pytest.raises(DatasetError, match=r"field 'id' is 'usar-v1', but the folder is 'usar-v2'"):
        load_dataset("usar-v2", root=tmp_path)


# ---------------------------------------------------------------------------------- build


def test_a_spec_builds_and_verifies(tmp_path: Path) -> None:
    root = build_dataset(TINY, tmp_path / "tiny-v1")
    ds = load_dataset(root, verify=True)
    assert len(ds.manifest.schedules) == (3 + 2) * 2 * 2 * 2
    assert ds.manifest.spec() == TINY
    assert diff_trees(build_dataset(ds.manifest, tmp_path / "again"), root) == []


def test_diff_names_the_files_that_differ(tmp_path: Path) -> None:
    a = build_dataset(TINY, tmp_path / "a")
    b = build_dataset(TINY, tmp_path / "b")
    (b / "maps/train/001.txt").write_text("#\n")
    (b / "maps/test/001.txt").unlink()
    replace_in(b / MANIFEST_NAME, '"replicates": 2,', '"replicates": 1,')
    assert diff_trees(a, b) == [
        "manifest.json: differs from the frozen copy (fields replicates)",
        "maps/test/001.txt: built, but not in the frozen copy",
        "maps/train/001.txt: differs from the frozen copy",
    ]


def test_build_never_overwrites(tmp_path: Path) -> None:
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("mine")
    with pytest.raises(DatasetError, match="refusing to overwrite"):
        build_dataset(TINY, tmp_path / "full")
    assert (tmp_path / "full" / "keep.txt").read_text() == "mine"


def test_a_repeated_map_is_redrawn_from_the_next_stream(tmp_path: Path, monkeypatch) -> None:
    from benchmark.dataset import generate

    first: dict[str, np.ndarray] = {}
    real = generate.generate_cluttered

    def repeat_first_map(rng, shape, density_range, keep_free, max_tries):
        grid, density, rejected = real(rng, shape, density_range, keep_free, max_tries)
        if "grid" not in first:
            first["grid"] = grid
        elif len(first) == 1:
            first["repeated"] = grid
            return first["grid"].copy(), density, rejected
        return grid, density, rejected

    monkeypatch.setattr(generate, "generate_cluttered", repeat_first_map)
    ds = load_dataset(build_dataset(TINY, tmp_path / "tiny-v1"))
    assert [m.attempt for m in ds.manifest.maps] == [0, 1, 0, 0, 0]
    assert not np.array_equal(ds.map("train", 0), ds.map("train", 1))
