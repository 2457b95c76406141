"""Building a dataset from its spec: maps, file hashes, schedule digests, the manifest.

Every random number comes from a stream derived from the dataset seed by a spawn key, so any map
or schedule can be regenerated alone, and a build is byte-for-byte reproducible:

- map ``index`` of ``split``: ``SeedSequence(seed, spawn_key=(split code, index))``; if that map
  equals a map drawn before it (training maps first, then test maps), the next stream is
  ``spawn_key=(split code, index, 1)``, then ``(..., 2)`` and so on, and the manifest records the
  attempt used;
- the failure schedule and policy seeds of an episode: ``EpisodeKey.schedule_seed(seed)`` and
  ``EpisodeKey.policy_seed(seed, robot)`` in :mod:`benchmark.sim.schedule`, whose spawn keys are six
  or seven words long and so never meet a map stream's two or three.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np

from benchmark.api.protocol import corner_starts
from benchmark.dataset.base import DatasetError

# The bundled definitions were first defined here; they stay importable from this module.
from benchmark.dataset.bundled import FLOORPLAN_LAYOUT as FLOORPLAN_LAYOUT
from benchmark.dataset.bundled import FLOORPLAN_V1 as FLOORPLAN_V1
from benchmark.dataset.bundled import IDEAL as IDEAL
from benchmark.dataset.bundled import LARGE_V1 as LARGE_V1
from benchmark.dataset.bundled import SPECS as SPECS
from benchmark.dataset.bundled import USAR_V1 as USAR_V1
from benchmark.dataset.floorplan import generate_floorplan
from benchmark.dataset.generators import (
    ClutteredPart,
    GeneratorSpec,
    ImportedGenerator,
    MapPart,
    map_shape,
    part_of,
)
from benchmark.dataset.manifest import (
    MANIFEST_NAME,
    SPLITS,
    DatasetManifest,
    DatasetSpec,
    MapRecord,
    Split,
    dump_manifest,
    read_manifest,
)
from benchmark.sim.maps import (
    MapError,
    check_map,
    explorable_mask,
    from_text,
    generate_cluttered,
    to_text,
)
from benchmark.sim.schedule import SPLIT_CODES, EpisodeKey, make_schedule

Progress = Callable[[int, int], None]
"""Called as ``progress(done, total)`` while schedules are generated."""

MAX_ATTEMPTS = 100
"""Streams tried for one map before a build gives up on finding a map unlike the earlier ones."""


# ------------------------------------------------------------------------------------ naming


def map_path(split: str, index: int) -> str:
    """File of a map, relative to the dataset folder."""
    return f"maps/{split}/{index:03d}.txt"


def keep_free(spec: DatasetSpec, shape: tuple[int, int] | None = None) -> list[tuple[int, int]]:
    """Every start cell of every start corner of the dataset on a map of ``shape`` (default:
    the generator's one shape): these stay free on every map."""
    h, w = spec.generator.shape if shape is None else shape
    return [cell for corner in spec.start_corners for cell in corner_starts(h, w, corner)]


def episode_keys(spec: DatasetSpec, split: str) -> list[EpisodeKey]:
    """Every episode of ``split`` in protocol order: map, condition, start, replicate."""
    return [
        EpisodeKey(split, m, c, s, r)
        for m in range(spec.split_size(split))
        for c in range(len(spec.conditions))
        for s in range(len(spec.start_corners))
        for r in range(spec.replicates)
    ]


def schedule_id(spec: DatasetSpec, key: EpisodeKey) -> str:
    """Readable id of an episode's schedule, e.g. ``test/003/comm-80/top-left/1``."""
    condition = spec.conditions[key.condition].name
    corner = spec.start_corners[key.start]
    return f"{key.split}/{key.map_index:03d}/{condition}/{corner}/{key.replicate}"


def schedule_digests(spec: DatasetSpec, progress: Progress | None = None) -> dict[str, str]:
    """Regenerate every failure schedule of every split; its id -> ``FailureSchedule.digest()``."""
    rules = spec.rules.to_rules()
    conditions = [c.to_condition() for c in spec.conditions]
    keys = [key for split in SPLITS for key in episode_keys(spec, split)]
    seed = spec.generator.seed
    digests = {}
    for done, key in enumerate(keys, start=1):
        schedule = make_schedule(key.schedule_seed(seed), rules, conditions[key.condition])
        digests[schedule_id(spec, key)] = schedule.digest()
        if progress is not None:
            progress(done, len(keys))
    return digests


def sha256_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# -------------------------------------------------------------------------------------- maps


def map_stream(seed: int, split: str, index: int, attempt: int = 0) -> np.random.Generator:
    """The generator of one map draw (see the module docstring)."""
    key = (SPLIT_CODES[split], index) if attempt == 0 else (SPLIT_CODES[split], index, attempt)
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=key)))


