"""The consoles the commands print to, and the usage-error exit (code 2) most of them share.

Markup is off: paths, error messages and what a policy or manifest says are printed exactly as
they are (a ``[/]`` in them is text, never a style); styles are applied with :func:`styled`.
"""

from __future__ import annotations

import typer
from rich.console import Console
from rich.text import Text

err = Console(stderr=True, markup=False)
stdout = Console(markup=False)


def styled(style: str, label: str, rest: str = "") -> Text:
    """``label`` in ``style``, then ``rest`` as plain text."""
    return Text.assemble((label, style), rest)


def fail(message: str) -> typer.Exit:
    """Print ``message`` to stderr as an error; the caller raises the returned Exit (code 2)."""
    err.print(styled("bold red", "error:", f" {message}"), highlight=False)
    return typer.Exit(2)
