"""The market baseline's compiled choice of goal and announced bids against plain Python.

The reference below filters and walks the ranked bids one by one, as the method is described;
``Market.choose`` (its compiled kernel) must pick the same goals on real maps' bids, with claims
drawn at random (bids tied with ours included, so the lower-id rule is exercised).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from recorded import observations

from benchmark.api.planning import frontier_distances, information_gain
from benchmark.api.policy import Observation, RobotContext
from benchmark.dataset import load_dataset
from benchmark.harness.submission import load_submission

MARKET = Path(__file__).resolve().parents[1] / "baselines" / "market"
policy = sys.modules[load_submission(MARKET).factory.__module__]
RADIUS, N_BIDS = policy.MarketConfig().same_goal_radius, policy.MarketConfig().n_bids


def near(a, b) -> bool:
    return max(abs(a[0] - b[0]), abs(a[1] - b[1])) <= RADIUS


def reference_choose(ranked, won, stale, me):
    """ranked: [(cell, bid)] best first; won: [cell]; stale: [(teammate, cell, bid)]."""

    def free(cell, bid) -> bool:
        if any(near(cell, c) for c in won):
            return False
        return not any(near(cell, c) and (b > bid or (b == bid and j < me)) for j, c, b in stale)

    left = [b for b in ranked if free(*b)] or ranked
    announced = [left[0]]
    for b in left:
        if len(announced) == N_BIDS:
            break
        if not any(near(b[0], a[0]) for a in announced):
            announced.append(b)
    return announced


def real_maps(dataset: str, index: int, every: int) -> list[Observation]:
    ds = load_dataset(dataset)
    spec = ds.episode(ds.episode_keys("test")[index])
    return observations(policy.make_policy, spec)[::every]


def test_compiled_choice_is_the_plain_filter_and_walk_on_real_bids() -> None:
    rng = np.random.default_rng(2002)
    cases = real_maps("usar-v1", 5, 4) + real_maps("floorplan-v1", 250, 15)
    compared = 0
    for obs in cases:
        rows, cols, dist = frontier_distances(obs.local_map, [obs.position])
        keep = np.isfinite(dist[0])
        rows, cols = rows[keep], cols[keep]
        if rows.size == 0:
            continue
        cells = list(zip(rows.tolist(), cols.tolist(), strict=True))
        bids = np.round(0.05 * information_gain(obs.local_map, cells) - dist[0, keep], 2)
        ranked = np.lexsort((cols, rows, -bids))
        want_ranked = sorted(zip(cells, bids.tolist(), strict=True), key=lambda b: (-b[1], b[0]))
        assert [(cells[i], float(bids[i])) for i in ranked] == want_ranked
        for _ in range(4):
            n_won, n_stale = (int(n) for n in rng.integers(0, 3, size=2))
            picks = rng.integers(0, rows.size, size=n_won + n_stale).tolist()
            won = [cells[i] for i in picks[:n_won]]
            stale = [
                (int(rng.integers(0, 3)), cells[i], float(bids[i]) + float(rng.choice([-1, 0, 1])))
                for i in picks[n_won:]
            ]
            me = int(rng.integers(0, 3))
            market = policy.Market(RobotContext(me, 3, obs.local_map.shape, 4, 4, 300, rng))
            got = market.choose(rows, cols, bids, ranked, won, stale)
            want = reference_choose(want_ranked, won, stale, me)
            assert [(cells[i], float(bids[i])) for i in got] == want, obs.step
            compared += len(want) > 1
    assert compared > 50
