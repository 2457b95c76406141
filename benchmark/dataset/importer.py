"""``mre-bench dataset import``: a frozen dataset from a folder of a user's own maps.

Maps are PNG images (one pixel per cell; a pixel darker than mid-grey, grey level below 128
after conversion to grey, is an obstacle), ``.npy`` arrays of 0 (free) and 1 (obstacle), or text
in the dataset format (``.`` and ``#``). A folder with ``train/`` or ``test/`` subfolders gives
those splits; otherwise every map is a test map. Files are taken in name order.

Every map is checked as the protocol demands (one 8-connected free component, every start cell
free) and unlike every other; each problem is reported by file with its reason, all at once.
Only with ``repair`` is a map changed: start cells are cleared and free cells walled off from
the starts become obstacles. The dataset is then written exactly as a bundled one (text maps,
manifest with every hash and schedule digest) and verified.
"""

from __future__ import annotations

import hashlib
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmark.api.protocol import (
    PROTOCOL_VERSION,
    START_CORNERS,
    USAR_CONDITIONS,
    Rules,
    corner_starts,
)
from benchmark.dataset.base import DatasetError
from benchmark.dataset.bundled import IDEAL
from benchmark.dataset.generate import Progress, map_record, write_dataset
from benchmark.dataset.generators import ImportedGenerator, ImportedMap
from benchmark.dataset.manifest import (
    DATASET_ID,
    ConditionSpec,
    DatasetSpec,
    RulesSpec,
    Split,
)
from benchmark.sim.maps import FREE, OBSTACLE, MapError, check_map, free_components, from_text

SUFFIXES = (".png", ".npy", ".txt")
CONDITION_SETS = {
    "all": (IDEAL, *USAR_CONDITIONS),
    "ideal": (IDEAL,),
    "usar": USAR_CONDITIONS,
}
"""Named condition sets: the original paper's setting, the usar failures, or both (default)."""


@dataclass(frozen=True)
class ImportOptions:
    """How an imported dataset is built; every field has a default."""

    conditions: str = "all"
    """A key of :data:`CONDITION_SETS`."""
    start_corners: tuple[str, ...] = START_CORNERS
    """Start corners of the protocol; their cells must be free on every map."""
    replicates: int = 3
    """Failure schedules per (map, condition, start)."""
    t_max: int | None = None
    """Last step of an episode; default ``max(300, 3/4 of the largest map's cells)``, the
    ratio of the bundled datasets."""
    seed: int | None = None
    """Dataset seed; default the CRC-32 of the dataset id."""
    repair: bool = False
    """Clear start cells and fill walled-off free cells instead of refusing such maps."""


def dataset_id(name: str) -> str:
    """``name`` if it is an id (``<name>-v<N>``), else ``name-v1``; a bad name is an error."""
    candidate = name if DATASET_ID.match(name) else f"{name}-v1"
    if not DATASET_ID.match(candidate):
        raise DatasetError(
            f"--name {name!r}: use lowercase letters, digits and '-', as in 'my-maps' or "
            "'my-maps-v2'"
        )
    return candidate


def read_map_file(path: Path) -> np.ndarray:
    """The int8 grid in a PNG, ``.npy`` or text file; :class:`MapError` says what is wrong."""
    suffix = path.suffix.lower()
    if suffix == ".png":
        from PIL import Image, UnidentifiedImageError

        try:
            with Image.open(path) as image:
                grey = np.asarray(image.convert("L"))
        except (UnidentifiedImageError, OSError) as exc:
            raise MapError(f"not a readable PNG image ({exc})") from None
        return (grey < 128).astype(np.int8)
    if suffix == ".npy":
        try:
            array = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise MapError(f"not a readable .npy array ({exc})") from None
        if array.ndim != 2:
            raise MapError(f"a map is a 2-D array, this one has shape {array.shape}")
        if array.dtype.kind not in "biu" or not np.isin(array, (0, 1)).all():
            raise MapError("a .npy map holds only 0 (free) and 1 (obstacle) as integers or bools")
        return array.astype(np.int8)
    if suffix == ".txt":
        try:
            return from_text(path.read_text(encoding="ascii"))
        except UnicodeDecodeError:
            raise MapError("a text map holds only '.', '#' and line ends") from None
    raise MapError(f"unknown map format {suffix!r}; expected one of {', '.join(SUFFIXES)}")


def repair_map(grid: np.ndarray, starts: list[tuple[int, int]]) -> np.ndarray:
    """Start cells cleared, free cells not connected to them filled; :class:`MapError` if the
    starts themselves are walled apart."""
    fixed = grid.copy()
    for cell in starts:
        fixed[cell] = FREE
    labels = free_components(fixed)
    keep = {int(labels[cell]) for cell in starts}
    if len(keep) != 1:
        raise MapError("cannot repair: the start corners lie in separate free areas")
    fixed[(labels != keep.pop()) & (fixed == FREE)] = OBSTACLE
    return fixed


def _starts(corners: tuple[str, ...], shape: tuple[int, ...]) -> list[tuple[int, int]]:
    return [cell for corner in corners for cell in corner_starts(shape[0], shape[1], corner)]


