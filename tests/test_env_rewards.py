"""The environment's named rewards: each is its formula, on one episode's arrays and on a batch
of them alike, the thesis' is the old reward exactly, the team's is shared, and the default's
return is the benchmark's score: it rises when the same team finishes sooner (``docs/env.md``,
Rewards)."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from typer.testing import CliRunner

from benchmark import PACKAGE_ROOT
from benchmark.cli.app import app
from benchmark.dataset import load_dataset
from benchmark.envs.exploration import ExplorationEnv
from benchmark.envs.rewards import (
    DEFAULT_REWARD,
    REWARDS,
    Explore,
    Score,
    StepChange,
    Thesis,
    make_reward,
)
from benchmark.envs.tally import DISTANCES, tally, tally_batch
from benchmark.harness.submission import load_submission
from benchmark.perf.reward_table import IDLING, POLICIES, reward_table
from benchmark.sim.episode import robot_contexts
from benchmark.sim.maps import explorable_mask

DS = load_dataset("usar-v1")
SQRT2 = math.sqrt(2.0)
# Robot 0 moved east and learned 7 cells (5 explorable), robot 1 went diagonally and learned 2
# (both explorable), robot 2 stood still and learned nothing; the team's union gained 6 of the
# map's 400 explorable cells.
CHANGE = StepChange(
    known_before=[10, 20, 30], known=[17, 22, 30],
    explorable_before=[8, 15, 25], explorable=[13, 17, 25],
    team_before=40, team=46, moved=[1.0, SQRT2, 0.0], cells=400,
)  # fmt: skip


def test_each_reward_is_its_formula_on_a_hand_made_step() -> None:
    assert Score()(CHANGE) == pytest.approx([100 * 6 / 400 - 1] * 3)
    assert Thesis()(CHANGE) == pytest.approx([0.02 * 7 - 1.0, 0.02 * 2 - SQRT2, 0.0])
    assert Thesis(w_new=0.5, w_dist=2.0)(CHANGE) == pytest.approx([1.5, 1.0 - 2 * SQRT2, 0.0])
    assert REWARDS["explore"](CHANGE) == pytest.approx([5 - 0.1 - 0.1, 2 - 0.1 * SQRT2 - 0.1, -0.1])
    share = (6 - 0.1 * (1 + SQRT2) - 3 * 0.1) / 3
    assert REWARDS["explore-team"](CHANGE) == pytest.approx([share] * 3)
    assert Explore(w_dist=1.0, w_time=0.0)(CHANGE) == pytest.approx([4.0, 2 - SQRT2, 0.0])
    assert np.sum(REWARDS["explore-team"](CHANGE)) == pytest.approx(6 - 0.1 * (1 + SQRT2) - 0.3)


def _batch(rng: np.random.Generator, k: int, n: int) -> StepChange:
    """K made-up steps of N robots on maps of different sizes."""
    known_before = rng.integers(0, 300, (k, n))
    explorable_before = known_before - rng.integers(0, 20, (k, n))
    team_before = rng.integers(0, 300, k)
    return StepChange(
        known_before, known_before + rng.integers(0, 30, (k, n)),
        explorable_before, explorable_before + rng.integers(0, 25, (k, n)),
        team_before, team_before + rng.integers(0, 40, k),
        DISTANCES[rng.integers(0, 3, (k, n))], rng.integers(300, 500, k),
    )  # fmt: skip


@pytest.mark.parametrize("name", list(REWARDS))
def test_every_reward_on_a_batch_is_each_episodes_reward_exactly(name: str) -> None:
    """A batched env's [K, N] arrays give, row by row, the bytes one episode's lists give."""
    reward, change = REWARDS[name], _batch(np.random.default_rng(3), 5, 3)
    batched = reward(change)
    assert isinstance(batched, np.ndarray)
    assert batched.dtype == np.float64 and batched.shape == (5, 3)
    for e in range(5):
        one = StepChange(*(np.asarray(getattr(change, f))[e].tolist() for f in change.__slots__))
        assert np.asarray(reward(one), dtype=np.float64).tobytes() == batched[e].tobytes()
    stacked = StepChange(*(np.stack([getattr(change, f)] * 2) for f in change.__slots__))
    assert np.array_equal(reward(stacked), np.stack([batched] * 2))  # [2, K, N], any depth


def test_a_batch_of_episodes_is_tallied_as_each_episode_alone() -> None:
    rng = np.random.default_rng(5)
    maps = rng.integers(-1, 2, (4, 3, 20, 20)).astype(np.int8)
    explorable = rng.random((4, 20, 20)) < 0.7
    before = rng.integers(1, 19, (4, 3, 2))
    after = before + rng.integers(-1, 2, (4, 3, 2))
    known, own, moved = tally_batch(maps, explorable, before, after, DISTANCES)
    for e in range(4):
        one = tally(maps[e], explorable[e], before[e], after[e], DISTANCES)
        assert all(np.array_equal(a, b[e]) for a, b in zip(one, (known, own, moved), strict=True))
    assert (known >= own).all() and own.any() and set(moved.ravel()) == set(DISTANCES)


def test_reward_names_and_the_thesis_weights() -> None:
    assert make_reward(None) == REWARDS[DEFAULT_REWARD] == Score()
    assert next(iter(REWARDS)) == DEFAULT_REWARD  # the first named
    assert make_reward(None, w_new=0.5) == Thesis(w_new=0.5, w_dist=1.0)  # the old call's reward
    assert make_reward("thesis", 0.3, 2.0) == Thesis(0.3, 2.0)
    with pytest.raises(ValueError, match=r"\['w_dist'\] weigh the thesis reward, not .*'explore'"):
        make_reward("explore", w_dist=2.0)
    with pytest.raises(ValueError, match="reward 'coverage' is not one of"):
        ExplorationEnv(DS, reward="coverage")


def _play(env: ExplorationEnv, seed: int, steps: int):
    """(observations before, rewards, observations after, infos before, infos after) of
    ``steps`` steps of random moves."""
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed)
    for _ in range(steps):
        moves = {a: int(m) for a, m in zip(env.agents, rng.integers(0, 9, 3), strict=True)}
        after, rewards, _, _, after_infos = env.step(moves)
        yield obs, rewards, after, infos, after_infos
        obs, infos = after, after_infos


def _moved(before: dict, after: dict) -> float:
    cells = int(np.abs(after["position"] - before["position"]).sum())
    return {0: 0.0, 1: 1.0, 2: SQRT2}[cells]


def test_the_thesis_reward_is_the_old_reward_on_real_steps() -> None:
    env = ExplorationEnv(DS, reward="thesis")
    for before, rewards, after, _, _ in _play(env, 4, 40):
        for a in env.possible_agents:
            new = int((after[a]["local_map"] != -1).sum() - (before[a]["local_map"] != -1).sum())
            # The old reward's arithmetic, so the equality is exact (DME-DRL's weights rest on it).
            assert rewards[a] == float(0.02 * new - 1.0 * _moved(before[a], after[a]))


def _nearest_frontier(env: ExplorationEnv):
    """Actions of the bundled Nearest Frontier, one policy per robot, built at the first step."""
    factory = load_submission(PACKAGE_ROOT / "baselines" / "nearest_frontier").factory
    policies: list = []

    def act(_: int) -> dict:
        if not policies:
            assert env.spec is not None
            policies.extend(factory(ctx) for ctx in robot_contexts(env.spec))
        return {a: policies[i].act(env.observe_robot(i)) for i, a in enumerate(env.agents)}

    return act


def test_the_default_pays_the_team_score_and_its_return_is_coverage_less_steps() -> None:
    """Every robot earns 100 x the union's new cells / the map's - 1, so an episode's return is
    (coverage gained, in percent) - steps: the benchmark's steps, less a constant per episode."""
    env = ExplorationEnv(DS)
    rng = np.random.default_rng(2)

    def random_moves(_: int) -> dict:
        return dict(zip(env.agents, rng.integers(0, 9, 3).tolist(), strict=True))

    for seed, choose, completed in ((2, random_moves, False), (6, _nearest_frontier(env), True)):
        _, infos = env.reset(seed=seed)
        start, total, steps = infos["robot_0"]["team_coverage"], np.zeros(3), 0
        while env.agents:
            before = infos["robot_0"]["team_coverage"]
            _, rewards, _, _, infos = env.step(choose(steps))
            gained = infos["robot_0"]["team_coverage"] - before
            assert list(rewards.values()) == pytest.approx([100 * gained - 1] * 3)
            total += list(rewards.values())
            steps += 1
        end = infos["robot_0"]
        assert steps == end["episode_steps"] and end["episode_completed"] == completed
        assert (steps < 300) if completed else (steps == 300)
        assert total == pytest.approx([100 * (end["episode_coverage"] - start) - steps] * 3)


