"""Protocol v1: the fixed rules every method is measured under, and the test conditions.

The rules are ``../docs/protocol.md`` in code. A frozen dataset names the protocol version it was
built for; a change of any rule here is a new protocol version, never an edit of v1.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "MOVES",
    "MOVE_NAMES",
    "PROTOCOL_VERSION",
    "START_CORNERS",
    "STAY",
    "USAR_CONDITIONS",
    "Condition",
    "Rules",
    "corner_starts",
]

PROTOCOL_VERSION = "v1"

# Moves by index: 0 is stay, then the 8 neighbours clockwise from north, as (d_row, d_col).
MOVES: tuple[tuple[int, int], ...] = (
    (0, 0),
    (-1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
    (1, 0),
    (1, -1),
    (0, -1),
    (-1, -1),
)
STAY = 0
MOVE_NAMES = ("stay", "N", "NE", "E", "SE", "S", "SW", "W", "NW")

START_CORNERS = ("top-left", "top-right", "bottom-left", "bottom-right")


@dataclass(frozen=True, slots=True)
class Rules:
    """The parts of the protocol that do not vary between test conditions."""

    n_robots: int = 3
    """Team size."""
    sensor_range: int = 4
    """Chebyshev sensing radius r_s, in cells."""
    comm_range: int = 4
    """Chebyshev communication radius r_c, in cells."""
    radio_down_steps: int = 7
    """Steps a radio stays down after a failed exchange, the failing step included."""
    t_max: int = 300
    """Last step of an episode; an episode still incomplete then is marked incomplete."""
    message_bytes: int = 1024
    """Largest message, as compact UTF-8 JSON."""

    @property
    def pairs(self) -> tuple[tuple[int, int], ...]:
        """Unordered robot pairs (i < j) in the fixed order that pair-indexed schedules use."""
        n = self.n_robots
        return tuple((i, j) for i in range(n) for j in range(i + 1, n))


@dataclass(frozen=True, slots=True)
class Condition:
    """One test condition: the failure probabilities of an episode."""

    name: str
    p_comm: float
    """Probability that an exchange attempt fails."""
    p_scan: float = 0.1
    """Probability that a cell that would be observed is not recorded in that step."""
    p_act: float = 0.1
    """Probability that an intended move is replaced by a random free neighbour."""


# The thesis' 100 / 80 / 50 / 0 % communication success, with its scan and action failures.
USAR_CONDITIONS: tuple[Condition, ...] = (
    Condition("comm-100", p_comm=0.0),
    Condition("comm-80", p_comm=0.2),
    Condition("comm-50", p_comm=0.5),
    Condition("comm-0", p_comm=1.0),
)


def corner_starts(height: int, width: int, corner: str) -> tuple[tuple[int, int], ...]:
    """The team's three start cells in a corner, as the protocol lists them."""
    h, w = height - 1, width - 1
    starts = {
        "top-left": ((0, 0), (1, 0), (0, 1)),
        "top-right": ((0, w), (1, w), (0, w - 1)),
        "bottom-left": ((h, 0), (h - 1, 0), (h, 1)),
        "bottom-right": ((h, w), (h - 1, w), (h, w - 1)),
    }
    if corner not in starts:
        raise ValueError(f"unknown start corner {corner!r}; expected one of {START_CORNERS}")
    return starts[corner]