def _checked(
    grid: np.ndarray, starts: list[tuple[int, int]], repair: bool
) -> tuple[np.ndarray, bool]:
    """The map if valid, else its repair (with ``repair``), and whether it was repaired."""
    try:
        check_map(grid, starts)
        return grid, False
    except MapError as exc:
        if not repair:
            raise MapError(
                f"{exc}; --repair clears start cells and fills walled-off cells"
            ) from None
    fixed = repair_map(grid, starts)
    check_map(fixed, starts)
    return fixed, True


IMPORTED_SPLITS: tuple[Split, ...] = ("train", "test")
"""The splits a folder of maps can give (a validation split is carved by a dataset version's
spec, not imported)."""


def find_map_files(src: Path) -> dict[Split, list[Path]]:
    """The map files of each split (see the module docstring), in name order."""
    if not src.is_dir():
        raise DatasetError(f"{src}: not a folder of maps")
    by_split = {split: src / split for split in IMPORTED_SPLITS}
    if not any(folder.is_dir() for folder in by_split.values()):
        by_split = {"train": src / "train", "test": src}

    def maps_in(folder: Path) -> list[Path]:
        if not folder.is_dir():
            return []
        found = [p for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")]
        return sorted(p for p in found if p.suffix.lower() in SUFFIXES)

    files = {split: maps_in(folder) for split, folder in by_split.items()}
    if not files["test"]:
        raise DatasetError(f"{src}: no test maps ({', '.join(SUFFIXES)} files)")
    return files


Grids = dict[Split, list[np.ndarray]]
Entries = dict[Split, list[ImportedMap]]


def import_dataset(
    src: Path,
    name: str,
    out_dir: Path,
    options: ImportOptions | None = None,
    progress: Progress | None = None,
) -> Path:
    """Check every map under ``src`` and write the dataset ``name`` into ``out_dir``.

    Raises :class:`DatasetError` with one line per bad map (``file: reason``) and writes nothing
    if any map is bad. Returns ``out_dir``.
    """
    options = options or ImportOptions()
    if options.conditions not in CONDITION_SETS:
        raise DatasetError(
            f"--conditions {options.conditions!r}: expected one of {', '.join(CONDITION_SETS)}"
        )
    id_ = dataset_id(name)
    files = find_map_files(src)
    bad = [c for c in options.start_corners if c not in START_CORNERS]
    if bad or not options.start_corners:
        raise DatasetError(f"start corners {bad}: expected some of {', '.join(START_CORNERS)}")
    grids, entries = _read_maps(src, files, options)
    spec = _imported_spec(src, id_, options, grids, entries)
    maps = (
        (map_record(split, i, grid, int(grid.sum()) / grid.size, 0, 0), grid)
        for split in IMPORTED_SPLITS
        for i, grid in enumerate(grids[split])
    )
    return write_dataset(spec, out_dir, maps, progress)


def _read_maps(
    src: Path, files: dict[Split, list[Path]], options: ImportOptions
) -> tuple[Grids, Entries]:
    """Every map of every split, checked (or repaired) and unlike every other, and where each
    came from; one :class:`DatasetError` lists every bad file."""
    problems: list[str] = []
    grids: Grids = {"train": [], "test": []}
    entries: Entries = {"train": [], "test": []}
    seen: dict[bytes, Path] = {}
    for split in IMPORTED_SPLITS:
        for path in files[split]:
            rel = path.relative_to(src).as_posix()
            try:
                grid, repaired = _read_checked(path, options)
            except MapError as exc:
                problems.append(f"{path}: {exc}")
                continue
            earlier = seen.setdefault(grid.tobytes(), path)
            if earlier != path:
                problems.append(f"{path}: the same map as {earlier}")
                continue
            grids[split].append(grid)
            entries[split].append(
                ImportedMap(
                    source=rel,
                    source_sha256=hashlib.sha256(path.read_bytes()).hexdigest(),
                    shape=(int(grid.shape[0]), int(grid.shape[1])),
                    repaired=repaired,
                )
            )
    if problems:
        raise DatasetError("\n".join([f"{src}: {len(problems)} map(s) refused", *problems]))
    return grids, entries


def _read_checked(path: Path, options: ImportOptions) -> tuple[np.ndarray, bool]:
    """One map file, valid or repaired, and whether it was repaired."""
    grid = read_map_file(path)
    if min(grid.shape) < 2:
        raise MapError(f"a map is at least 2x2 cells, this one is {grid.shape}")
    starts = _starts(options.start_corners, grid.shape)
    return _checked(grid, starts, options.repair)


def _imported_spec(
    src: Path, id_: str, options: ImportOptions, grids: Grids, entries: Entries
) -> DatasetSpec:
    """The dataset's definition; ``t_max`` and the seed default as :class:`ImportOptions` says."""
    largest = max(g.size for split in IMPORTED_SPLITS for g in grids[split])
    t_max = options.t_max if options.t_max is not None else max(300, round(0.75 * largest))
    seed = options.seed if options.seed is not None else zlib.crc32(id_.encode())
    return DatasetSpec(
        id=id_,
        version=int(DATASET_ID.match(id_).group(1)),  # type: ignore[union-attr]
        protocol=PROTOCOL_VERSION,
        start_corners=options.start_corners,
        replicates=options.replicates,
        conditions=tuple(ConditionSpec.of(c) for c in CONDITION_SETS[options.conditions]),
        description=f"maps imported from {src.name}",
        generator=ImportedGenerator(
            name="imported", seed=seed, train=tuple(entries["train"]), test=tuple(entries["test"])
        ),
        rules=RulesSpec.of(Rules(t_max=t_max)),
    )
