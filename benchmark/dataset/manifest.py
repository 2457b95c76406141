"""The dataset manifest: what a frozen dataset is, every file's sha256, every schedule's digest.

A manifest is the only file a person edits by hand when a dataset is first defined, and the one
file a frozen dataset is checked against. It is a pydantic model with ``extra="forbid"``, so a
typo or a wrong type is an error that names the manifest file and the field.

:class:`DatasetSpec` holds what defines a dataset (generator, seed, rules, conditions); the
:class:`DatasetManifest` adds what building it produced (file hashes, map metadata, schedule
digests). Building a spec twice gives the same manifest, byte for byte.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path, PurePosixPath
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from benchmark.api.protocol import START_CORNERS, Condition, Rules
from benchmark.dataset.floorplan import Layout
from benchmark.sim.schedule import SPLIT_CODES
from benchmark.validation import format_errors

MANIFEST_NAME = "manifest.json"
Split = Literal["train", "test"]
SPLITS: tuple[Split, ...] = ("train", "test")
"""Splits in build order: every split's maps are drawn after the maps of the splits before it."""

_SHA256 = re.compile(r"^[0-9a-f]{64}$")
DATASET_ID = re.compile(r"^[a-z0-9][a-z0-9-]*-v([0-9]+)$")

assert set(SPLITS) == set(SPLIT_CODES), "every split needs a code in benchmark.sim.schedule"


class DatasetError(Exception):
    """A dataset that cannot be loaded or does not match its manifest; the message names the file
    and the field (or the schedule) that is wrong."""


class UnknownDatasetError(DatasetError):
    """No dataset of that id: a usage mistake; the message lists the available ids."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, use_attribute_docstrings=True)


def _size(shape: tuple[int, int]) -> str:
    return f"{shape[0]}x{shape[1]}"


def _check_shape(v: tuple[int, int]) -> tuple[int, int]:
    if min(v) < 2:
        raise ValueError("a map is at least 2x2 cells")
    return v


def _one_shape(shapes: Iterable[tuple[int, int]]) -> tuple[int, int]:
    found = sorted(set(shapes))
    if len(found) != 1:
        sizes = ", ".join(_size(s) for s in found)
        raise DatasetError(f"the maps have several shapes ({sizes}); ask each map its own")
    return found[0]


def _check_density(v: tuple[float, float]) -> tuple[float, float]:
    if not 0.0 <= v[0] <= v[1] < 1.0:
        raise ValueError("expected 0 <= low <= high < 1")
    return v


class GeneratorSpec(_Model):
    """How the maps are drawn: :func:`benchmark.sim.maps.generate_cluttered`, one stream per map."""

    name: Literal["usar-cluttered"]
    """Generator: uniformly random clutter, valid by rejection (``benchmark.sim.maps``)."""
    seed: int = Field(ge=0)
    """Dataset seed: map streams and every failure schedule and policy seed derive from it."""
    shape: tuple[int, int]
    """Map size (height, width), in cells."""
    density_range: tuple[float, float]
    """Obstacle density is drawn uniformly from [low, high) for each map draw."""
    n_train: int = Field(ge=0)
    """Number of training maps."""
    n_test: int = Field(ge=0)
    """Number of test maps."""
    max_tries: int = Field(default=1000, ge=1)
    """Draws the generator may reject (invalid maps) before it gives up on one map."""

    @field_validator("shape")
    @classmethod
    def _shape_positive(cls, v: tuple[int, int]) -> tuple[int, int]:
        return _check_shape(v)

    @field_validator("density_range")
    @classmethod
    def _density_ordered(cls, v: tuple[float, float]) -> tuple[float, float]:
        return _check_density(v)

    @property
    def parts(self) -> tuple[MapPart, ...]:
        return (self,)

    def describe(self) -> str:
        low, high = self.density_range
        return f"{self.name}, {_size(self.shape)}, density [{low:.2f}, {high:.2f})"


class ClutteredPart(_Model):
    """Maps of uniformly random clutter, as ``usar-cluttered``, but with walled-in free cells
    filled (``generate_cluttered(fill_enclaves=True)``): rejection alone never ends on large maps.
    """

    name: Literal["cluttered"]
    """Part kind: clutter with enclaves filled."""
    shape: tuple[int, int]
    """Size of this part's maps (height, width), in cells."""
    density_range: tuple[float, float]
    """Obstacle density drawn uniformly from [low, high) for each map draw, before filling."""
    n_train: int = Field(ge=0)
    """Training maps of this part."""
    n_test: int = Field(ge=0)
    """Test maps of this part."""
    max_tries: int = Field(default=1000, ge=1)
    """Draws the generator may reject before it gives up on one map."""

    @field_validator("shape")
    @classmethod
    def _shape_positive(cls, v: tuple[int, int]) -> tuple[int, int]:
        return _check_shape(v)

    @field_validator("density_range")
    @classmethod
    def _density_ordered(cls, v: tuple[float, float]) -> tuple[float, float]:
        return _check_density(v)

    def describe(self) -> str:
        low, high = self.density_range
        return f"cluttered {_size(self.shape)}, density [{low:.2f}, {high:.2f}), enclaves filled"