def draw_map(part: MapPart, rng: np.random.Generator, keep: list) -> tuple[np.ndarray, float, int]:
    """One map of ``part``: the grid, its density (drawn, or for floor plans the obstacle share)
    and the rejected draws."""
    if isinstance(part, GeneratorSpec):
        return generate_cluttered(
            rng, part.shape, part.density_range, keep_free=keep, max_tries=part.max_tries
        )
    if isinstance(part, ClutteredPart):
        return generate_cluttered(
            rng, part.shape, part.density_range, keep, part.max_tries, fill_enclaves=True
        )
    grid, rejected = generate_floorplan(
        rng, part.shape, part.layout.to_layout(), keep, part.max_tries
    )
    return grid, int(grid.sum()) / grid.size, rejected


def record_problems(spec: DatasetSpec, record: MapRecord, grid: np.ndarray) -> list[str]:
    """What is wrong with a map's ``density`` and ``obstacles`` fields, by how it was made."""
    g = spec.generator
    cells = grid.size
    problems = []
    source = spec.drawn_as(record.split, record.index)
    part = None if isinstance(g, ImportedGenerator) else part_of(g, *source)[0]
    if isinstance(part, GeneratorSpec | ClutteredPart):
        low, high = part.density_range
        if not low <= record.density < high:
            problems.append(f"field 'density' {record.density} outside [{low}, {high})")
        drawn = round(record.density * cells)
        # Clutter of a part has its enclaves filled after the draw: more obstacles, never fewer.
        if isinstance(part, GeneratorSpec) and record.obstacles != drawn:
            problems.append(f"field 'obstacles' is not round(density * {cells})")
        if isinstance(part, ClutteredPart) and record.obstacles < drawn:
            problems.append(f"field 'obstacles' is below round(density * {cells})")
    elif record.density != record.obstacles / cells:
        problems.append(f"field 'density' is not obstacles / {cells}")
    if int(grid.sum()) != record.obstacles:
        problems.append(f"{int(grid.sum())} obstacles, field 'obstacles' says {record.obstacles}")
    return problems


def map_record(
    split: Split, index: int, grid: np.ndarray, density: float, rejected: int, attempt: int
) -> MapRecord:
    return MapRecord(
        split=split,
        index=index,
        path=map_path(split, index),
        density=density,
        obstacles=int(grid.sum()),
        explorable=int(explorable_mask(grid).sum()),
        rejected=rejected,
        attempt=attempt,
    )


def generate_maps(
    spec: DatasetSpec, maps_from: Path | None = None
) -> Iterator[tuple[MapRecord, np.ndarray]]:
    """Draw every map of every split, each unlike every map drawn before it; an imported
    dataset's maps are read from the dataset folder ``maps_from`` instead and checked again."""
    g = spec.generator
    if isinstance(g, ImportedGenerator):
        yield from _imported_maps(spec, g, maps_from)
        return
    seen: set[bytes] = set()
    for split in SPLITS:  # validation's maps are the training maps drawn last: the same order
        for index in range(spec.split_size(split)):
            drawn = spec.drawn_as(split, index)
            part, _ = part_of(g, *drawn)
            cells = keep_free(spec, part.shape)
            for attempt in range(MAX_ATTEMPTS):
                rng = map_stream(g.seed, *drawn, attempt)
                grid, density, rejected = draw_map(part, rng, cells)
                if grid.tobytes() not in seen:
                    break
            else:
                raise DatasetError(f"{map_path(split, index)}: {MAX_ATTEMPTS} streams, all repeats")
            seen.add(grid.tobytes())
            yield map_record(split, index, grid, density, rejected, attempt), grid


def _imported_maps(
    spec: DatasetSpec, g: ImportedGenerator, root: Path | None
) -> Iterator[tuple[MapRecord, np.ndarray]]:
    if root is None:
        raise DatasetError(
            f"{spec.id}: an imported dataset's maps are its own source; rebuild it from its folder"
        )
    for split in SPLITS:
        for index in range(spec.split_size(split)):
            path = root / map_path(split, index)
            try:
                grid = from_text(path.read_text(encoding="ascii"))
                expected = map_shape(g, *spec.drawn_as(split, index))
                if grid.shape != expected:
                    raise MapError(f"shape {grid.shape}, the generator says {expected}")
                check_map(grid, keep_free(spec, grid.shape))
            except (OSError, UnicodeDecodeError, MapError) as exc:
                raise DatasetError(f"{path}: {exc}") from None
            yield map_record(split, index, grid, int(grid.sum()) / grid.size, 0, 0), grid


