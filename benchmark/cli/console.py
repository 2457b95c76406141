"""The consoles the commands print to, and the usage-error exit (code 2) most of them share."""

from __future__ import annotations

import typer
from rich.console import Console

err = Console(stderr=True)
stdout = Console()


def fail(message: str) -> typer.Exit:
    """Print ``message`` to stderr as an error; the caller raises the returned Exit (code 2)."""
    err.print(f"[bold red]error:[/] {message}", highlight=False)
    return typer.Exit(2)
