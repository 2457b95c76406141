"""The rounds of the held-out sets, as committed in ``leaderboard/heldout.toml``.

Each round names its id, its track, when it started, the sha256 of its manifest (published when
it starts: the records of the round pin it, and a seed of 60 bits or more cannot be recovered
from it), and once the next round has started its revealed seed. A revealed seed is checked by
building the round again (:func:`check_revealed`): the manifest must have the listed digest.

A seed serves one round only (:func:`refuse_reused_seed`): the same seed draws the same maps, and
a revealed round's maps are public. The file never holds a round's seed before it is revealed, so
reuse is found as the rounds themselves prove their seeds: a revealed seed is compared, and an
unrevealed round is built again from the new seed, which is its seed only if the manifest
has the round's listed digest.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, model_validator

from benchmark import PACKAGE_ROOT
from benchmark.dataset.base import StrictModel
from benchmark.dataset.heldout import HeldoutError, heldout_id, regenerate_digest
from benchmark.dataset.store import HELDOUT_ID
from benchmark.validation import read_toml_model

ROUNDS_FILE = PACKAGE_ROOT / "leaderboard" / "heldout.toml"
HEADER = """\
# Held-out rounds (docs/heldout.md). One [[round]] per round of a track, in order. `seed` is
# revealed once the next round of the track has started; `mre-bench heldout verify` rebuilds
# every revealed round and checks its manifest digest. Written by `mre-bench heldout start` and
# `mre-bench heldout reveal`.
"""
_SHA256 = r"^[0-9a-f]{64}$"


class HeldoutRound(StrictModel):
    """One round of one track's held-out set."""

    id: str = Field(pattern=HELDOUT_ID.pattern)
    """Dataset id, ``<track>-heldout-v<round>``."""
    track: str
    """The track (a frozen dataset id) whose test protocol the round repeats on new maps."""
    started: str | None = None
    """Date the round started (ISO 8601)."""
    manifest_sha256: str | None = Field(default=None, pattern=_SHA256)
    """sha256 of the round's manifest; the round's records pin the same digest."""
    seed: str | None = Field(default=None, pattern=r"^[0-9]+$")
    """The revealed seed (decimal, a string: TOML integers stop at 63 bits); unset while the
    round is the current one."""
    revealed: str | None = None
    """Date the seed was revealed (ISO 8601)."""

    @property
    def number(self) -> int:
        return int(self.id.rsplit("-v", 1)[1])

    @model_validator(mode="after")
    def _id_names_track(self) -> HeldoutRound:
        if self.id != heldout_id(self.track, self.number):
            raise ValueError(f"id {self.id!r} is not {heldout_id(self.track, self.number)!r}")
        return self


class HeldoutRounds(StrictModel):
    """Every round of every track, each track's numbered 1, 2, ... in order."""

    round: tuple[HeldoutRound, ...] = ()

    @model_validator(mode="after")
    def _numbered(self) -> HeldoutRounds:
        count: dict[str, int] = {}
        for r in self.round:
            count[r.track] = count.get(r.track, 0) + 1
            if r.number != count[r.track]:
                raise ValueError(f"round {r.id!r} is number {count[r.track]} of {r.track}")
        return self

    def find(self, round_id: str, where: Path | str = ROUNDS_FILE) -> HeldoutRound:
        for r in self.round:
            if r.id == round_id:
                return r
        raise HeldoutError(f"{where}: no round {round_id!r}; rounds: {self.ids() or 'none'}")

    def current(self, track: str, where: Path | str = ROUNDS_FILE) -> HeldoutRound:
        """The last round of ``track``: the one the maintainers' secret seed is for."""
        mine = [r for r in self.round if r.track == track]
        if not mine:
            raise HeldoutError(f"{where}: no round of track {track!r}; start one first")
        return mine[-1]

    def ids(self) -> str:
        return ", ".join(r.id for r in self.round)

    def replaced(self, new: HeldoutRound) -> HeldoutRounds:
        """These rounds with ``new`` in place of the round of its id, or appended."""
        rounds = [new if r.id == new.id else r for r in self.round]
        if new.id not in {r.id for r in self.round}:
            rounds.append(new)
        return HeldoutRounds(round=tuple(rounds))


def read_rounds(path: Path = ROUNDS_FILE) -> HeldoutRounds:
    """Parse ``heldout.toml`` strictly; a missing file is no rounds; errors name the field."""
    try:
        return read_toml_model(path, HeldoutRounds, HeldoutError)
    except FileNotFoundError:
        return HeldoutRounds()


def _value(v: str | None) -> str:
    return '""' if v is None else '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'


def dump_rounds(rounds: HeldoutRounds) -> str:
    """The file's text: the header, then one ``[[round]]`` table per round, unset fields left
    out (the fields are ids, dates, digits and hex: no escaping beyond quotes is needed)."""
    parts = [HEADER]
    for r in rounds.round:
        lines = ["[[round]]"]
        for name in HeldoutRound.model_fields:
            value = getattr(r, name)
            if value is not None:
                lines.append(f"{name} = {_value(value)}")
        parts.append("\n".join(lines) + "\n")
    return "\n".join(parts)


def write_rounds(rounds: HeldoutRounds, path: Path = ROUNDS_FILE) -> None:
    tmp = path.with_suffix(".toml.tmp")
    tmp.write_text(dump_rounds(rounds), encoding="utf-8")
    tmp.replace(path)


def check_revealed(
    r: HeldoutRound, seed: int | None = None, where: Path | str = ROUNDS_FILE
) -> str:
    """Build round ``r`` from ``seed`` (default: its revealed one) and check that its manifest
    has the round's listed digest; returns the digest, raises :class:`HeldoutError` otherwise."""
    if seed is None:
        if r.seed is None:
            raise HeldoutError(f"{where}: round {r.id!r} field 'seed' is not revealed yet")
        seed = int(r.seed)
    digest = regenerate_digest(r.track, r.number, seed)
    if r.manifest_sha256 is None:
        raise HeldoutError(f"{where}: round {r.id!r} field 'manifest_sha256' is not set")
    if digest != r.manifest_sha256:
        raise HeldoutError(
            f"{where}: round {r.id!r}: the seed builds manifest {digest[:12]}..., field "
            f"'manifest_sha256' is {r.manifest_sha256[:12]}...; not this round's seed"
        )
    return digest


def refuse_reused_seed(
    rounds: HeldoutRounds, round_id: str, seed: int, where: Path | str = ROUNDS_FILE
) -> None:
    """Raise :class:`HeldoutError` naming ``where`` and the other round when ``seed`` is already
    the seed of a round other than ``round_id``: a revealed one's (compared) or a started one's
    (its round built again from ``seed`` has its listed manifest digest; a build per such round,
    under a second for a track of usar-v1's size)."""
    for r in rounds.round:
        if r.id == round_id:
            continue
        if r.seed is not None:
            used = int(r.seed) == seed
        elif r.manifest_sha256 is not None:
            used = regenerate_digest(r.track, r.number, seed) == r.manifest_sha256
        else:  # declared, not started: no seed yet
            continue
        if used:
            raise HeldoutError(
                f"{where}: round {round_id!r}: this seed is already round {r.id!r}'s (the same "
                "seed draws the same maps, which may be public); make a new seed (docs/heldout.md)"
            )
