"""The public interface: everything a submission may import, at stable paths.

``protocol`` (the rules and conditions), ``policy`` (``RobotContext``, ``Observation``,
``Action``, the ``Policy`` a submission's factory returns), ``planning`` (frontiers, path
distances, information gain on a robot's own map), ``geometry`` (the protocol's lines of sight and
sensor offsets), ``search`` (the compiled searches under ``planning``), ``sectors`` (DME-DRL's
eight direction sectors and the nearest frontier in each) and ``text`` (``printable``: a text's
control characters escaped, for error messages and terminals). Nothing here touches a
world or its ground truth, and this package imports nothing else of ``benchmark``: the simulator
and all tooling are built on top of it. The common names are re-exported here, so
``from benchmark.api import Action, Observation, nearest_frontier`` works.

The re-exports load on first use (PEP 562): ``import benchmark.api.protocol`` costs a few
dataclasses, not numba, so a command that only reads the rules (``mre-bench --help``) starts fast;
``planning`` and ``search`` import numba when a name of theirs is first asked for.

``benchmark.policy``, ``benchmark.planning``, ``benchmark.protocol`` and ``benchmark.geometry``
are deprecated aliases of these modules, kept for submissions written against the
0.1 layout until the 1.0 release.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the type checker sees plain imports; at run time __getattr__ loads them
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

# The module of this package that each re-exported name comes from.
_SOURCES = {
    "geometry": ("bresenham", "interior_table", "line_cells", "offsets"),
    "planning": (
        "frontier_cells",
        "frontier_mask",
        "information_gain",
        "is_frontier",
        "nearest_frontier",
        "path_distances",
        "target_spent",
    ),
    "policy": (
        "Action",
        "Cell",
        "Observation",
        "Policy",
        "PolicyError",
        "PolicyFactory",
        "RobotContext",
    ),
    "protocol": (
        "MOVE_NAMES",
        "MOVES",
        "PROTOCOL_VERSION",
        "START_CORNERS",
        "STAY",
        "Condition",
        "Rules",
    ),
}
_MODULE_OF = {name: module for module, names in _SOURCES.items() for name in names}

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


def __getattr__(name: str) -> Any:
    """Load a re-exported name from its module on first use, then keep it here."""
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_MODULE_OF})
