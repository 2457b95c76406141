"""How names and numbers read on the site: the site's file names, slugs, manifest links,
numbers with their intervals as the tables show them, and the split a learned method's weights
came from."""

from __future__ import annotations

import hashlib
import re

from benchmark.scoring.scores import Entry, Interval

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


def track_page(track: str) -> str:
    """A track's own page: its leaders, overview, rankings, figures and compute."""
    return f"track-{slug(track)}.html"


def sorted_page(key: str, track: str | None = None) -> str:
    """The page whose ranking tables are sorted by column ``key``: a track's page (or the
    index, where tables once were) and its copies ``...-by-<key>.html``."""
    page = INDEX if track is None else track_page(track)
    return page if key == "rank" else page.replace(".html", f"-by-{key}.html")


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


def entry_trained(entry: Entry | None) -> str:
    """:func:`trained_note` of a scored entry, on its own dataset."""
    return "" if entry is None else trained_note(entry.trained, entry.trained_on, entry.dataset)


# ------------------------------------------------------------------------- training splits

OWN = "own"
"""Weights that learned from the track's own family of datasets (usar-v1 <- usar-v2/train)."""
TRANSFER = "transfer"
"""Weights that learned from another family's maps (large-v1 <- floorplan-v2/train)."""
KIND_TEXT = {OWN: "trained here", TRANSFER: "transferred"}


def family(dataset: str) -> str:
    """A dataset's family: its name without its version (``usar-v2`` -> ``usar``)."""
    return re.sub(r"-v\d+$", "", dataset)


def training_kind(track: str, split: str | None) -> str:
    """:data:`OWN` when ``split`` (``DATASET/SPLIT``) is of ``track``'s family, else
    :data:`TRANSFER`; empty when the split is unknown."""
    if not split:
        return ""
    return OWN if family(split.split("/", 1)[0]) == family(track) else TRANSFER


def trained_note(trained: bool, split: str | None, track: str) -> str:
    """How a list names a learned method's weights on ``track``: ``trained on usar-v2/train``,
    ``trained on floorplan-v2/train (transferred)``; empty for a method that learned nothing."""
    if not trained:
        return ""
    if not split:
        return "trained, on an unknown split"
    kind = training_kind(track, split)
    return f"trained on {split}" + (" (transferred)" if kind == TRANSFER else "")
