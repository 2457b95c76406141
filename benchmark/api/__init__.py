"""The public interface: everything a submission may import, at stable paths.

``protocol`` (the rules and conditions), ``policy`` (``RobotContext``, ``Observation``,
``Action``, the ``Policy`` a submission's factory returns), ``planning`` (frontiers, path
distances, information gain on a robot's own map), ``geometry`` (the protocol's lines of sight and
sensor offsets) and ``search`` (the compiled searches under ``planning``). Nothing here touches a
world or its ground truth, and this package imports nothing else of ``benchmark``: the simulator
and all tooling are built on top of it. The common names are re-exported here, so
``from benchmark.api import Action, Observation, nearest_frontier`` works.

``benchmark.policy``, ``benchmark.planning``, ``benchmark.protocol`` and ``benchmark.geometry``
are deprecated aliases of these modules, kept for submissions written against the
0.1 layout until the 1.0 release.
"""

from benchmark.api.geometry import bresenham, interior_table, line_cells, offsets
from benchmark.api.planning import (
    frontier_cells,
    frontier_mask,
    information_gain,
    is_frontier,
    nearest_frontier,
    path_distances,
    target_spent,
)
from benchmark.api.policy import (
    Action,
    Cell,
    Observation,
    Policy,
    PolicyError,
    PolicyFactory,
    RobotContext,
)
from benchmark.api.protocol import (
    MOVE_NAMES,
    MOVES,
    PROTOCOL_VERSION,
    START_CORNERS,
    STAY,
    Condition,
    Rules,
)

__all__ = [
    "MOVES",
    "MOVE_NAMES",
    "PROTOCOL_VERSION",
    "START_CORNERS",
    "STAY",
    "Action",
    "Cell",
    "Condition",
    "Observation",
    "Policy",
    "PolicyError",
    "PolicyFactory",
    "RobotContext",
    "Rules",
    "bresenham",
    "frontier_cells",
    "frontier_mask",
    "information_gain",
    "interior_table",
    "is_frontier",
    "line_cells",
    "nearest_frontier",
    "offsets",
    "path_distances",
    "target_spent",
]
