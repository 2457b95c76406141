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
from pathlib import Path, PurePosixPath
from typing import Literal

from pydantic import Field, ValidationError, field_validator, model_validator

from benchmark.api.protocol import START_CORNERS, Condition, Rules
from benchmark.dataset.base import DatasetError, StrictModel, UnknownDatasetError

# The generator models were first defined here; they stay importable from this module.
from benchmark.dataset.generators import (
    GENERATOR_TAGS,
    ClutteredPart,
    FloorplanGenerator,
    FloorplanPart,
    Generator,
    GeneratorSpec,
    ImportedGenerator,
    ImportedMap,
    LayoutSpec,
    MapPart,
    MixedGenerator,
    map_shape,
    part_of,
)
from benchmark.sim.schedule import SPLIT_CODES
from benchmark.validation import format_errors

__all__ = [
    "DATASET_ID",
    "GENERATOR_TAGS",
    "MANIFEST_NAME",
    "SPLITS",
    "ClutteredPart",
    "ConditionSpec",
    "DatasetError",
    "DatasetManifest",
    "DatasetSpec",
    "FloorplanGenerator",
    "FloorplanPart",
    "Generator",
    "GeneratorSpec",
    "ImportedGenerator",
    "ImportedMap",
    "LayoutSpec",
    "MapPart",
    "MapRecord",
    "MixedGenerator",
    "RulesSpec",
    "Split",
    "UnknownDatasetError",
    "dump_manifest",
    "map_shape",
    "parse_manifest",
    "part_of",
    "read_manifest",
]

MANIFEST_NAME = "manifest.json"
Split = Literal["train", "validation", "test"]
SPLITS: tuple[Split, ...] = ("train", "validation", "test")
"""Splits in build order: every split's maps are drawn after the maps of the splits before it
(validation's are the last maps drawn for training: see :attr:`DatasetSpec.validation`)."""

_SHA256 = re.compile(r"^[0-9a-f]{64}$")
DATASET_ID = re.compile(r"^[a-z0-9][a-z0-9-]*-v([0-9]+)$")

assert set(SPLITS) == set(SPLIT_CODES), "every split needs a code in benchmark.sim.schedule"


class RulesSpec(StrictModel):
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


class ConditionSpec(StrictModel):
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


class DatasetSpec(StrictModel):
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
    validation: int = Field(default=0, ge=0, exclude_if=lambda v: v == 0)
    """Maps carved from the training maps for validation: the last ``validation`` maps drawn for
    training (the same grids as map ``n_train - validation + j`` of a dataset without a
    validation split) are validation maps ``0 ..``, with schedules of their own; the training
    split keeps the rest. Left out of the manifest when 0, so the manifests frozen before the
    field existed keep their bytes."""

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

    @model_validator(mode="after")
    def _validation_from_training(self) -> DatasetSpec:
        if self.validation and self.validation >= self.generator.n_train:
            raise ValueError(
                f"field 'validation' ({self.validation}) must leave training maps: the "
                f"generator draws {self.generator.n_train}"
            )
        return self

    def split_size(self, split: str) -> int:
        """Number of maps in ``split``; raises :class:`DatasetError` for an unknown split."""
        if split == "train":
            return self.generator.n_train - self.validation
        if split == "validation":
            return self.validation
        if split == "test":
            return self.generator.n_test
        raise DatasetError(f"unknown split {split!r}; expected one of {list(SPLITS)}")

    def drawn_as(self, split: str, index: int) -> tuple[str, int]:
        """Which map the generator draws for map ``index`` of ``split``: a validation map is
        one of the training maps, the last ones."""
        if split == "validation":
            return "train", self.generator.n_train - self.validation + index
        return split, index

    def spec(self) -> DatasetSpec:
        """The defining part alone (a manifest without what building produced)."""
        return DatasetSpec(**{name: getattr(self, name) for name in DatasetSpec.model_fields})


class MapRecord(StrictModel):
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
            order = ", then ".join(
                f"{s} 0..{self.split_size(s) - 1}" for s in SPLITS if self.split_size(s)
            )
            raise ValueError(f"maps must list every map of every split in order ({order})")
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
