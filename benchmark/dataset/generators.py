"""How a dataset's maps are drawn (or where they were imported from): the generator models.

A manifest's ``generator`` is one of :data:`Generator`; :func:`part_of` finds the part a map
belongs to and :func:`map_shape` its size.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Annotated, Literal

from pydantic import AfterValidator, Field, model_validator

from benchmark.dataset.base import DatasetError, StrictModel
from benchmark.dataset.floorplan import Layout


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


def _density(density_range: tuple[float, float]) -> str:
    low, high = density_range
    return f"density [{low:.2f}, {high:.2f})"


MapShape = Annotated[tuple[int, int], AfterValidator(_check_shape)]
"""A map size (height, width), at least 2x2 cells."""
DensityRange = Annotated[tuple[float, float], AfterValidator(_check_density)]
"""Obstacle densities [low, high), with 0 <= low <= high < 1."""


class GeneratorSpec(StrictModel):
    """How the maps are drawn: :func:`benchmark.sim.maps.generate_cluttered`, one stream per map."""

    name: Literal["usar-cluttered"]
    """Generator: uniformly random clutter, valid by rejection (``benchmark.sim.maps``)."""
    seed: int = Field(ge=0)
    """Dataset seed: map streams and every failure schedule and policy seed derive from it."""
    shape: MapShape
    """Map size (height, width), in cells."""
    density_range: DensityRange
    """Obstacle density is drawn uniformly from [low, high) for each map draw."""
    n_train: int = Field(ge=0)
    """Number of training maps."""
    n_test: int = Field(ge=0)
    """Number of test maps."""
    max_tries: int = Field(default=1000, ge=1)
    """Draws the generator may reject (invalid maps) before it gives up on one map."""

    @property
    def parts(self) -> tuple[MapPart, ...]:
        return (self,)

    def describe(self) -> str:
        return f"{self.name}, {_size(self.shape)}, {_density(self.density_range)}"


class ClutteredPart(StrictModel):
    """Maps of uniformly random clutter, as ``usar-cluttered``, but with walled-in free cells
    filled (``generate_cluttered(fill_enclaves=True)``): rejection alone never ends on large maps.
    """

    name: Literal["cluttered"]
    """Part kind: clutter with enclaves filled."""
    shape: MapShape
    """Size of this part's maps (height, width), in cells."""
    density_range: DensityRange
    """Obstacle density drawn uniformly from [low, high) for each map draw, before filling."""
    n_train: int = Field(ge=0)
    """Training maps of this part."""
    n_test: int = Field(ge=0)
    """Test maps of this part."""
    max_tries: int = Field(default=1000, ge=1)
    """Draws the generator may reject before it gives up on one map."""

    def describe(self) -> str:
        return f"cluttered {_size(self.shape)}, {_density(self.density_range)}, enclaves filled"


class LayoutSpec(StrictModel):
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


class FloorplanPart(StrictModel):
    """Indoor floor plans: rooms, corridors and doors, no clutter
    (``benchmark.dataset.floorplan``)."""

    name: Literal["floorplan"]
    """Part kind: floor plans."""
    shape: MapShape
    """Size of this part's maps (height, width), in cells."""
    layout: LayoutSpec
    """Room, corridor and door parameters."""
    n_train: int = Field(ge=0)
    """Training maps of this part."""
    n_test: int = Field(ge=0)
    """Test maps of this part."""
    max_tries: int = Field(default=100, ge=1)
    """Plans the generator may reject before it gives up on one map."""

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


class MixedGenerator(StrictModel):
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


class ImportedMap(StrictModel):
    """Where one imported map came from."""

    source: str
    """The file it was imported from, relative to the imported folder."""
    source_sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    """sha256 of that file as it was read."""
    shape: MapShape
    """Size of the map (height, width), in cells."""
    repaired: bool = False
    """Whether ``--repair`` changed the map (start cells cleared, enclaves filled)."""


class ImportedGenerator(StrictModel):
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
