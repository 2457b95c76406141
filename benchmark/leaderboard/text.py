"""How names and numbers read on the site: the site's file names, slugs, manifest links, and
numbers with their intervals as the tables show them."""

from __future__ import annotations

import hashlib
import re

from benchmark.scoring.scores import Interval

INDEX = "index.html"
PROTOCOL_PAGE = "protocol.html"
PLOTS = "plots"
REPLAYS = "replays"


# ----------------------------------------------------------------------------------- names


def slug(text: str) -> str:
    """A safe file-name or id fragment: lowercase letters, digits, ``_`` and ``-``.

    Text that is not already of that form gets a digest suffix, so two names never share a slug.
    """
    clean = re.sub(r"[^a-z0-9_-]+", "_", text.lower()).strip("_-")[:64]
    if clean != text or not clean:
        clean = f"{clean or 'x'}-{hashlib.sha256(text.encode()).hexdigest()[:8]}"
    return clean


def method_page(name: str) -> str:
    return f"method-{slug(name)}.html"


def sorted_page(key: str) -> str:
    return INDEX if key == "rank" else f"index-by-{key}.html"


def web_link(value: str | None) -> dict[str, str] | None:
    """``{"text", "url"}`` of a manifest field; ``url`` only for a plain http(s) address."""
    if value is None:
        return None
    text = value.strip()
    url = text if re.fullmatch(r"https?://[^\s<>\"'`]+", text) else ""
    return {"text": value, "url": url}


# ------------------------------------------------------------------------------ formatting


DIGITS = {"objective": 0, "completion": 0}
"""Decimals shown per metric (1 where not listed); completion is shown in percent."""


def number(value: float, metric: str, signed: bool = False) -> str:
    """``value`` of ``metric`` as shown: its decimals (:data:`DIGITS`), completion in percent."""
    scale = 100.0 if metric == "completion" else 1.0
    digits = DIGITS.get(metric, 1)
    v = value * scale
    if abs(v) < 0.5 * 10.0**-digits:
        v = 0.0  # no "-0.0"
    text = f"{v:+.{digits}f}" if signed else f"{v:.{digits}f}"
    return f"{text} %" if metric == "completion" else text


def interval_text(iv: Interval, metric: str, signed: bool = False) -> tuple[str, str]:
    """(mean, "[low, high]") as shown."""
    low, high = number(iv.low, metric, signed), number(iv.high, metric, signed)
    if metric == "completion":
        low, high = low.removesuffix(" %"), high.removesuffix(" %")
    return number(iv.mean, metric, signed), f"[{low}, {high}]"


def percent(share: float) -> str:
    return f"{100 * share:.0f} %"


def sort_value(value: float | None) -> str:
    return "" if value is None else repr(float(value))