class LayoutSpec(_Model):
    """Parameters of :func:`benchmark.dataset.floorplan.generate_floorplan`, mirroring its
    ``Layout``."""

    min_room: int
    """Smallest side of a room (and of any part a cut leaves), in free cells."""
    max_room: int
    """A region whose longer side exceeds this is always cut."""
    split_p: float
    """Probability that a region between ``2 * min_room + 1`` and ``max_room`` cells is cut."""
    corridor_min: int
    """Regions whose longer side is at least this are cut by a corridor instead of a wall."""
    corridor_width: int
    """Free cells across a corridor."""
    door_width: int
    """Wall cells a door opens."""
    extra_doors: float
    """Probability of a door between two spaces already connected another way."""

    @model_validator(mode="after")
    def _consistent(self) -> LayoutSpec:
        self.to_layout()  # its checks raise ValueError, which pydantic reports with the field
        return self

    @classmethod
    def of(cls, layout: Layout) -> LayoutSpec:
        return cls(**{name: getattr(layout, name) for name in cls.model_fields})

    def to_layout(self) -> Layout:
        return Layout(**self.model_dump())


class FloorplanPart(_Model):
    """Indoor floor plans: rooms, corridors and doors, no clutter
    (``benchmark.dataset.floorplan``)."""

    name: Literal["floorplan"]
    """Part kind: floor plans."""
    shape: tuple[int, int]
    """Size of this part's maps (height, width), in cells."""
    layout: LayoutSpec
    """Room, corridor and door parameters."""
    n_train: int = Field(ge=0)
    """Training maps of this part."""
    n_test: int = Field(ge=0)
    """Test maps of this part."""
    max_tries: int = Field(default=100, ge=1)
    """Plans the generator may reject before it gives up on one map."""

    @field_validator("shape")
    @classmethod
    def _shape_positive(cls, v: tuple[int, int]) -> tuple[int, int]:
        return _check_shape(v)

    def describe(self) -> str:
        return f"floorplan {_size(self.shape)}"


class FloorplanGenerator(FloorplanPart):
    """A dataset of floor plans only, all of one shape."""

    seed: int = Field(ge=0)
    """Dataset seed: map streams and every failure schedule and policy seed derive from it."""

    @property
    def parts(self) -> tuple[MapPart, ...]:
        fields = {name: getattr(self, name) for name in FloorplanPart.model_fields}
        return (FloorplanPart(**fields),)


MapPart = GeneratorSpec | ClutteredPart | FloorplanPart
"""A run of maps drawn the same way; map ``i`` of a split falls in the parts in order."""


