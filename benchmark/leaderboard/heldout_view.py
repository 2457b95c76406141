"""The index's held-out tables: per track, each method's held-out mean steps beside its public
one, the difference with its interval, and the flag of :mod:`benchmark.scoring.heldout`."""

from __future__ import annotations

from dataclasses import dataclass

from benchmark.leaderboard.text import entry_trained, interval_text, method_page, slug
from benchmark.scoring.heldout import RULE, HeldoutComparison, HeldoutRow, HeldoutTrack
from benchmark.scoring.scores import RANK_METRIC, Entry, Interval


@dataclass
class HeldoutRowView:
    name: str
    href: str
    swatch: str
    public: tuple[str, str] | None
    heldout: tuple[str, str]
    difference: tuple[str, str] | None
    flagged: bool
    maps: str
    trained: str = ""
    """The split a learned method's weights on this track came from (:func:`entry_trained`)."""


@dataclass
class HeldoutView:
    id: str
    round: str
    manifest_sha256: str
    seed: str | None
    rule: str
    rows: list[HeldoutRowView]

    @property
    def flagged(self) -> list[str]:
        return [r.name for r in self.rows if r.flagged]


def _text(iv: Interval | None, signed: bool = False) -> tuple[str, str] | None:
    return None if iv is None else interval_text(iv, RANK_METRIC, signed)


def _row(r: HeldoutRow, swatches: dict[str, str], pages: set[str], trained: str) -> HeldoutRowView:
    return HeldoutRowView(
        name=r.name,
        href=method_page(r.name) if r.name in pages else "",
        swatch=swatches.get(r.name, ""),
        public=_text(r.public),
        heldout=interval_text(r.heldout, RANK_METRIC),
        difference=_text(r.difference, True),
        flagged=r.flagged,
        maps=f"{r.public_maps} / {r.heldout_maps}",
        trained=trained,
    )


def _view(
    track: HeldoutTrack, swatches: dict[str, str], pages: set[str],
    entries: dict[tuple[str, str], Entry],
) -> HeldoutView:  # fmt: skip
    rows = [_row(r, swatches, pages, entry_trained(entries.get((r.name, track.track))))
            for r in track.rows]  # fmt: skip
    return HeldoutView(f"heldout-{slug(track.round)}", track.round, track.manifest_sha256,
                       track.seed, RULE, rows)  # fmt: skip


def heldout_views(
    comparison: HeldoutComparison | None, dataset: str, swatches: dict[str, str], pages: set[str],
    entries: dict[tuple[str, str], Entry] | None = None,
) -> list[HeldoutView]:  # fmt: skip
    """The held-out tables of one track (none without a comparison: the page is unchanged);
    ``entries`` per (method, dataset), for the split each learned method's weights came from."""
    if comparison is None:
        return []
    return [_view(t, swatches, pages, entries or {}) for t in comparison.tracks
            if t.track == dataset]  # fmt: skip