def test_the_explore_rewards_count_own_cells_and_the_team_reward_is_shared() -> None:
    """Both are the numbers they were as lists, exactly: the old arithmetic, in its order."""
    solo, team = ExplorationEnv(DS, reward="explore"), ExplorationEnv(DS, reward="explore-team")
    cells = None
    for (b, r, a, bi, ai), (_, tr, _, tbi, tai) in zip(
        _play(solo, 5, 40), _play(team, 5, 40), strict=True
    ):
        assert solo.spec is not None
        cells = cells or int(explorable_mask(solo.spec.grid).sum())
        moved = [_moved(b[x], a[x]) for x in solo.possible_agents]
        for i, x in enumerate(solo.possible_agents):
            new = round((ai[x]["own_coverage"] - bi[x]["own_coverage"]) * cells)
            assert r[x] == new - 0.1 * moved[i] - 0.1
        union = round((tai["robot_0"]["team_coverage"] - tbi["robot_0"]["team_coverage"]) * cells)
        assert len(set(tr.values())) == 1  # every agent gets the team's reward
        assert tr["robot_0"] == (union - 0.1 * sum(moved) - 3 * 0.1) / 3


@pytest.fixture(scope="module")
def table() -> dict[tuple[str, str], tuple[float, float]]:
    """(policy, reward) -> (mean return, mean steps) over six training episodes."""
    rows = reward_table(np.random.default_rng(0), seeds=tuple(range(6)))
    return {(r.policy, r.reward): (r.estimate.mean, r.steps.mean) for r in rows}


