"""The market baseline (Zlot et al. 2002): bids, the auction round, claims, and real episodes."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pytest
from helpers import QUIET, HandSpec, grid, quiet_schedule

from benchmark.api.planning import frontier_cells, information_gain, path_distances
from benchmark.api.policy import Action, Observation, PolicyFactory, RobotContext
from benchmark.api.protocol import Rules
from benchmark.dataset import load_dataset
from benchmark.harness.submission import load_submission
from benchmark.sim.episode import run_episode
from benchmark.sim.metrics import episode_metrics

ROOT = Path(__file__).resolve().parents[1]
# The policy module as the benchmark imports it (a submission folder is not an installed package).
policy = sys.modules[load_submission(ROOT / "baselines" / "market").factory.__module__]
Market, MarketConfig, clear, same_goal = (
    policy.Market,
    policy.MarketConfig,
    policy.clear,
    policy.same_goal,
)
RADIUS = MarketConfig().same_goal_radius


@pytest.fixture(scope="module")
def usar():
    return load_dataset("usar-v1")


def factory(name: str) -> PolicyFactory:
    return load_submission(ROOT / "baselines" / name).factory


class Recorder:
    """A factory wrapper that keeps every (step, robot, observation, action) of an episode."""

    def __init__(self, inner: PolicyFactory) -> None:
        self.inner = inner
        self.log: list[tuple[int, int, Observation, Action]] = []

    def __call__(self, ctx: RobotContext) -> Any:
        policy, log = self.inner(ctx), self.log

        class Recorded:
            def act(self, obs: Observation) -> Action:
                action = policy.act(obs)
                log.append((obs.step, ctx.robot, obs, action))
                return action

        return Recorded()

    def at(self, step: int, robot: int) -> tuple[Observation, Action]:
        return next((o, a) for s, r, o, a in self.log if s == step and r == robot)


def hand_episode(policy: PolicyFactory, the_grid: np.ndarray, starts, t_max: int) -> Recorder:
    rules = Rules(n_robots=len(starts), t_max=t_max)
    spec = HandSpec(
        grid=the_grid,
        starts=tuple(starts),
        rules=rules,
        condition=QUIET,
        schedule_seed=np.random.SeedSequence(0),
        policy_seeds=tuple(np.random.SeedSequence(i) for i in range(len(starts))),
        fixed=quiet_schedule(rules),
    )
    recorder = Recorder(policy)
    assert run_episode(recorder, spec).error is None
    return recorder


def bids(action: Action) -> list[tuple[tuple[int, int], float]]:
    return [((r, c), b) for r, c, b in action.message["bids"]]


# ------------------------------------------------------------- the defining behaviour, by hand


# A walled 6x6 room with two doors, A below at (6, 1) and B on the right at (1, 6), and an open
# yard outside. Two robots stand in the room, in contact, both nearer to door A; no failure.
ROOM = grid(
    "......#.....",
    "............",
    "......#.....",
    "......#.....",
    "......#.....",
    "......#.....",
    "#.#####.....",
    *["." * 12] * 5,
)
STARTS = [(3, 2), (3, 1)]
DOOR_A, DOOR_B = (6, 1), (1, 6)


def test_the_lower_bidder_takes_the_other_goal_where_nearest_frontier_sends_both_together():
    market = hand_episode(factory("market"), ROOM, STARTS, t_max=4)

    # Step 1, no news yet: after the step-0 exchange both know the whole room; both bid for the
    # same best goal, door A; robot 1 is nearer, so it bids more. Robot 0's next bid is door B.
    (o0, a0), (o1, a1) = market.at(1, 0), market.at(1, 1)
    assert not o0.messages and not o1.messages
    assert a0.goal == a1.goal == DOOR_A
    assert bids(a0)[0][0] == bids(a1)[0][0] == DOOR_A
    assert bids(a1)[0][1] > bids(a0)[0][1]
    assert bids(a0)[1][0] == DOOR_B and not same_goal(DOOR_A, DOOR_B, RADIUS)

    # The message flow: step 1's messages arrive, as sent, with step 2's observations.
    (o0, a0), (o1, a1) = market.at(2, 0), market.at(2, 1)
    assert o0.exchanged_with == (1,) and o1.exchanged_with == (0,)
    assert o0.messages == {1: market.at(1, 1)[1].message}
    assert o1.messages == {0: market.at(1, 0)[1].message}
    # The auction: robot 1's better bid wins door A; robot 0 lost and re-targets to door B.
    assert a1.goal == DOOR_A and a0.goal == DOOR_B
    assert bids(a0) == [(DOOR_B, bids(a0)[0][1])]  # door A is no longer among its bids
    for step in (3, 4):  # and the split holds
        assert market.at(step, 0)[1].goal == DOOR_B
        assert same_goal(market.at(step, 1)[1].goal, DOOR_A, RADIUS)

    # Nearest Frontier on the same episode: both robots go through door A, side by side.
    nf = hand_episode(factory("nearest_frontier"), ROOM, STARTS, t_max=4)
    for step in (1, 2, 3, 4):
        (o0, a0), (o1, a1) = nf.at(step, 0), nf.at(step, 1)
        assert a0.goal == a1.goal and same_goal(a0.goal, DOOR_A, RADIUS)
        assert step == 1 or o0.position == o1.position


def test_an_auction_round_gives_each_goal_to_its_best_bid_ties_to_the_lower_id():
    a, near_a, b, c = (5, 5), (6, 7), (15, 15), (0, 19)
    lists = {0: [(a, 10.0), (b, 3.0)], 1: [(near_a, 12.0), (c, 1.0)], 2: [(a, 12.0), (b, 4.0)]}
    # Robot 1 and robot 2 bid 12 for the same goal (near_a is within the radius of a): robot 1,
    # the lower id, wins; robot 2 takes its next bid b; robot 0 has nothing left.
    assert clear(lists, 4) == {1: (near_a, 12.0), 2: (b, 4.0)}
    # With a radius too small to merge a and near_a, the best bids win each; robot 0 gets b.
    assert clear(lists, 1) == {0: (b, 3.0), 1: (near_a, 12.0), 2: (a, 12.0)}


# ----------------------------------------------------------------- bids and claims, one robot

# A 9x13 map known in columns 4..10: a frontier edge at each side; from (4, 6) the left one is
# nearer and has more unknown cells behind it (4 columns against 2), so it is the best goal.
KNOWN = np.full((9, 13), -1, dtype=np.int8)
KNOWN[:, 4:11] = 0
POSITION = (4, 6)


def observe(step: int, local: np.ndarray, messages: dict[int, Any] | None = None) -> Observation:
    local = local.copy()
    local.flags.writeable = False
    return Observation(
        robot=0,
        step=step,
        position=POSITION,
        local_map=local,
        teammate_positions=(POSITION, None, None),
        teammate_seen_at=(step, -1, -1),
        messages=MappingProxyType(messages or {}),
        exchanged_with=tuple(sorted(messages or {})),
        goal_unreachable=False,
    )


def robot0() -> Market:
    ctx = RobotContext(0, 3, KNOWN.shape, 4, 4, 300, np.random.default_rng(0))
    return Market(ctx)


def test_without_news_a_robot_heads_for_its_most_profitable_goal():
    action = robot0().act(observe(1, KNOWN))
    cells = frontier_cells(KNOWN)
    dist = path_distances(KNOWN, POSITION)
    profit = MarketConfig().revenue_weight * information_gain(KNOWN, cells) - [
        dist[c] for c in cells
    ]
    best = max(zip(profit.tolist(), cells, strict=True), key=lambda p: (p[0], -p[1][0], -p[1][1]))
    assert action.goal == best[1] and action.goal[1] == 4  # the nearer, left edge
    message = action.message
    assert bids(action)[0] == (best[1], round(best[0], 2))
    assert len(json.dumps(message, separators=(",", ":"))) < 200


def test_a_teammate_claim_holds_until_it_expires_or_its_goal_is_explored():
    ttl = MarketConfig().claim_ttl
    claim = {"bids": [[4, 4, 99.0]]}  # robot 1 claims the left edge with a better bid
    robot = robot0()
    assert robot.act(observe(1, KNOWN, {1: claim})).goal[1] == 10  # lost: takes the right edge
    for step in range(2, 2 + ttl):  # no news since step 1: the claim holds for ttl steps
        assert robot.act(observe(step, KNOWN)).goal[1] == 10, step
    assert robot.act(observe(2 + ttl, KNOWN)).goal[1] == 4  # forgotten: back to the left

    # Explored: once the claimed cell is no longer a frontier on our map, the claim is gone.
    robot = robot0()
    assert robot.act(observe(1, KNOWN, {1: claim})).goal[1] == 10
    explored = KNOWN.copy()
    explored[3:6, 3] = 0  # (4, 4) now has no unknown neighbour; (4, 3) is the new frontier
    assert robot.act(observe(2, KNOWN)).goal[1] == 10
    assert robot.act(observe(3, explored)).goal[1] <= 4


def test_a_worse_teammate_bid_does_not_take_a_goal_away():
    robot = robot0()
    robot.act(observe(1, KNOWN))  # announces the left edge with its bid
    low = {"bids": [[4, 4, -50.0]]}
    assert robot.act(observe(2, KNOWN, {1: low})).goal[1] == 4


# ---------------------------------------------------------------------------- real episodes


def test_it_still_completes_test_episodes_with_communication_cut(usar):
    comm0 = [c.name for c in usar.conditions].index("comm-0")
    keys = [k for k in usar.episode_keys("test") if k.condition == comm0][::30]
    assert len(keys) == 4 and usar.conditions[comm0].p_comm == 1.0
    for key in keys:
        trajectory = run_episode(factory("market"), usar.episode(key)).trajectory
        metrics = episode_metrics(trajectory, usar.rules)
        assert metrics.completed, key
        assert metrics.messages == 0 and metrics.exchanges == 0


def test_it_completes_a_sample_of_test_episodes_with_full_communication(usar):
    comm100 = [c.name for c in usar.conditions].index("comm-100")
    keys = [k for k in usar.episode_keys("test") if k.condition == comm100][::6]
    assert len(keys) == 20
    for key in keys:
        metrics = episode_metrics(
            run_episode(factory("market"), usar.episode(key)).trajectory, usar.rules
        )
        assert metrics.completed, key
        assert metrics.messages > 0


def test_no_message_of_a_real_episode_exceeds_1_kib(usar):
    key = usar.episode_keys("test")[0]  # map 0, comm-100
    recorder = Recorder(factory("market"))
    assert run_episode(recorder, usar.episode(key)).error is None
    sizes = [
        len(json.dumps(a.message, separators=(",", ":"), sort_keys=True).encode())
        for _, _, _, a in recorder.log
        if a.message is not None
    ]
    assert len(sizes) >= len(recorder.log) - 3  # every action with a frontier left has bids
    assert max(sizes) <= usar.rules.message_bytes
