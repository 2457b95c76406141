"""Text made harmless to print: what a policy or a person wrote, with its control characters
escaped, for error messages, records and terminals. Standard library only, so the command line
loads it at start-up."""

from __future__ import annotations

import re

__all__ = ["printable"]

_UNPRINTABLE = re.compile(r"[\x00-\x1f\x7f-\x9f\u200e\u200f\u202a-\u202e\u2066-\u2069]")
"""C0 and C1 control characters (ESC and CSI among them), DEL, and the bidirectional marks and
overrides that reorder what a terminal shows."""


def printable(text: str, keep: str = "") -> str:
    """``text`` made harmless to print: every control character (ESC, CSI, carriage return,
    bidirectional overrides...) written as Python writes it in a string (``\\x1b``, ``\\r``),
    except those in ``keep`` (``"\\n\\t"`` where the layout needs them). Text that needs
    none is returned as it is."""
    if _UNPRINTABLE.search(text) is None:
        return text
    return _UNPRINTABLE.sub(lambda m: m[0] if m[0] in keep else repr(m[0])[1:-1], text)
