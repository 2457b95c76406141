"""What every dataset module shares: the dataset errors and the strict base of its models."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class DatasetError(Exception):
    """A dataset that cannot be loaded or does not match its manifest; the message names the file
    and the field (or the schedule) that is wrong."""


class UnknownDatasetError(DatasetError):
    """No dataset of that id: a usage mistake; the message lists the available ids."""


class StrictModel(BaseModel):
    """A model a person may write: unknown fields are errors, values never change once made."""

    model_config = ConfigDict(extra="forbid", frozen=True, use_attribute_docstrings=True)