def test_under_the_exploring_rewards_exploring_beats_standing_still(table: dict) -> None:
    mean = {key: ret for key, (ret, _) in table.items()}
    for reward in ("score", "explore", "explore-team"):
        assert mean["nearest-frontier", reward] > mean["random", reward] > mean["stay", reward]
    # The thesis reward is the one that makes standing still pay (why it is not the default).
    assert mean["stay", "thesis"] > mean["nearest-frontier", "thesis"] > mean["random", "thesis"]


def test_the_default_return_rises_when_the_same_team_finishes_sooner(table: dict) -> None:
    """Nearest Frontier slowed by idling (each robot 60 %, 30 %, 0 % of its steps; or robot_2
    all the time): fewer steps, a strictly higher return under the default."""
    nf = "nearest-frontier"
    assert set(IDLING) == {nf, f"{nf}-idle-0.3", f"{nf}-idle-0.6", f"{nf}-robot_2-idle"}
    faster = [(f"{nf}-idle-0.6", f"{nf}-idle-0.3"), (f"{nf}-idle-0.3", nf),
              (f"{nf}-robot_2-idle", nf)]  # fmt: skip
    for slow, fast in faster:
        (slow_return, slow_steps), (fast_return, fast_steps) = (
            table[slow, DEFAULT_REWARD], table[fast, DEFAULT_REWARD],
        )  # fmt: skip
        assert fast_steps < slow_steps, (slow, fast)
        assert fast_return > slow_return, (slow, fast)


def test_the_rewards_command_prints_every_policy_and_reward() -> None:
    result = CliRunner().invoke(app, ["env", "rewards"], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    for name in (*POLICIES, *REWARDS):
        assert name in result.output
