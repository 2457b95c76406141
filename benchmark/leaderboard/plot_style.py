"""How every figure of the leaderboard looks: each method's colour, marker, hatch and line
style, its name as figure text, and the SVG it is saved as.

Every figure is drawn with the chart style every chart shares (:mod:`benchmark.render.style`:
the Agg canvas attached directly, text as paths, a fixed id salt) and saved as SVG with no date,
so the same scores always give byte-identical files. A method keeps one colour
(and marker and line style) in every figure and on every build: :func:`method_styles`. The
bundled baselines have fixed colours (Okabe-Ito's, colour-blind safe, and one of Paul Tol's);
any other method's colour is picked from Tol's colour-blind-safe set by its name's sha256, so a
method added to the board never changes another's colour.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from benchmark.scoring.scores import Entry

BASELINE_COLOURS: dict[str, str] = {
    "nearest_frontier": "#0072B2",  # Okabe-Ito blue
    "dme_drl": "#D55E00",  # vermillion
    "market": "#009E73",  # bluish green
    "utility": "#CC79A7",  # reddish purple
    "minpos": "#E69F00",  # orange
    "planning": "#56B4E9",  # sky blue
    "random_walk": "#000000",  # black
    "random_frontier": "#882255",  # Tol's wine
    "mappo": "#332288",  # Tol's indigo
}
"""The bundled baselines' colours: Okabe-Ito's seven without yellow (too pale on white), and
two of Paul Tol's colour-blind-safe set; fixed, whatever else is on the board. MAPPO had a hashed
colour, Tol's sand, which beside minpos' orange read as the same orange."""

OTHER_COLOURS: tuple[str, ...] = (
    "#44AA99",  # teal
    "#117733",  # green
    "#999933",  # olive
    "#CC6677",  # rose
    "#AA4499",  # purple
    "#6699CC",  # Tol's medium-contrast blue
)
"""Colours of every other method: its name's sha256 picks one; one already taken on the site
gives way to the next free one (:func:`method_styles`). Sand is not among them: beside minpos'
orange it is the same orange."""

_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "h", "*")
_HATCHES = ("", "///", "\\\\\\", "xxx", "...", "+++", "ooo", "---")
_LINESTYLES: tuple[Any, ...] = (
    "-", (0, (5, 2)), (0, (1, 1.5)), (0, (5, 2, 1, 2)), (0, (9, 2)), (0, (5, 1.5, 1, 1.5, 1, 1.5)),
    (0, (2, 2)), (0, (9, 2, 2, 2)), (0, (3, 1, 1, 1, 1, 1)),
)  # fmt: skip
"""Nine markers and nine line styles, one each for the nine baselines."""
_CONDITION_LINESTYLES: tuple[Any, ...] = ("-", (0, (5, 2)), (0, (5, 2, 1, 2)), (0, (1, 1.2)))
"""Line styles of the conditions on a method's own figure, in the dataset's order."""

METRIC_LABELS: dict[str, str] = {
    "steps": "steps to full coverage",
    "distance": "team distance",
    "local_interactions": "local interactions",
    "contact_steps": "pair-steps in range",
    "objective": "objective (eq. 4)",
    "completion": "completion (%)",
    "time_to_50": "steps to 50 % coverage",
    "time_to_90": "steps to 90 % coverage",
    "time_to_100": "steps to 100 % coverage",
}
"""Axis labels of the metrics of :data:`benchmark.scoring.scores.METRICS`."""


@dataclass(frozen=True, slots=True)
class MethodStyle:
    colour: str
    marker: str
    hatch: str
    linestyle: Any


def stable_style(name: str) -> MethodStyle:
    """A method's own style, from its name alone: a baseline's fixed one, else picked by the
    bytes of its name's sha256 (never Python's ``hash``, which changes between runs)."""
    if name in BASELINE_COLOURS:
        i = list(BASELINE_COLOURS).index(name)
        return MethodStyle(BASELINE_COLOURS[name], _MARKERS[i], "", _LINESTYLES[i])
    h = hashlib.sha256(name.encode("utf-8")).digest()
    return MethodStyle(
        OTHER_COLOURS[h[0] % len(OTHER_COLOURS)], _MARKERS[h[1] % len(_MARKERS)],
        _HATCHES[1 + h[2] % (len(_HATCHES) - 1)], _LINESTYLES[h[3] % len(_LINESTYLES)],
    )  # fmt: skip


def method_styles(names: Sequence[str]) -> dict[str, MethodStyle]:
    """One style per method: its :func:`stable_style`, the baselines first, then by name.

    A baseline's colour never changes. Another method keeps its name's colour unless a method
    before it on the site has it; then it takes the next colour of :data:`OTHER_COLOURS` no one
    has, so every method of a site has a colour of its own while they last (with more methods
    than colours, the colour repeats and the marker and line style tell them apart). Where a
    method would share its colour *and* its marker or line style with one before it, it takes
    the next free marker or line style instead, so no two methods look alike in a line figure.
    """
    ordered = sorted(set(names), key=lambda n: (n not in BASELINE_COLOURS, n))
    styles: dict[str, MethodStyle] = {}
    for name in ordered:
        style = stable_style(name)
        taken = {s.colour for s in styles.values()}
        if name not in BASELINE_COLOURS and style.colour in taken:
            free = _next_free(style.colour, OTHER_COLOURS, taken)
            style = MethodStyle(free, style.marker, style.hatch, style.linestyle)
        same = [s for s in styles.values() if s.colour == style.colour]
        marker = _next_free(style.marker, _MARKERS, {s.marker for s in same})
        line = _next_free(style.linestyle, _LINESTYLES, [s.linestyle for s in same])
        hatch = _next_free(style.hatch, _HATCHES, {s.hatch for s in same})
        styles[name] = MethodStyle(style.colour, marker, hatch, line)
    return styles


def _next_free(value: Any, choices: Sequence[Any], used: Any) -> Any:
    """``value``, or the first of ``choices`` after it not ``used`` (``value`` if all are)."""
    start = list(choices).index(value)
    for k in range(len(choices)):
        candidate = choices[(start + k) % len(choices)]
        if candidate not in used:
            return candidate
    return value


LABEL_WIDTH = 28
"""Characters per line of a method's name in a legend; longer names wrap."""