# ------------------------------------------------------------------------------------- build


def build_dataset(
    spec: DatasetSpec,
    out_dir: Path,
    progress: Progress | None = None,
    maps_from: Path | None = None,
) -> Path:
    """Generate every file of a dataset from ``spec`` into ``out_dir`` and write its manifest.

    ``spec`` may be a frozen :class:`DatasetManifest`: only its defining fields are used, so the
    result can be compared with the frozen copy (:func:`diff_trees`). ``out_dir`` must not exist
    or be empty; nothing is overwritten. An imported dataset's maps are read from the dataset
    folder ``maps_from``. Returns ``out_dir``.
    """
    return write_dataset(spec, out_dir, generate_maps(spec.spec(), maps_from), progress)


def write_dataset(
    spec: DatasetSpec,
    out_dir: Path,
    maps: Iterable[tuple[MapRecord, np.ndarray]],
    progress: Progress | None = None,
) -> Path:
    """Write ``maps`` as text files, then the manifest with every hash and schedule digest."""
    spec = spec.spec()
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise DatasetError(f"{out_dir}: exists and is not an empty folder; refusing to overwrite")
    out_dir.mkdir(parents=True, exist_ok=True)
    records = []
    files = {}
    for record, grid in maps:
        path = out_dir / record.path
        path.parent.mkdir(parents=True, exist_ok=True)
        data = to_text(grid).encode()
        path.write_bytes(data)
        files[record.path] = hashlib.sha256(data).hexdigest()
        records.append(record)
    manifest = DatasetManifest(
        **{name: getattr(spec, name) for name in DatasetSpec.model_fields},
        files=files,
        maps=tuple(records),
        schedules=schedule_digests(spec, progress),
    )
    (out_dir / MANIFEST_NAME).write_bytes(dump_manifest(manifest))
    return out_dir


def tree_files(root: Path) -> dict[str, Path]:
    """Every plain file under ``root``, by POSIX path relative to it (caches ignored)."""
    found = {}
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if d != "__pycache__")
        for name in sorted(filenames):
            path = Path(dirpath) / name
            found[path.relative_to(root).as_posix()] = path
    return found


def diff_trees(built: Path, frozen: Path) -> list[str]:
    """Compare two dataset folders byte for byte; one line per differing or missing file."""
    a, b = tree_files(built), tree_files(frozen)
    problems = []
    for rel in sorted(a.keys() | b.keys()):
        if rel not in b:
            problems.append(f"{rel}: built, but not in the frozen copy")
        elif rel not in a:
            problems.append(f"{rel}: in the frozen copy, but not built")
        elif a[rel].read_bytes() != b[rel].read_bytes():
            detail = _manifest_fields_differing(a[rel], b[rel]) if rel == MANIFEST_NAME else ""
            problems.append(f"{rel}: differs from the frozen copy{detail}")
    return problems


def _manifest_fields_differing(built: Path, frozen: Path) -> str:
    """Which top-level manifest fields differ, when both files still parse."""
    try:
        a, b = read_manifest(built), read_manifest(frozen)
    except DatasetError:
        return ""
    fields = [name for name in DatasetManifest.model_fields if getattr(a, name) != getattr(b, name)]
    if not fields:
        return " (same content, different bytes: the JSON writer changed)"
    return f" (fields {', '.join(fields)})"


def rebuild_and_compare(
    frozen: Path, out_dir: Path | None = None, progress: Progress | None = None
) -> list[str]:
    """Rebuild the dataset in ``frozen`` from its own manifest and diff it with ``frozen``.

    The rebuild goes to ``out_dir`` (kept), or to a temporary folder removed afterwards. Returns
    the differences; an empty list means the frozen copy is reproduced byte for byte.
    """
    manifest = read_manifest(frozen / MANIFEST_NAME)
    if out_dir is not None:
        build_dataset(manifest, out_dir, progress, maps_from=frozen)
        return diff_trees(out_dir, frozen)
    with tempfile.TemporaryDirectory(prefix=f"{manifest.id}-rebuild-") as tmp:
        built = build_dataset(manifest, Path(tmp) / manifest.id, progress, maps_from=frozen)
        return diff_trees(built, frozen)
