"""Finding, loading and verifying frozen datasets.

Datasets live in ``datasets/<id>/`` at the repository root (or under ``$MRE_BENCH_DATASETS``),
each folder holding a ``manifest.json`` and the files it lists. Adding a dataset is adding a
folder: :func:`list_datasets` and the test suite find it.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

import numpy as np

from benchmark.api.geometry import sight_table
from benchmark.api.protocol import Condition, Rules, corner_starts
from benchmark.dataset.generate import (
    Progress,
    episode_keys,
    keep_free,
    record_problems,
    schedule_digests,
    schedule_id,
)
from benchmark.dataset.manifest import (
    MANIFEST_NAME,
    DatasetError,
    DatasetManifest,
    MapRecord,
    UnknownDatasetError,
    map_shape,
    read_manifest,
)
from benchmark.sim.episode import EpisodeSpec
from benchmark.sim.maps import MapError, check_map, explorable_mask, from_text
from benchmark.sim.schedule import EpisodeKey

ENV_ROOT = "MRE_BENCH_DATASETS"
"""Environment variable naming another folder of datasets."""
ENV_EXTRA = "MRE_BENCH_EXTRA_DATASETS"
"""Environment variable naming more folders of datasets (``os.pathsep``-separated), searched by
id after :func:`datasets_root`: a held-out set lives outside the repository (docs/heldout.md)."""
HELDOUT_ID = re.compile(r"^(?P<track>[a-z0-9][a-z0-9-]*-v[0-9]+)-heldout-v[0-9]+$")
"""Id of a held-out round of a track: ``<track>-heldout-v<round>``."""


def track_of(dataset_id: str) -> str:
    """The track a dataset belongs to: a held-out round's track, else the dataset itself. A
    policy sees this id (``RobotContext.dataset``), so a trained method takes its track's weights
    and cannot tell a held-out map from the track's own by its name."""
    m = HELDOUT_ID.match(dataset_id)
    return dataset_id if m is None else m.group("track")


def extra_roots() -> list[Path]:
    """The folders ``$MRE_BENCH_EXTRA_DATASETS`` names, in order."""
    env = os.environ.get(ENV_EXTRA, "")
    return [Path(p).expanduser().resolve() for p in env.split(os.pathsep) if p]


def datasets_root() -> Path:
    """``$MRE_BENCH_DATASETS`` if set, else the ``datasets/`` folder of this repository."""
    env = os.environ.get(ENV_ROOT)
    if env:
        return Path(env).expanduser().resolve()
    return Path(__file__).resolve().parents[2] / "datasets"


def list_datasets(root: Path | None = None) -> list[str]:
    """Ids of the folders under ``root`` (default: :func:`datasets_root`) that hold a manifest."""
    root = datasets_root() if root is None else root
    if not root.is_dir():
        return []
    return sorted(p.name for p in root.iterdir() if (p / MANIFEST_NAME).is_file())


def load_dataset(
    name_or_path: str | Path, root: Path | None = None, verify: bool = False
) -> Dataset:
    """Load a dataset by id (a folder under ``root``) or by the path of its folder.

    A :class:`Path` is a folder (or its manifest); a string is an id first (under ``root``, or
    by default :func:`datasets_root` then :func:`extra_roots`), then a folder. An unknown id is
    an :class:`UnknownDatasetError` (a :class:`DatasetError`) that lists the available ones.
    With ``verify``, runs :meth:`Dataset.verify` before returning.
    """
    extra = extra_roots() if root is None else []
    root = datasets_root() if root is None else root
    found = [r for r in (root, *extra) if isinstance(name_or_path, str)
             and name_or_path in list_datasets(r)]  # fmt: skip
    if isinstance(name_or_path, Path):
        folder, name = name_or_path, None
    elif found:
        folder, name = found[0] / name_or_path, name_or_path
    elif Path(name_or_path).is_dir():
        folder, name = Path(name_or_path), None
    else:
        available = ", ".join(n for r in (root, *extra) for n in list_datasets(r)) or "none"
        where = ", ".join(str(r) for r in (root, *extra))
        raise UnknownDatasetError(
            f"unknown dataset {str(name_or_path)!r} in {where}; available: {available}"
        )
    if folder.name == MANIFEST_NAME and folder.is_file():
        folder = folder.parent
    if not folder.is_dir():
        raise DatasetError(f"{folder}: no such dataset folder")
    manifest = read_manifest(folder / MANIFEST_NAME)
    if name is not None and manifest.id != name:
        raise DatasetError(
            f"{folder / MANIFEST_NAME}: field 'id' is {manifest.id!r}, but the folder is {name!r}"
        )
    dataset = Dataset(manifest, folder)
    if verify:
        dataset.verify()
    return dataset


