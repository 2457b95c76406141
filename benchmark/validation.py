"""Readable pydantic errors: every file a person writes is validated, and a mistake names the
file and the field."""

from __future__ import annotations

import tomllib
from collections.abc import Collection
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ValidationError

Model = TypeVar("Model", bound=BaseModel)

TOO_DEEP = "values nested too deeply to read"
"""Why a file nested deeper than the interpreter's recursion limit is refused."""


def format_errors(source: Path | str, exc: ValidationError, drop: Collection[str] = ()) -> str:
    """One line per pydantic error: the file, the field path, what is wrong. Path parts in
    ``drop`` (the tags pydantic adds for a tagged union's member) are left out."""
    lines = []
    for err in exc.errors():
        if err["type"] == "json_invalid":
            lines.append(f"{source}: not valid JSON: {err.get('ctx', {}).get('error', err['msg'])}")
            continue
        loc = ".".join(str(p) for p in err["loc"] if p not in drop) or "(top level)"
        lines.append(f"{source}: field {loc!r}: {err['msg']}")
    return "\n".join(lines)


def read_toml_model(path: Path, model: type[Model], error: type[Exception]) -> Model:
    """Parse a TOML file a person wrote into ``model``; ``error`` names the file, and the field
    for a wrong value. A missing file raises ``FileNotFoundError`` for the caller to word."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:  # tomllib recurses once per nested array or inline table
        raise error(f"{path}: not valid TOML: {TOO_DEEP}") from None
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise error(format_errors(path, exc)) from None
    except RecursionError:
        raise error(f"{path}: {TOO_DEEP}") from None
