"""The consoles the commands print to, and the usage-error exit (code 2) most of them share.

Markup is off: paths, error messages and what a policy or manifest says are printed exactly as
they are (a ``[/]`` in them is text, never a style); styles are applied with :func:`styled`.

Every console here is a :class:`SafeConsole`: what it prints comes from policies (their errors
and reprs) and from files people wrote (manifests, records, maps), so a control character in any
text, table cell or styled label is printed as its escape (``\\x1b``), never sent to the
terminal, where it could clear the screen or paint a verdict of its own.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import typer
from rich.console import Console, ConsoleOptions, RenderableType
from rich.segment import Segment
from rich.text import Text

from benchmark.api.text import printable

LAYOUT = "\n\t"
"""The control characters a console still prints: those of the layout."""


def _printable_text(text: Text) -> Text:
    """``text`` with its control characters escaped, each piece keeping its styles."""
    if printable(text.plain, LAYOUT) == text.plain:
        return text
    cuts = sorted({edge for span in text.spans for edge in (span.start, span.end)})
    safe = text.blank_copy()
    for piece in text.divide(cuts):
        start = len(safe)
        safe.append(printable(piece.plain, LAYOUT))
        for span in piece.spans:  # the cuts make every span cover its whole piece
            safe.stylize(span.style, start, len(safe))
    return safe


class SafeConsole(Console):
    """A rich console that never prints a control character other than newline and tab.

    Strings are escaped before rich parses them (markup and highlighting see the escaped text),
    :class:`~rich.text.Text` is rebuilt with its styles, and, as the last net, every segment of
    text any renderable yields (table cells, panels) is escaped; rich's own control segments
    (cursor moves of a progress bar) pass.
    """

    def render_str(self, text: str, **kwargs: Any) -> Text:
        return super().render_str(printable(text, LAYOUT), **kwargs)

    def render(
        self, renderable: RenderableType, options: ConsoleOptions | None = None
    ) -> Iterable[Segment]:
        if isinstance(renderable, Text):
            renderable = _printable_text(renderable)
        for segment in super().render(renderable, options):
            if segment.control is None:
                text = printable(segment.text, LAYOUT)
                if text is not segment.text:
                    segment = Segment(text, segment.style)
            yield segment


err = SafeConsole(stderr=True, markup=False)
stdout = SafeConsole(markup=False)


def styled(style: str, label: str, rest: str = "") -> Text:
    """``label`` in ``style``, then ``rest`` as plain text, both :func:`printable`."""
    return Text.assemble((printable(label, LAYOUT), style), printable(rest, LAYOUT))


def fail(message: str) -> typer.Exit:
    """Print ``message`` to stderr as an error; the caller raises the returned Exit (code 2)."""
    err.print(styled("bold red", "error:", f" {message}"), highlight=False)
    return typer.Exit(2)
