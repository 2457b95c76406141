"""Frozen, versioned datasets: maps, rules, conditions and failure-schedule digests.

``load_dataset("usar-v1")`` gives a :class:`Dataset` whose :meth:`Dataset.episode` builds the
:class:`benchmark.sim.episode.EpisodeSpec` of any episode of the protocol. ``docs/datasets.md``
describes the format, the generator, and the rule that a frozen dataset never changes. Built on
the simulator (maps, schedules, episode specs); imported by the harness, the environments and
everything above them, never by the simulator.
"""

from benchmark.dataset.base import DatasetError, UnknownDatasetError
from benchmark.dataset.bundled import SPECS, USAR_V1
from benchmark.dataset.generate import (
    build_dataset,
    diff_trees,
    episode_keys,
    rebuild_and_compare,
    schedule_id,
)
from benchmark.dataset.generators import GeneratorSpec
from benchmark.dataset.manifest import (
    MANIFEST_NAME,
    SPLITS,
    ConditionSpec,
    DatasetManifest,
    DatasetSpec,
    MapRecord,
    RulesSpec,
    read_manifest,
)
from benchmark.dataset.store import Dataset, datasets_root, list_datasets, load_dataset

__all__ = [
    "MANIFEST_NAME",
    "SPECS",
    "SPLITS",
    "USAR_V1",
    "ConditionSpec",
    "Dataset",
    "DatasetError",
    "DatasetManifest",
    "DatasetSpec",
    "GeneratorSpec",
    "MapRecord",
    "RulesSpec",
    "UnknownDatasetError",
    "build_dataset",
    "datasets_root",
    "diff_trees",
    "episode_keys",
    "list_datasets",
    "load_dataset",
    "read_manifest",
    "rebuild_and_compare",
    "schedule_id",
]