class MixedGenerator(_Model):
    """Maps of several kinds and sizes in one dataset, part after part (``large-v1``)."""

    name: Literal["mixed"]
    """Generator: several parts."""
    seed: int = Field(ge=0)
    """Dataset seed: map streams and every failure schedule and policy seed derive from it."""
    parts: tuple[Annotated[ClutteredPart | FloorplanPart, Field(discriminator="name")], ...] = (
        Field(min_length=1)
    )
    """The parts; a split's maps are the first part's, then the second's, and so on."""

    @property
    def shape(self) -> tuple[int, int]:
        """The one shape of every map; a :class:`DatasetError` if the parts differ."""
        return _one_shape(p.shape for p in self.parts)

    @property
    def n_train(self) -> int:
        return sum(p.n_train for p in self.parts)

    @property
    def n_test(self) -> int:
        return sum(p.n_test for p in self.parts)

    def describe(self) -> str:
        return "mixed: " + "; ".join(
            f"{p.describe()} ({p.n_train} train, {p.n_test} test)" for p in self.parts
        )


class ImportedMap(_Model):
    """Where one imported map came from."""

    source: str
    """The file it was imported from, relative to the imported folder."""
    source_sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    """sha256 of that file as it was read."""
    shape: tuple[int, int]
    """Size of the map (height, width), in cells."""
    repaired: bool = False
    """Whether ``--repair`` changed the map (start cells cleared, enclaves filled)."""

    @field_validator("shape")
    @classmethod
    def _shape_positive(cls, v: tuple[int, int]) -> tuple[int, int]:
        return _check_shape(v)


class ImportedGenerator(_Model):
    """Maps a user brought (``mre-bench dataset import``); they are their own source."""

    name: Literal["imported"]
    """Generator: maps imported from files."""
    seed: int = Field(ge=0)
    """Dataset seed: every failure schedule and policy seed derives from it."""
    train: tuple[ImportedMap, ...]
    """Training maps, by index."""
    test: tuple[ImportedMap, ...]
    """Test maps, by index."""

    @property
    def shape(self) -> tuple[int, int]:
        """The one shape of every map; a :class:`DatasetError` if the maps differ."""
        return _one_shape(m.shape for m in (*self.train, *self.test))

    @property
    def n_train(self) -> int:
        return len(self.train)

    @property
    def n_test(self) -> int:
        return len(self.test)

    def describe(self) -> str:
        shapes = sorted({_size(m.shape) for m in (*self.train, *self.test)})
        return f"imported maps, {', '.join(shapes)}"


Generator = Annotated[
    GeneratorSpec | FloorplanGenerator | MixedGenerator | ImportedGenerator,
    Field(discriminator="name"),
]
"""Every generator a manifest can name, told apart by ``name``."""

GENERATOR_TAGS = frozenset({"usar-cluttered", "floorplan", "mixed", "imported", "cluttered"})
"""Names pydantic puts in an error's field path for a tagged union; dropped from messages."""


def map_shape(
    generator: GeneratorSpec | FloorplanGenerator | MixedGenerator | ImportedGenerator,
    split: str,
    index: int,
) -> tuple[int, int]:
    """Shape of map ``index`` of ``split``, as its generator defines it."""
    if isinstance(generator, ImportedGenerator):
        return (generator.train if split == "train" else generator.test)[index].shape
    return part_of(generator, split, index)[0].shape


def part_of(
    generator: GeneratorSpec | FloorplanGenerator | MixedGenerator, split: str, index: int
) -> tuple[MapPart, int]:
    """The part map ``index`` of ``split`` belongs to, and its index within that part."""
    for part in generator.parts:
        n = part.n_train if split == "train" else part.n_test
        if index < n:
            return part, index
        index -= n
    raise DatasetError(f"no {split} map {index} in the generator's parts")


