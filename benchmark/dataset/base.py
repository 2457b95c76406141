"""What every dataset module shares: the dataset errors and the strict base of its models."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class DatasetError(Exception):
    """A dataset that cannot be loaded or does not match its manifest; the message names the file
    and the field (or the schedule) that is wrong."""


class UnknownDatasetError(DatasetError):
    """No dataset of that id: a usage mistake; the message lists the available ids."""


class StrictModel(BaseModel):
    """A model a person may write: unknown fields are errors, values never change once made.

    The fields' docstrings are for readers only: pydantic's ``use_attribute_docstrings`` would
    parse this package's source on every import (about 0.1 s of every command that loads a
    dataset) for descriptions nothing reads."""

    model_config = ConfigDict(extra="forbid", frozen=True)
