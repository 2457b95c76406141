"""The utility baseline's compiled assignment against the paper's loop written out plainly.

The reference below is the greedy assignment in numpy and plain Python (one path search per
robot, the line of sight from ``line_cells``); the policy's ``assign`` runs the compiled kernel.
They must agree on the maps and teams robots hold in real episodes.
"""

from __future__ import annotations

import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from recorded import observations

from benchmark.api.geometry import line_cells
from benchmark.api.planning import frontier_cells, information_gain, path_distances
from benchmark.api.policy import Cell
from benchmark.dataset import load_dataset
from benchmark.harness.submission import load_submission

UTILITY = Path(__file__).resolve().parents[1] / "baselines" / "utility"


@pytest.fixture(scope="module")
def policy_module() -> ModuleType:
    return sys.modules[load_submission(UTILITY).factory.__module__]


def visible(local: np.ndarray, source: Cell, cell: Cell, radius: int) -> bool:
    if max(abs(cell[0] - source[0]), abs(cell[1] - source[1])) > radius:
        return False
    return all(local[c] != 1 for c in line_cells(source, cell)[1:-1])


def reference_assign(local: np.ndarray, robots, radius: int, beta: float, p_seen: float):
    """The greedy assignment, every step spelt out."""
    targets = frontier_cells(local)
    if not targets:
        return {}
    order = sorted(robots)
    cost = [[path_distances(local, pos)[t] for t in targets] for _, pos in order]
    utility = list(1.0 + information_gain(local, targets, radius) / local.size)
    plan: dict[int, Cell] = {}
    while len(plan) < len(order):
        best, pick = -np.inf, None
        for i, (rid, _) in enumerate(order):
            for t in range(len(targets)):
                if rid not in plan and np.isfinite(cost[i][t]):
                    score = utility[t] - beta * cost[i][t]
                    if score > best:
                        best, pick = score, (rid, t)
        if pick is None:
            break
        plan[pick[0]] = targets[pick[1]]
        for t, cell in enumerate(targets):
            if visible(local, targets[pick[1]], cell, radius):
                utility[t] *= 1.0 - p_seen
    return plan


def real_cases(policy_module: ModuleType, dataset: str, index: int, every: int):
    """Every ``every``-th (observation, team) of one utility episode of the test split."""
    ds = load_dataset(dataset)
    spec = ds.episode(ds.episode_keys("test")[index])
    seen = observations(policy_module.make_policy, spec)[::every]
    return [(obs, policy_module.known_team(obs)) for obs in seen]


def test_compiled_assignment_is_the_plain_greedy_loop_on_real_maps(policy_module) -> None:
    cases = real_cases(policy_module, "usar-v1", 5, 5)  # comm-100: teammates known
    cases += real_cases(policy_module, "floorplan-v1", 250, 17)
    teams = 0
    for obs, team in cases:
        want = reference_assign(obs.local_map, team, 4, policy_module.BETA, policy_module.P_SEEN)
        assert policy_module.assign(obs.local_map, team, 4) == want, obs.step
        for rid, _ in team:
            got = policy_module.assign(obs.local_map, team, 4, until=rid)
            assert got.get(rid) == want.get(rid), (obs.step, rid)
        # Another weighting, where the discount decides more of the plan.
        want = reference_assign(obs.local_map, team, 4, 0.01, 0.5)
        assert policy_module.assign(obs.local_map, team, 4, 0.01, 0.5) == want, obs.step
        teams += len(team) > 1
    assert teams > 10  # assignments of several robots were compared