class RulesSpec(_Model):
    """The protocol rules episodes of this dataset run under; mirrors :class:`Rules`."""

    n_robots: int = Field(ge=1)
    """Team size."""
    sensor_range: int = Field(ge=0)
    """Chebyshev sensing radius r_s, in cells."""
    comm_range: int = Field(ge=0)
    """Chebyshev communication radius r_c, in cells."""
    radio_down_steps: int = Field(ge=1)
    """Steps a radio stays down after a failed exchange, the failing step included."""
    t_max: int = Field(ge=1)
    """Last step of an episode."""
    message_bytes: int = Field(ge=0)
    """Largest message, as compact UTF-8 JSON."""

    @classmethod
    def of(cls, rules: Rules) -> RulesSpec:
        return cls(**{name: getattr(rules, name) for name in cls.model_fields})

    def to_rules(self) -> Rules:
        return Rules(**self.model_dump())


class ConditionSpec(_Model):
    """One test condition; mirrors :class:`Condition`."""

    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$")
    """Condition name, used in schedule ids and on the command line."""
    p_comm: float = Field(ge=0.0, le=1.0)
    """Probability that an exchange attempt fails."""
    p_scan: float = Field(ge=0.0, le=1.0)
    """Probability that a cell that would be observed is not recorded in that step."""
    p_act: float = Field(ge=0.0, le=1.0)
    """Probability that an intended move is replaced by a random free neighbour."""

    @classmethod
    def of(cls, condition: Condition) -> ConditionSpec:
        return cls(
            name=condition.name,
            p_comm=condition.p_comm,
            p_scan=condition.p_scan,
            p_act=condition.p_act,
        )

    def to_condition(self) -> Condition:
        return Condition(self.name, p_comm=self.p_comm, p_scan=self.p_scan, p_act=self.p_act)


