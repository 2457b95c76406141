"""The definitions in code that the bundled datasets (``datasets/usar-v1``, ``floorplan-v1``,
``large-v1``) were frozen from, and :data:`SPECS`, where the next version is added."""

from __future__ import annotations

from benchmark.api.protocol import (
    PROTOCOL_VERSION,
    START_CORNERS,
    USAR_CONDITIONS,
    Condition,
    Rules,
)
from benchmark.dataset.generators import (
    ClutteredPart,
    FloorplanGenerator,
    FloorplanPart,
    GeneratorSpec,
    LayoutSpec,
    MixedGenerator,
)
from benchmark.dataset.manifest import ConditionSpec, DatasetSpec, RulesSpec

USAR_V1 = DatasetSpec(
    id="usar-v1",
    version=1,
    protocol=PROTOCOL_VERSION,
    description=(
        "20x20 urban search-and-rescue grids, uniformly random clutter at density 0.30-0.40; "
        "the test protocol of MRE-Bench v1"
    ),
    generator=GeneratorSpec(
        name="usar-cluttered",
        seed=20261214,
        shape=(20, 20),
        density_range=(0.30, 0.40),
        n_train=100,
        n_test=10,
    ),
    rules=RulesSpec.of(Rules()),
    conditions=tuple(ConditionSpec.of(c) for c in USAR_CONDITIONS),
    start_corners=START_CORNERS,
    replicates=3,
)
"""The definition ``datasets/usar-v1`` was frozen from. Once frozen, its manifest is the truth."""

IDEAL = Condition("ideal", p_comm=0.0, p_scan=0.0, p_act=0.0)
"""The original DME-DRL paper's setting: perfect communication, no scan or action failures."""

FLOORPLAN_LAYOUT = LayoutSpec(
    min_room=4,
    max_room=12,
    split_p=0.4,
    corridor_min=28,
    corridor_width=3,
    door_width=2,
    extra_doors=0.1,
)
"""Rooms 4 to 12 cells a side, corridors 3 cells wide, doors 2 cells wide (docs/datasets.md)."""

FLOORPLAN_V1 = DatasetSpec(
    id="floorplan-v1",
    version=1,
    protocol=PROTOCOL_VERSION,
    description=(
        "40x40 indoor floor plans (rooms, corridors, doors, no clutter); the original DME-DRL "
        "setting (ideal) and the usar failure conditions"
    ),
    generator=FloorplanGenerator(
        name="floorplan",
        shape=(40, 40),
        layout=FLOORPLAN_LAYOUT,
        n_train=50,
        n_test=10,
        seed=20261215,
    ),
    rules=RulesSpec.of(Rules(t_max=1000)),
    conditions=tuple(ConditionSpec.of(c) for c in (IDEAL, *USAR_CONDITIONS)),
    start_corners=START_CORNERS,
    replicates=3,
)
"""The definition ``datasets/floorplan-v1`` was frozen from."""

LARGE_V1 = DatasetSpec(
    id="large-v1",
    version=1,
    protocol=PROTOCOL_VERSION,
    description=(
        "100x100 and 200x200 maps, cluttered and floor plans, few episodes: how methods and "
        "the simulator scale"
    ),
    generator=MixedGenerator(
        name="mixed",
        seed=20261216,
        parts=tuple(
            part
            for size in (100, 200)
            for part in (
                ClutteredPart(
                    name="cluttered",
                    shape=(size, size),
                    density_range=(0.30, 0.40),
                    n_train=1,
                    n_test=1,
                ),
                FloorplanPart(
                    name="floorplan",
                    shape=(size, size),
                    layout=FLOORPLAN_LAYOUT.model_copy(update={"max_room": 16}),
                    n_train=1,
                    n_test=1,
                ),
            )
        ),
    ),
    rules=RulesSpec.of(Rules(t_max=30000)),
    conditions=tuple(ConditionSpec.of(c) for c in (IDEAL, USAR_CONDITIONS[1])),
    start_corners=START_CORNERS[:1],
    replicates=1,
)
"""The definition ``datasets/large-v1`` was frozen from."""


def with_validation(spec: DatasetSpec, maps: int, description: str) -> DatasetSpec:
    """The next version of ``spec`` with its last ``maps`` training maps carved off as a
    validation split: the same maps, the same test split and its schedules, byte for byte."""
    version = spec.version + 1
    name = spec.id.rsplit("-v", 1)[0]
    return spec.model_copy(
        update={
            "id": f"{name}-v{version}",
            "version": version,
            "description": description,
            "validation": maps,
        }
    )


USAR_V2 = with_validation(
    USAR_V1,
    10,
    "usar-v1 with a validation split: its last 10 training maps, for checkpoint and "
    "hyperparameter selection; the test split is usar-v1's, byte for byte",
)
"""The definition ``datasets/usar-v2`` was frozen from."""

FLOORPLAN_V2 = with_validation(
    FLOORPLAN_V1,
    10,
    "floorplan-v1 with a validation split: its last 10 training maps, for checkpoint and "
    "hyperparameter selection; the test split is floorplan-v1's, byte for byte",
)
"""The definition ``datasets/floorplan-v2`` was frozen from."""

SPECS: dict[str, DatasetSpec] = {
    s.id: s for s in (USAR_V1, FLOORPLAN_V1, LARGE_V1, USAR_V2, FLOORPLAN_V2)
}
"""Dataset definitions that ``build --freeze`` can create; add the next version here."""

SHARES_TEST_OF: dict[str, str] = {USAR_V2.id: USAR_V1.id, FLOORPLAN_V2.id: FLOORPLAN_V1.id}
"""A dataset that only adds a validation split -> the track whose test split it is, byte for
byte: its test results are that track's, so the leaderboard ranks methods there."""
