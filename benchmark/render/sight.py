"""The team's known area re-derived from recorded positions, for figures without recorded maps.

A :class:`~benchmark.sim.trajectory.Trajectory` records positions, not maps. Where a figure needs
the area the team knew, it uses the maps the caller passes (``local_maps``, ``known_frames``)
or else re-runs line of sight from the recorded positions (:func:`first_seen_steps`), which
ignores scan failures: it shows every cell a robot had in sight, a superset of what the
team recorded.
"""

from __future__ import annotations

import numpy as np

from benchmark.api.geometry import offsets, sight_table
from benchmark.api.protocol import Rules


def first_seen_steps(
    grid: np.ndarray, positions: np.ndarray, sensor_range: int = Rules().sensor_range
) -> np.ndarray:
    """int64[H, W]: the first step a cell was in a robot's line of sight, or -1 if never.

    Line of sight is re-run from the recorded positions with the protocol's sensing rule, ignoring
    scan failures, so this is the team's known area as it would be without them (a superset).
    """
    h, w = grid.shape
    s, n = positions.shape[:2]
    cells = positions[..., 0].astype(np.int64) * w + positions[..., 1].astype(np.int64)
    # A robot standing on a cell sees the same from it every time: only the first visit counts.
    uniq, first = np.unique(cells.ravel(), return_index=True)
    when = first // n
    offs = offsets(sensor_range)
    visible = sight_table(grid, sensor_range)[uniq]
    rows = (uniq // w)[:, None] + offs[:, 0]
    cols = (uniq % w)[:, None] + offs[:, 1]
    target = (rows * w + cols)[visible]
    at = np.broadcast_to(when[:, None], visible.shape)[visible]
    seen = np.full(h * w, s, dtype=np.int64)
    np.minimum.at(seen, target, at)
    seen[seen == s] = -1
    return seen.reshape(h, w)
