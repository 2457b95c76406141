"""Submissions: a folder with a ``submission.toml`` manifest and the policy code it names.

Every bundled baseline is a submission of exactly this form.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
import re
import sys
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    StrictInt,
    field_validator,
    model_serializer,
    model_validator,
)

from benchmark.api.policy import PolicyFactory, describe
from benchmark.sim.watchdog import InterruptWatch
from benchmark.validation import read_toml_model

MANIFEST_NAME = "submission.toml"


class SubmissionError(Exception):
    """A submission that cannot be used; the message names the file and the field."""


MANIFEST_MAX_BYTES = 64 << 10
"""The largest ``submission.toml`` read: the text fields' limits, with room to spare."""

_Line = Annotated[str, Field(min_length=1, max_length=300)]
_Seed = Annotated[StrictInt, Field(ge=0, le=2**32 - 1)]
"""A training run's name: the seed it trained with (what ``numpy``'s seeding takes)."""


class SubmissionManifest(BaseModel):
    """The manifest a contributor writes, ``submission.toml``. Text has size limits, since the
    leaderboard shows it (``submissions/README.md`` lists them)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(pattern=r"^[a-z0-9][a-z0-9_\-]{0,63}$")
    """Short identifier: lowercase letters, digits, ``_`` and ``-``."""
    version: str = Field(min_length=1, max_length=64)
    """The method's own version, bumped when its code or weights change."""
    authors: list[_Line] = Field(min_length=1, max_length=50)
    description: str = Field(min_length=1, max_length=4000)
    """One paragraph: what the method does."""
    paper: str | None = Field(default=None, max_length=1000)
    """Citation or link of the paper the method comes from."""
    code: str | None = Field(default=None, max_length=300)
    """Link to the method's own code, if any."""
    entry_point: str = Field(
        pattern=r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_]\w*$"
    )
    """``module:factory``: a module inside the folder and its ``make_policy(ctx)`` callable."""
    trained: bool = False
    """Whether the method learned anything from data."""
    trained_on: str | dict[str, str] | None = None
    """What it learned from, never a test split: a dataset and split (``usar-v1/train``), or,
    for a method with weights per track, a table from each dataset it runs on to the split its
    weights for that dataset learned from (``"large-v1" = "floorplan-v1/train"``). With a table,
    it runs on those datasets only."""
    files: dict[str, str] = Field(default_factory=dict, max_length=200)
    """Extra files it needs (weights), relative path -> sha256."""
    training_runs: dict[str, Annotated[list[_Seed], Field(max_length=100)]] | None = Field(
        default=None, max_length=50
    )
    """For a trained method shipping several independent training runs: a table from each
    dataset it runs on to the runs it ships for it, each named by the seed it trained with
    (``"usar-v1" = [0, 1, 2, 3, 4]``). ``mre-bench run --training-run K`` plays run K; without
    it the submission's default weights play. None: one run (the default weights) everywhere."""

    @model_serializer(mode="wrap")
    def _leave_out_unset_runs(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        # A manifest without training runs dumps exactly as before the field existed, so the
        # records made from it (which embed it) keep their bytes.
        data = handler(self)
        if self.training_runs is None:
            data.pop("training_runs", None)
        return data

    @field_validator("training_runs")
    @classmethod
    def _distinct_runs(cls, value: dict[str, list[int]] | None) -> dict[str, list[int]] | None:
        for dataset, runs in (value or {}).items():
            if not runs:
                raise ValueError(f"{dataset!r} lists no run; leave the dataset out instead")
            if len(set(runs)) != len(runs):
                raise ValueError(f"{dataset!r} lists a seed twice: {runs}; runs must be distinct")
        return value

    @model_validator(mode="after")
    def _runs_of_trained_datasets(self) -> SubmissionManifest:
        if self.training_runs is None:
            return self
        if not self.trained:
            raise ValueError(
                "field 'training_runs': an untrained method has no training runs (trained = false)"
            )
        for dataset in self.training_runs:
            if not self.meant_for(dataset):
                raise ValueError(
                    f"field 'training_runs': dataset {dataset!r} is not one 'trained_on' "
                    "has weights for"
                )
        return self

    @field_validator("trained_on")
    @classmethod
    def _training_splits(cls, value: str | dict[str, str] | None) -> str | dict[str, str] | None:
        splits = value.values() if isinstance(value, dict) else [] if value is None else [value]
        for split in splits:
            if not re.fullmatch(r"[^/\s]+/[^/\s]+", split):
                raise ValueError(f"{split!r} is not DATASET/SPLIT, e.g. 'usar-v1/train'")
            if split.endswith("/test"):
                raise ValueError(f"{split!r} is a test split: a method never learns from one")
        return value

    def training_split(self, dataset: str) -> str | None:
        """The split its weights for ``dataset`` learned from (None: not trained, or no
        weights for that dataset)."""
        if isinstance(self.trained_on, dict):
            return self.trained_on.get(dataset)
        return self.trained_on

    def meant_for(self, dataset: str) -> bool:
        """Whether it is meant to run on ``dataset``: untrained, or trained for it."""
        if not self.trained:
            return True
        if isinstance(self.trained_on, dict):
            return dataset in self.trained_on
        return (self.trained_on or "").startswith(f"{dataset}/")

    def runs_for(self, dataset: str) -> list[int]:
        """The training runs it ships for ``dataset``, by seed (empty: the default weights only)."""
        return list((self.training_runs or {}).get(dataset, []))

    def check_training_run(self, dataset: str, training_run: int | None, where: Path) -> None:
        """Refuse a training run the manifest does not declare for ``dataset``."""
        if training_run is None:
            return
        runs = self.runs_for(dataset)
        if training_run not in runs:
            has = f"has runs {runs}" if runs else "declares no training run"
            raise SubmissionError(
                f"{where}: field 'training_runs' {has} for dataset {dataset!r}; "
                f"no run {training_run}"
            )

    def check_dataset(self, dataset: str, where: Path) -> None:
        """Refuse a dataset a per-track ``trained_on`` table has no weights for."""
        if isinstance(self.trained_on, dict) and dataset not in self.trained_on:
            raise SubmissionError(
                f"{where}: field 'trained_on' has weights for {', '.join(self.trained_on)}; "
                f"none for dataset {dataset!r}"
            )


@dataclass(frozen=True)
class Submission:
    """A folder whose manifest and files were checked; none of its code was imported (an
    untrusted submission's runs nowhere but in the sandbox)."""

    root: Path
    manifest: SubmissionManifest


@dataclass(frozen=True)
class LoadedSubmission(Submission):
    """The same, with its factory imported into this process: trusted code only."""

    factory: PolicyFactory


def read_manifest(folder: Path) -> SubmissionManifest:
    path = folder / MANIFEST_NAME
    if not folder.is_dir():
        raise SubmissionError(f"{folder}: not a folder")
    if not path.is_file():
        raise SubmissionError(f"{path}: missing; a submission folder holds a {MANIFEST_NAME}")
    size = path.stat().st_size
    if size > MANIFEST_MAX_BYTES:
        raise SubmissionError(
            f"{path}: {size} bytes, over the {MANIFEST_MAX_BYTES}-byte limit of a manifest"
        )
    return read_toml_model(path, SubmissionManifest, SubmissionError)


def check_files(folder: Path, manifest: SubmissionManifest) -> None:
    """Every listed file exists inside the folder and matches its sha256."""
    for rel, expected in manifest.files.items():
        path = (folder / rel).resolve()
        if folder.resolve() not in path.parents:
            raise SubmissionError(
                f"{folder / MANIFEST_NAME}: field 'files.{rel}' leaves the folder"
            )
        if not path.is_file():
            raise SubmissionError(f"{folder / MANIFEST_NAME}: field 'files.{rel}': file is missing")
        actual = hashlib.sha256(path.read_bytes()).hexdigest()
        if actual != expected:
            raise SubmissionError(
                f"{path}: sha256 {actual} does not match field 'files.{rel}' ({expected})"
            )


RECORDS_FOLDER = "runs"
"""A submission's run records, under its folder: outputs, never code."""
DOCUMENTATION_FOLDER = "training"
"""Any folder of this name holds training logs and curves: documentation, not behaviour."""


def _documentation_or_output(rel: Path) -> bool:
    """Files that cannot change what the code does: run records, Python caches, Markdown
    anywhere, and everything inside a ``training/`` folder (logs and curves)."""
    return (
        rel.parts[0] == RECORDS_FOLDER
        or "__pycache__" in rel.parts
        or rel.suffix in (".pyc", ".pyo")
        or rel.suffix.lower() == ".md"
        or DOCUMENTATION_FOLDER in rel.parts[:-1]
    )


def digest_files(folder: Path) -> list[Path]:
    """The files of a submission folder that :func:`code_digest` covers (code, weights, data),
    relative to it, sorted: also exactly what the sandbox mounts of the folder.

    A symlink anywhere in the folder is refused rather than followed: its target could lie
    outside the folder, or change without the folder changing.
    """
    root = Path(folder).resolve()
    if not root.is_dir():
        raise SubmissionError(f"{folder}: not a folder")
    covered = []
    for where, dirs, files in os.walk(root, followlinks=False):
        for name in sorted(dirs + files):
            path = Path(where, name)
            if path.is_symlink():
                raise SubmissionError(
                    f"{path}: a symlink; a submission folder holds plain files only"
                )
        rel_dir = Path(where).relative_to(root)
        covered += [rel for f in files if not _documentation_or_output(rel := rel_dir / f)]
    return sorted(covered, key=lambda rel: rel.as_posix())


def code_digest(folder: Path) -> str:
    """sha256 over every file :func:`digest_files` lists (relative path and bytes), in order.

    Documentation (``*.md``, ``training/`` logs and curves), run records and caches are left
    out, so documenting a result never invalidates its record.
    """
    h = hashlib.sha256()
    root = Path(folder).resolve()
    for rel in digest_files(root):
        h.update(json.dumps(rel.as_posix()).encode())
        h.update(hashlib.sha256((root / rel).read_bytes()).digest())
    return h.hexdigest()


_IMPORTED: dict[str, str] = {}
"""Package name -> code digest of the folder when its modules were imported."""


def _package_name(folder: Path) -> str:
    # Stable for a folder (compiled-code caches such as numba's key on the module name), so an
    # edit of the code is handled by importing the package again, below.
    where = hashlib.sha256(str(folder.resolve()).encode()).hexdigest()[:12]
    return f"_mre_submission_{re.sub(r'[^A-Za-z0-9_]', '_', folder.name)}_{where}"


def _forget_if_changed(package: str, folder: Path) -> None:
    """A submission edited within one process is imported afresh, never served from the
    modules of its old code."""
    digest = code_digest(folder)
    if _IMPORTED.get(package, digest) != digest:
        for name in [m for m in sys.modules if m == package or m.startswith(package + ".")]:
            del sys.modules[name]
        importlib.invalidate_caches()
    _IMPORTED[package] = digest


def load_factory(folder: Path, entry_point: str) -> PolicyFactory:
    """Import ``module:factory`` from the folder, as a package so relative imports work."""
    module_name, _, attr = entry_point.partition(":")
    where = f"{folder / MANIFEST_NAME}: field 'entry_point' ({entry_point!r})"
    if not (folder / (module_name.replace(".", "/") + ".py")).is_file():
        raise SubmissionError(f"{where}: no file {module_name.replace('.', '/')}.py in {folder}")
    package = _package_name(folder)
    _forget_if_changed(package, folder)
    if package not in sys.modules:
        pkg = types.ModuleType(package)
        pkg.__path__ = [str(folder.resolve())]
        sys.modules[package] = pkg
    with InterruptWatch() as interrupts:
        try:
            module = importlib.import_module(f"{package}.{module_name}")
        except KeyboardInterrupt as exc:
            if interrupts.real:  # a Ctrl-C while it imported
                raise
            raise SubmissionError(f"{where}: importing it raised {describe(exc)}") from exc
        except Exception as exc:
            raise SubmissionError(f"{where}: importing it raised {describe(exc)}") from exc
    factory = getattr(module, attr, None)
    if not callable(factory):
        raise SubmissionError(f"{where}: {module_name} has no callable {attr!r}")
    return factory


def inspect_submission(folder: Path) -> Submission:
    """The manifest and file checks of a folder, without importing any of its code: what an
    untrusted (sandboxed) run knows of it in the simulator's process."""
    folder = Path(folder)
    manifest = read_manifest(folder)
    check_files(folder, manifest)
    return Submission(folder, manifest)


def load_submission(folder: Path) -> LoadedSubmission:
    """The same, and its factory imported into this process: for trusted code only."""
    sub = inspect_submission(folder)
    factory = load_factory(sub.root, sub.manifest.entry_point)
    return LoadedSubmission(sub.root, sub.manifest, factory)
