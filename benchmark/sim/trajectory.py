"""The recorded trajectory of an episode: what happened at each step, from which metrics follow.

Row t of every array is step t, from step 0 (placement, first scan and exchange) to the last step
played. Pair bitmasks use bit p for pair p in :attr:`benchmark.api.protocol.Rules.pairs` order.
"""

from __future__ import annotations

import base64
import hashlib
import zlib
from dataclasses import dataclass, fields

import numpy as np

# The arrays of a trajectory in their fixed order, with their dtypes and per-step shapes
# (n stands for the number of robots): the compact form is their raw bytes in this order.
_LAYOUT: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("positions", "<i2", ("n", "2")),
    ("known", "<i4", ()),
    ("in_range", "<u4", ()),
    ("exchanged", "<u4", ()),
    ("attempt_failed", "<u4", ()),
    ("collisions", "|b1", ("n",)),
    ("act_failed", "|b1", ("n",)),
    ("goal_unreachable", "|b1", ("n",)),
    ("messages", "<i4", ()),
)


class TrajectoryFormatError(ValueError):
    """A compact trajectory that does not decode."""


@dataclass(frozen=True, slots=True, eq=False)
class Trajectory:
    positions: np.ndarray
    """int16[S, N, 2]: each robot's (row, col) after step t's moves."""
    known: np.ndarray
    """int32[S]: explorable cells known to the team (the union of all local maps) after step t."""
    n_explorable: int
    """|X|, the number of explorable cells of the map."""
    in_range: np.ndarray
    """uint32[S]: bitmask of the pairs in communication range at step t."""
    exchanged: np.ndarray
    """uint32[S]: bitmask of the pairs whose exchange succeeded at step t."""
    attempt_failed: np.ndarray
    """uint32[S]: bitmask of the pairs whose exchange attempt drew a failure at step t."""
    collisions: np.ndarray
    """bool[S, N]: the robot's move at step t ran into an obstacle or off the map."""
    act_failed: np.ndarray
    """bool[S, N]: the robot's intended move at step t was replaced by a random free neighbour."""
    goal_unreachable: np.ndarray
    """bool[S, N]: the robot asked for a goal at step t that its own map gives no path to."""
    messages: np.ndarray
    """int32[S]: messages delivered at step t (one per receiving robot and sender)."""

    @property
    def steps(self) -> int:
        """The last step played."""
        return len(self.known) - 1

    @property
    def n_robots(self) -> int:
        return int(self.positions.shape[1])

    def digest(self) -> str:
        """sha256 of every array, so two runs can be compared byte for byte."""
        h = hashlib.sha256()
        for f in fields(self):
            value = getattr(self, f.name)
            a = np.ascontiguousarray(value)
            h.update(f"{f.name}:{a.dtype.str}:{a.shape};".encode())
            h.update(a.tobytes())
        return h.hexdigest()

    def to_compact(self) -> dict[str, int | str]:
        """A JSON-ready form: sizes, and every array's bytes in a fixed order, zlib + base64."""
        raw = b"".join(
            np.ascontiguousarray(getattr(self, name), dtype=dtype).tobytes()
            for name, dtype, _ in _LAYOUT
        )
        return {
            "steps": self.steps,
            "n_robots": self.n_robots,
            "n_explorable": self.n_explorable,
            # Level 1: a tenth larger than level 6, at half the time, which the runner pays per
            # episode; any level decodes.
            "data": base64.b64encode(zlib.compress(raw, 1)).decode("ascii"),
        }

    @staticmethod
    def from_compact(compact: dict[str, int | str]) -> Trajectory:
        """Inverse of :meth:`to_compact`; raises :class:`TrajectoryFormatError` on bad input."""
        try:
            s, n = int(compact["steps"]) + 1, int(compact["n_robots"])
            raw = zlib.decompress(base64.b64decode(str(compact["data"]), validate=True))
            arrays: dict[str, np.ndarray] = {}
            offset = 0
            for name, dtype, per_step in _LAYOUT:
                shape = (s, *(n if d == "n" else int(d) for d in per_step))
                size = int(np.prod(shape)) * np.dtype(dtype).itemsize
                if offset + size > len(raw):
                    raise TrajectoryFormatError(f"data ends inside {name!r}")
                chunk = np.frombuffer(raw, dtype=dtype, count=int(np.prod(shape)), offset=offset)
                arrays[name] = chunk.reshape(shape).astype(np.dtype(dtype).newbyteorder("="))
                offset += size
            if offset != len(raw):
                raise TrajectoryFormatError(f"{len(raw) - offset} bytes left over after the arrays")
            return Trajectory(n_explorable=int(compact["n_explorable"]), **arrays)
        except (KeyError, TypeError, ValueError, zlib.error) as exc:
            if isinstance(exc, TrajectoryFormatError):
                raise
            raise TrajectoryFormatError(f"compact trajectory does not decode: {exc}") from None