class DatasetSpec(_Model):
    """What defines a dataset: everything :func:`build_dataset` needs to produce its files."""

    id: str
    """Dataset id, ``<name>-v<version>``, the name of its folder under ``datasets/``."""
    version: int = Field(ge=1)
    """Dataset version; equals the id's ``-v`` suffix. A frozen version never changes."""
    protocol: str
    """Protocol version the dataset was built for (``benchmark.api.protocol.PROTOCOL_VERSION``)."""
    description: str = ""
    """One line on what the dataset is for."""
    generator: Generator
    """Map generator and its parameters; ``name`` says which."""
    rules: RulesSpec
    """Rules every episode of the dataset runs under."""
    conditions: tuple[ConditionSpec, ...] = Field(min_length=1)
    """Test conditions, in index order (``EpisodeKey.condition`` indexes this)."""
    start_corners: tuple[str, ...] = Field(min_length=1)
    """Start corners, in index order (``EpisodeKey.start`` indexes this)."""
    replicates: int = Field(ge=1)
    """Failure schedules per (map, condition, start)."""

    @field_validator("start_corners")
    @classmethod
    def _known_corners(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        bad = [c for c in v if c not in START_CORNERS]
        if bad:
            raise ValueError(f"unknown start corners {bad}; expected some of {list(START_CORNERS)}")
        if len(set(v)) != len(v):
            raise ValueError("start corners repeat")
        return v

    @field_validator("conditions")
    @classmethod
    def _distinct_conditions(cls, v: tuple[ConditionSpec, ...]) -> tuple[ConditionSpec, ...]:
        names = [c.name for c in v]
        if len(set(names)) != len(names):
            raise ValueError(f"condition names repeat: {names}")
        return v

    @model_validator(mode="after")
    def _id_matches_version(self) -> DatasetSpec:
        m = DATASET_ID.match(self.id)
        if m is None:
            raise ValueError(f"id {self.id!r} is not of the form <name>-v<version>")
        if int(m.group(1)) != self.version:
            raise ValueError(f"id {self.id!r} does not end in -v{self.version}")
        return self

    def split_size(self, split: str) -> int:
        """Number of maps in ``split``; raises :class:`DatasetError` for an unknown split."""
        if split == "train":
            return self.generator.n_train
        if split == "test":
            return self.generator.n_test
        raise DatasetError(f"unknown split {split!r}; expected one of {list(SPLITS)}")

    def spec(self) -> DatasetSpec:
        """The defining part alone (a manifest without what building produced)."""
        return DatasetSpec(**{name: getattr(self, name) for name in DatasetSpec.model_fields})


class MapRecord(_Model):
    """Metadata of one map file, recorded when the map was drawn."""

    split: Split
    """Split the map belongs to."""
    index: int = Field(ge=0)
    """Index of the map in its split."""
    path: str
    """File of the map, relative to the dataset folder (``maps/<split>/<index>.txt``)."""
    density: float
    """Obstacle density drawn for the accepted draw (clutter), or the obstacle share
    ``obstacles / cells`` (floor plans, imported maps)."""
    obstacles: int = Field(ge=0)
    """Obstacle cells: ``round(density * cells)`` for ``usar-cluttered``, at least that for a
    ``cluttered`` part (walled-in cells filled after the draw)."""
    explorable: int = Field(ge=1)
    """Explorable cells: free cells and obstacle cells 8-adjacent to a free cell."""
    rejected: int = Field(ge=0)
    """Invalid draws the generator rejected before this map."""
    attempt: int = Field(default=0, ge=0)
    """Stream of the map: 0 is ``spawn_key=(split code, index)``; k > 0, used only when the map
    equalled an earlier map, is ``spawn_key=(split code, index, k)``."""


class DatasetManifest(DatasetSpec):
    """A built dataset: its spec plus every file's sha256, map metadata and schedule digests."""

    files: dict[str, str]
    """Every data file (relative POSIX path) and its sha256; the manifest itself is not listed."""
    maps: tuple[MapRecord, ...]
    """Every map, split by split in :data:`SPLITS` order, by index within a split."""
    schedules: dict[str, str]
    """``FailureSchedule.digest()`` of every episode of every split, keyed by schedule id
    ``<split>/<map>/<condition>/<corner>/<replicate>``, in protocol order."""

    @field_validator("files")
    @classmethod
    def _clean_files(cls, v: dict[str, str]) -> dict[str, str]:
        for path, digest in v.items():
            p = PurePosixPath(path)
            if p.is_absolute() or ".." in p.parts or "\\" in path or str(p) != path:
                raise ValueError(f"{path!r} is not a clean relative POSIX path")
            if path == MANIFEST_NAME:
                raise ValueError("the manifest cannot list itself")
            if not _SHA256.match(digest):
                raise ValueError(f"{path!r}: {digest!r} is not a lowercase sha256 hex digest")
        return v

    @field_validator("schedules")
    @classmethod
    def _clean_digests(cls, v: dict[str, str]) -> dict[str, str]:
        for key, digest in v.items():
            if not _SHA256.match(digest):
                raise ValueError(f"{key!r}: {digest!r} is not a lowercase sha256 hex digest")
        return v

    @model_validator(mode="after")
    def _maps_consistent(self) -> DatasetManifest:
        expected = [(s, i) for s in SPLITS for i in range(self.split_size(s))]
        got = [(m.split, m.index) for m in self.maps]
        if got != expected:
            raise ValueError(
                "maps must list every map of every split in order "
                f"(train 0..{self.generator.n_train - 1}, then test 0..{self.generator.n_test - 1})"
            )
        for m in self.maps:
            if m.path not in self.files:
                raise ValueError(f"map file {m.path!r} has no sha256 in files")
        return self


def parse_manifest(text: str | bytes, source: Path | str = MANIFEST_NAME) -> DatasetManifest:
    """Parse a manifest strictly (``"3"`` is no int); errors name ``source`` and the field."""
    try:
        return DatasetManifest.model_validate_json(text, strict=True)
    except ValidationError as exc:
        raise DatasetError(format_errors(source, exc, drop=GENERATOR_TAGS)) from None


def read_manifest(path: Path) -> DatasetManifest:
    """Read and parse the manifest file at ``path``."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise DatasetError(f"{path}: no such manifest") from None
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read the manifest: {exc.strerror}") from None
    return parse_manifest(data, path)


def dump_manifest(manifest: DatasetManifest) -> bytes:
    """The manifest file's bytes: indented JSON in field order, one trailing newline."""
    return (manifest.model_dump_json(indent=2) + "\n").encode()
