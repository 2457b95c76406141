"""Readable pydantic errors: every file a person writes is validated, and a mistake names the
file and the field."""

from __future__ import annotations

from collections.abc import Collection
from pathlib import Path

from pydantic import ValidationError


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