class Dataset:
    """A loaded dataset: its manifest, its maps, and the episode specs of its protocol."""

    def __init__(self, manifest: DatasetManifest, root: Path) -> None:
        self.manifest = manifest
        self.root = root
        self.rules: Rules = manifest.rules.to_rules()
        self.conditions: tuple[Condition, ...] = tuple(
            c.to_condition() for c in manifest.conditions
        )
        self._records: dict[tuple[str, int], MapRecord] = {
            (m.split, m.index): m for m in manifest.maps
        }
        self._maps: dict[tuple[str, int], np.ndarray] = {}
        self._sight: dict[tuple[str, int], np.ndarray] = {}

    def __repr__(self) -> str:
        return f"Dataset({self.manifest.id!r}, root={str(self.root)!r})"

    @property
    def id(self) -> str:
        return self.manifest.id

    @property
    def seed(self) -> int:
        """The dataset seed every schedule and policy seed derives from."""
        return self.manifest.generator.seed

    # ------------------------------------------------------------------------------- lookups

    def split_size(self, split: str) -> int:
        return self.manifest.split_size(split)

    def record(self, split: str, index: int) -> MapRecord:
        """The manifest's metadata of one map."""
        n = self.split_size(split)
        if not 0 <= index < n:
            raise DatasetError(f"{self.id}: no {split} map {index}; {split} has maps 0..{n - 1}")
        return self._records[(split, index)]

    def condition_index(self, name: str) -> int:
        names = [c.name for c in self.conditions]
        if name not in names:
            raise DatasetError(f"{self.id}: unknown condition {name!r}; expected one of {names}")
        return names.index(name)

    def start_index(self, corner: str) -> int:
        corners = list(self.manifest.start_corners)
        if corner not in corners:
            raise DatasetError(f"{self.id}: unknown start corner {corner!r}; expected {corners}")
        return corners.index(corner)

    def map_shape(self, split: str, index: int) -> tuple[int, int]:
        """Shape of one map, as the manifest's generator defines it (maps may differ in size)."""
        self.record(split, index)
        return map_shape(self.manifest.generator, *self.manifest.drawn_as(split, index))

    def map(self, split: str, index: int) -> np.ndarray:
        """The int8 grid of one map (read-only, cached); its file's sha256 is checked on load."""
        cached = self._maps.get((split, index))
        if cached is not None:
            return cached
        record = self.record(split, index)
        grid = self._read_map(record)
        grid.flags.writeable = False
        self._maps[(split, index)] = grid
        return grid

    def _read_map(self, record: MapRecord) -> np.ndarray:
        path = self.root / record.path
        try:
            data = path.read_bytes()
        except OSError:
            raise DatasetError(f"{path}: map file is missing or unreadable") from None
        if hashlib.sha256(data).hexdigest() != self.manifest.files[record.path]:
            raise DatasetError(f"{path}: sha256 does not match the manifest's files entry")
        try:
            return from_text(data.decode("ascii"))
        except (UnicodeDecodeError, MapError) as exc:
            raise DatasetError(f"{path}: {exc}") from None

    def _check_key(self, key: EpisodeKey, fresh: bool = False) -> None:
        n = self.split_size(key.split)
        replicates = 1 << 62 if fresh else self.manifest.replicates
        limits = (
            ("map_index", key.map_index, n),
            ("condition", key.condition, len(self.conditions)),
            ("start", key.start, len(self.manifest.start_corners)),
            ("replicate", key.replicate, replicates),
        )
        for field, value, size in limits:
            if not 0 <= value < size:
                raise DatasetError(f"{self.id}: {key} has {field}={value}, expected 0..{size - 1}")

    # ------------------------------------------------------------------------------ episodes

    def episode_keys(self, split: str = "test") -> list[EpisodeKey]:
        """Every episode of ``split`` in protocol order: map, condition, start, replicate."""
        return episode_keys(self.manifest, split)

    def schedule_id(self, key: EpisodeKey) -> str:
        """Readable id of an episode, as the manifest's ``schedules`` keys it."""
        self._check_key(key)
        return schedule_id(self.manifest, key)

    def schedule_digest(self, key: EpisodeKey) -> str:
        """The frozen digest of an episode's failure schedule."""
        return self.manifest.schedules[self.schedule_id(key)]

    def episode(self, key: EpisodeKey, fresh: bool = False) -> EpisodeSpec:
        """Everything that fixes the episode ``key``, apart from the method.

        The grid and line-of-sight table are private copies, so no episode can alter another's.
        With ``fresh`` (training), the replicate may be any number: replicates beyond the frozen
        ones draw new schedules from the same derivation, with no frozen digest to match.
        """
        frozen = key.replicate < self.manifest.replicates
        self._check_key(key, fresh)
        grid = self.map(key.split, key.map_index)
        sight = self._sight.get((key.split, key.map_index))
        if sight is None:
            sight = sight_table(grid, self.rules.sensor_range)
            sight.flags.writeable = False
            self._sight[(key.split, key.map_index)] = sight
        h, w = grid.shape
        corner = self.manifest.start_corners[key.start]
        return EpisodeSpec(
            grid=grid.copy(),
            starts=corner_starts(h, w, corner),
            rules=self.rules,
            condition=self.conditions[key.condition],
            schedule_seed=key.schedule_seed(self.seed),
            policy_seeds=tuple(key.policy_seed(self.seed, r) for r in range(self.rules.n_robots)),
            sight=sight.copy(),
            schedule_digest=self.schedule_digest(key) if frozen else None,
            label=self.schedule_id(key) if frozen else f"{key} (fresh schedule)",
            dataset=track_of(self.manifest.id),
        )

    # -------------------------------------------------------------------------------- verify

    def verify(self, progress: Progress | None = None) -> None:
        """Check every file and every schedule against the manifest; raise on any difference.

        Re-hashes every listed file and looks for unlisted ones, re-parses and re-checks every
        map (shape, validity with every start cell free, density, metadata, splits disjoint),
        regenerates every failure schedule of every split and compares its digest. All problems
        are collected and raised together as one :class:`DatasetError`, one line each.
        ``progress(done, total)`` is called as schedules are regenerated.
        """
        problems = self._verify_files() + self._verify_maps() + self._verify_schedules(progress)
        self._raise(problems)

    def manifest_sha256(self) -> str:
        """sha256 of the manifest file as stored: what a run record pins."""
        return hashlib.sha256((self.root / MANIFEST_NAME).read_bytes()).hexdigest()

    def verify_files(self) -> None:
        """The fast part of :meth:`verify`, which a run does first: every file's hash, so each
        map is the frozen one. Each episode checks the rest of what it uses as it is drawn: its
        schedule's digest (``EpisodeSpec.schedule_digest``) and its map's validity (``World``)."""
        self._raise(self._verify_files())

    def _raise(self, problems: list[str]) -> None:
        if problems:
            head = f"{self.root}: {len(problems)} problem(s) against {MANIFEST_NAME}"
            raise DatasetError("\n".join([head, *problems]))

    def _verify_files(self) -> list[str]:
        problems = []
        for rel, digest in self.manifest.files.items():
            path = self.root / rel
            if not path.is_file():
                problems.append(f"{path}: listed in files, but missing")
            elif hashlib.sha256(path.read_bytes()).hexdigest() != digest:
                problems.append(f"{path}: sha256 does not match the manifest's files entry")
        for path in sorted(self.root.rglob("*")):
            rel = path.relative_to(self.root).as_posix()
            if path.is_file() and rel != MANIFEST_NAME and rel not in self.manifest.files:
                problems.append(f"{path}: not listed in the manifest's files")
        return problems

    def _verify_maps(self) -> list[str]:
        problems = []
        first_seen: dict[bytes, str] = {}
        for record in self.manifest.maps:
            path = self.root / record.path
            if not path.is_file():
                continue  # reported with the files
            try:
                grid = from_text(path.read_text(encoding="ascii"))
            except (UnicodeDecodeError, MapError) as exc:
                problems.append(f"{path}: {exc}")
                continue
            where = f"{path} (maps entry {record.split}/{record.index})"
            shape = self.map_shape(record.split, record.index)
            if grid.shape != shape:
                problems.append(f"{where}: shape {grid.shape}, expected {shape}")
                continue
            try:
                check_map(grid, keep_free(self.manifest, shape))
            except MapError as exc:
                problems.append(f"{where}: invalid map: {exc}")
            problems += [f"{where}: {p}" for p in record_problems(self.manifest, record, grid)]
            explorable = int(explorable_mask(grid).sum())
            if explorable != record.explorable:
                problems.append(
                    f"{where}: {explorable} explorable cells, field 'explorable' says "
                    f"{record.explorable}"
                )
            earlier = first_seen.setdefault(grid.tobytes(), record.path)
            if earlier != record.path:
                problems.append(f"{where}: same map as {earlier}")
        return problems

    def _verify_schedules(self, progress: Progress | None) -> list[str]:
        frozen = self.manifest.schedules
        fresh = schedule_digests(self.manifest, progress)
        problems = []
        for sid, digest in fresh.items():
            if sid not in frozen:
                problems.append(f"schedule {sid}: missing from the manifest's schedules")
            elif frozen[sid] != digest:
                problems.append(
                    f"schedule {sid}: regenerated digest {digest[:12]}... differs from the "
                    f"manifest's {frozen[sid][:12]}..."
                )
        for sid in sorted(frozen.keys() - fresh.keys()):
            problems.append(f"schedule {sid}: in the manifest's schedules, but no such episode")
        return problems

    def n_episodes(self, split: str = "test") -> int:
        """Episodes of the protocol on ``split``."""
        m = self.manifest
        return self.split_size(split) * len(m.conditions) * len(m.start_corners) * m.replicates
