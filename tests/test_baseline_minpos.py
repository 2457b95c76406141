"""MinPos: a robot goes to the frontier where fewest teammates are closer than itself."""

from __future__ import annotations

import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from helpers import QUIET, HandSpec, grid, quiet_schedule, scan_index
from recorded import observations

from benchmark.api.planning import frontier_mask, path_distances
from benchmark.api.policy import Action, Cell, Observation, PolicyFactory, RobotContext
from benchmark.api.protocol import Rules
from benchmark.dataset import load_dataset
from benchmark.harness.submission import load_submission
from benchmark.sim.episode import run_episode
from benchmark.sim.metrics import episode_metrics

BASELINES = Path(__file__).resolve().parents[1] / "baselines"
U, F = -1, 0


@pytest.fixture(scope="module")
def usar():
    return load_dataset("usar-v1")


def factory(name: str) -> PolicyFactory:
    return load_submission(BASELINES / name).factory


def minpos_module() -> ModuleType:
    """The module of the loaded submission, for its helpers."""
    return sys.modules[factory("minpos").__module__]


class Recorder:
    """Wraps a policy factory and keeps every goal each robot asked for, by robot."""

    def __init__(self, inner: PolicyFactory) -> None:
        self.inner = inner
        self.goals: dict[int, list[Cell | None]] = {}

    def __call__(self, ctx: RobotContext):
        policy = self.inner(ctx)
        goals = self.goals.setdefault(ctx.robot, [])

        class Recording:
            def act(self, obs: Observation) -> Action:
                action = policy.act(obs)
                goals.append(action.goal)
                return action

        return Recording()


def corridor_episode(name: str) -> tuple[Recorder, int]:
    """Two robots side by side in a 1 x 16 corridor, A (robot 0) at column 6, B at column 7.

    A's step-0 scan misses columns 2 and 3, B's misses column 3, so after their exchange both
    know columns 4 .. 11: frontier L = (0, 4) is 2 from A and 3 from B, frontier R = (0, 11) is 5
    from A and 4 from B. Both are nearer to L; only A is the closer robot to L.
    """
    rules = Rules(n_robots=2)
    schedule = quiet_schedule(rules)
    schedule.scan_fail[0, 0, scan_index(0, -4)] = True
    schedule.scan_fail[0, 0, scan_index(0, -3)] = True
    schedule.scan_fail[0, 1, scan_index(0, -4)] = True
    spec = HandSpec(
        grid=grid("." * 16),
        starts=((0, 6), (0, 7)),
        rules=rules,
        condition=QUIET,
        schedule_seed=np.random.SeedSequence(0),
        policy_seeds=(np.random.SeedSequence(0), np.random.SeedSequence(1)),
        fixed=schedule,
    )
    recorder = Recorder(factory(name))
    result = run_episode(recorder, spec)
    assert result.error is None, result.error
    metrics = episode_metrics(result.trajectory, rules)
    assert metrics.completed
    return recorder, metrics.steps


def test_minpos_splits_two_robots_that_nearest_frontier_sends_to_the_same_frontier() -> None:
    nf, nf_steps = corridor_episode("nearest_frontier")
    assert nf.goals[0][0] == nf.goals[1][0] == (0, 4)  # both to the nearer frontier L

    mp, mp_steps = corridor_episode("minpos")
    assert mp.goals[0][0] == (0, 4)  # A is the closer robot to L: rank 0 there
    assert mp.goals[1][0] == (0, 11)  # B has rank 1 at L but rank 0 at R, though R is farther
    assert mp_steps < nf_steps  # the split explores both ends at once


def test_ranks_count_closer_teammates_and_equal_distances_go_to_the_smaller_id() -> None:
    minpos_ranks = minpos_module().minpos_ranks
    # A corridor (row 1) under an unknown row: each of its free cells is a frontier.
    local = np.array([[U] * 6, [F, F, F, F, F, U]], dtype=np.int8)
    # Robots 0 and 1 share column 2, robot 2 is at column 4.
    rows, cols, rank0, own0 = minpos_ranks(local, 0, (1, 2), [(1, (1, 2)), (2, (1, 4))])
    _, _, rank1, _ = minpos_ranks(local, 1, (1, 2), [(0, (1, 2)), (2, (1, 4))])
    assert rows.tolist() == [1] * 5 and cols.tolist() == [0, 1, 2, 3, 4]
    assert own0.tolist() == [2, 1, 0, 1, 2]
    # Robot 2 is closer at column 4 only: at column 3 it ties, and it has the larger id.
    assert rank0.tolist() == [0, 0, 0, 0, 1]
    # Robot 0 ties robot 1 everywhere and has the smaller id: it counts at every column.
    assert rank1.tolist() == [1, 1, 1, 1, 2]


def test_ranks_are_the_plain_count_over_path_distances_on_real_maps(usar) -> None:
    module = minpos_module()
    comm100 = [c.name for c in usar.conditions].index("comm-100")
    key = [k for k in usar.episode_keys("test") if k.condition == comm100][7]
    seen = observations(factory("minpos"), usar.episode(key))
    for obs in seen[::3]:
        positions = enumerate(obs.teammate_positions)
        mates = [(m, cell) for m, cell in positions if m != obs.robot and cell is not None]
        rows, cols, rank, own = module.minpos_ranks(obs.local_map, obs.robot, obs.position, mates)
        fr, fc = np.nonzero(frontier_mask(obs.local_map))
        assert rows.tolist() == fr.tolist() and cols.tolist() == fc.tolist()
        want_own = path_distances(obs.local_map, obs.position)
        want = np.zeros(obs.local_map.shape, dtype=np.int64)
        for mate, cell in mates:
            d = path_distances(obs.local_map, cell)
            want += (d < want_own) | ((d == want_own) & (mate < obs.robot))
        assert np.array_equal(own, want_own[fr, fc]) and np.array_equal(rank, want[fr, fc])
    assert len(seen) > 100


def test_a_teammate_never_met_is_ignored_and_minpos_goes_to_its_nearest_frontier() -> None:
    MinPos = minpos_module().MinPos
    local = np.full((1, 12), U, dtype=np.int8)
    local[0, 3:9] = F  # frontiers (0, 3) and (0, 8)
    ctx = RobotContext(1, 2, (1, 12), 4, 4, 300, np.random.default_rng(0))

    def obs(mate: Cell | None, seen: int) -> Observation:
        return Observation(1, 10, (0, 7), local, (mate, (0, 7)), (seen, 9), {}, (), False)

    policy = MinPos(ctx)
    assert policy.act(obs(None, -1)).goal == (0, 8)
    assert policy.act(obs((0, 8), 9)).goal == (0, 3)  # robot 0 sits on (0, 8): rank 1 there


def test_minpos_completes_test_episodes_without_communication(usar) -> None:
    comm0 = [c.name for c in usar.conditions].index("comm-0")
    keys = [k for k in usar.episode_keys("test") if k.condition == comm0][::30]
    policy = factory("minpos")
    for key in keys:
        metrics = episode_metrics(run_episode(policy, usar.episode(key)).trajectory, usar.rules)
        assert metrics.completed, key
        assert metrics.exchanges == 0


def test_minpos_completes_a_sample_of_comm_100_test_episodes(usar) -> None:
    comm100 = [c.name for c in usar.conditions].index("comm-100")
    keys = [k for k in usar.episode_keys("test") if k.condition == comm100]
    assert len(keys) == 120
    policy = factory("minpos")
    for key in keys[::6]:
        metrics = episode_metrics(run_episode(policy, usar.episode(key)).trajectory, usar.rules)
        assert metrics.completed, key