def _wrap(name: str, width: int = LABEL_WIDTH) -> list[str]:
    """``name`` in lines of at most ``width`` characters, broken after ``_``, ``-`` or a space
    where it can be, anywhere where it cannot."""
    lines: list[str] = []
    current = ""
    for piece in re.findall(r"[^_\- ]*[_\- ]|[^_\- ]+", name):
        while len(piece) > width:
            if current:
                lines.append(current)
                current = ""
            lines.append(piece[:width])
            piece = piece[width:]
        if len(current) + len(piece) > width:
            lines.append(current)
            current = ""
        current += piece
    if current or not lines:
        lines.append(current)
    return [line.rstrip() or line for line in lines]


def label(name: str) -> str:
    """A method's name as matplotlib text: no mathtext, never hidden from a legend (a leading
    ``_`` would hide it), wrapped past :data:`LABEL_WIDTH` characters."""
    text = "\n".join(_wrap(name)).replace("$", r"\$")
    return "\u200b" + text if text.startswith("_") else text


# ------------------------------------------------------------------------------------ helpers


def _save(fig: Figure, path: Path) -> tuple[float, float]:
    """Write ``fig`` as SVG; returns its size in inches."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="svg", metadata={"Date": None})
    w, h = fig.get_size_inches()
    return float(w), float(h)


def _method_handles(entries: Sequence[Entry], styles: dict[str, MethodStyle]) -> list[Any]:
    return [
        Patch(
            facecolor=styles[e.name].colour,
            hatch=styles[e.name].hatch,
            edgecolor="white" if styles[e.name].hatch else styles[e.name].colour,
            label=label(e.name),
        )
        for e in entries
    ]


def _line_handles(
    entries: Sequence[Entry], styles: dict[str, MethodStyle], markers: bool = True
) -> list[Any]:
    return [
        Line2D(
            [], [], color=styles[e.name].colour,
            marker=styles[e.name].marker if markers else "none", markersize=4,
            linestyle=styles[e.name].linestyle, linewidth=1.4, label=label(e.name),
        )
        for e in entries
    ]  # fmt: skip


def _legend_columns(entries: Sequence[Entry]) -> int:
    """As many columns as fit under a full-width figure: four names of up to 18 characters."""
    longest = max((max(map(len, _wrap(e.name))) for e in entries), default=1)
    return max(1, min(len(entries), 4, 96 // (longest + 6)))
