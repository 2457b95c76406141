"""The environment's named rewards: each is its formula, the thesis' is the old reward exactly,
the team's is shared, and under the default exploring pays (``docs/env.md``, Rewards)."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from typer.testing import CliRunner

from benchmark.cli.app import app
from benchmark.dataset import load_dataset
from benchmark.envs.exploration import ExplorationEnv
from benchmark.envs.rewards import DEFAULT_REWARD, REWARDS, Explore, StepChange, Thesis, make_reward
from benchmark.perf.reward_table import reward_table
from benchmark.sim.maps import explorable_mask

DS = load_dataset("usar-v1")
SQRT2 = math.sqrt(2.0)
# Robot 0 moved east and learned 7 cells (5 explorable), robot 1 went diagonally and learned 2
# (both explorable), robot 2 stood still and learned nothing; the team's union gained 6.
CHANGE = StepChange(
    known_before=[10, 20, 30], known=[17, 22, 30],
    explorable_before=[8, 15, 25], explorable=[13, 17, 25],
    team_before=40, team=46, moved=[1.0, SQRT2, 0.0],
)  # fmt: skip


def test_each_reward_is_its_formula_on_a_hand_made_step() -> None:
    assert Thesis()(CHANGE) == pytest.approx([0.02 * 7 - 1.0, 0.02 * 2 - SQRT2, 0.0])
    assert Thesis(w_new=0.5, w_dist=2.0)(CHANGE) == pytest.approx([1.5, 1.0 - 2 * SQRT2, 0.0])
    assert REWARDS["explore"](CHANGE) == pytest.approx([5 - 0.1 - 0.1, 2 - 0.1 * SQRT2 - 0.1, -0.1])
    share = (6 - 0.1 * (1 + SQRT2) - 3 * 0.1) / 3
    assert REWARDS["explore-team"](CHANGE) == pytest.approx([share] * 3)
    assert Explore(w_dist=1.0, w_time=0.0)(CHANGE) == pytest.approx([4.0, 2 - SQRT2, 0.0])
    assert sum(REWARDS["explore-team"](CHANGE)) == pytest.approx(6 - 0.1 * (1 + SQRT2) - 0.3)


def test_reward_names_and_the_thesis_weights() -> None:
    assert make_reward(None) == REWARDS[DEFAULT_REWARD] == Explore()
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


def test_the_default_counts_own_explorable_cells_and_the_team_reward_is_shared() -> None:
    solo, team = ExplorationEnv(DS), ExplorationEnv(DS, reward="explore-team")
    cells = None
    for (b, r, a, bi, ai), (_, tr, _, tbi, tai) in zip(
        _play(solo, 5, 40), _play(team, 5, 40), strict=True
    ):
        assert solo.spec is not None
        cells = cells or int(explorable_mask(solo.spec.grid).sum())
        moved = [_moved(b[x], a[x]) for x in solo.possible_agents]
        for i, x in enumerate(solo.possible_agents):
            new = round((ai[x]["own_coverage"] - bi[x]["own_coverage"]) * cells)
            assert r[x] == pytest.approx(new - 0.1 * moved[i] - 0.1)
        union = round((tai["robot_0"]["team_coverage"] - tbi["robot_0"]["team_coverage"]) * cells)
        assert len(set(tr.values())) == 1  # every agent gets the team's reward
        assert tr["robot_0"] == pytest.approx((union - 0.1 * sum(moved) - 0.3) / 3)


def test_under_the_default_rewards_exploring_beats_standing_still() -> None:
    rows = reward_table(np.random.default_rng(0), seeds=(0, 1, 2))
    mean = {(r.policy, r.reward): r.estimate.mean for r in rows}
    for reward in ("explore", "explore-team"):
        assert mean["nearest-frontier", reward] > mean["random", reward] > mean["stay", reward]
    # The thesis reward is the one that makes standing still pay (why it is not the default).
    assert mean["stay", "thesis"] > mean["nearest-frontier", "thesis"] > mean["random", "thesis"]


def test_the_rewards_command_prints_every_policy_and_reward() -> None:
    result = CliRunner().invoke(app, ["env", "rewards"])
    assert result.exit_code == 0, result.output
    for name in ("stay", "random", "nearest-frontier", *REWARDS):
        assert name in result.output
