"""The ``directions`` action format: its team-at-once sector search (``team_targets``) finds
exactly the targets of ``benchmark.api.sectors.sector_targets`` robot by robot (itself checked
against the sectors' definition in ``tests/test_dme_sectors.py``), on
real episodes and on maps made to hold ties and walled-off frontiers, and on a batch of teams
as on each; a masked direction goes to the nearest open sector (or is refused with ``strict``),
and the infos say which sector each direction took."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from benchmark.api.policy import Action
from benchmark.api.sectors import sector_targets
from benchmark.dataset import load_dataset
from benchmark.envs.actions import resolve_directions
from benchmark.envs.directions import sector_cells, team_targets
from benchmark.envs.exploration import ExplorationEnv

DS = load_dataset("usar-v1")


def _reference(maps: np.ndarray, positions: np.ndarray) -> tuple[list, np.ndarray]:
    out = [sector_targets(m, (int(p[0]), int(p[1]))) for m, p in zip(maps, positions, strict=True)]
    return [t for t, _ in out], np.array([np.isfinite(d) for _, d in out], dtype=np.int8)


def test_team_targets_equal_sector_targets_on_real_episodes() -> None:
    env = ExplorationEnv(DS, action_format="directions")
    rng = np.random.default_rng(14)
    checked = opened = 0
    for seed in range(3):
        observations, _ = env.reset(seed=seed)
        while env.agents:
            maps = np.stack([observations[a]["local_map"] for a in env.possible_agents])
            positions = np.stack([observations[a]["position"] for a in env.possible_agents])
            targets, masks = team_targets(maps, positions)
            want_targets, want_masks = _reference(maps, positions)
            assert targets == want_targets
            np.testing.assert_array_equal(masks, want_masks)
            assert masks.dtype == np.int8
            checked += 1
            opened += int(masks.sum())
            actions = {a: _random_open(o["action_mask"], rng) for a, o in observations.items()}
            observations, *_ = env.step(actions)
    assert checked > 300 and opened > checked  # many steps, most with open sectors


def test_team_targets_break_ties_and_skip_walled_frontiers_as_the_reference() -> None:
    rng = np.random.default_rng(7)
    for _ in range(200):
        h, w = rng.integers(3, 12, size=2)
        local = rng.choice(np.array([-1, 0, 1], dtype=np.int8), size=(h, w), p=[0.4, 0.45, 0.15])
        r, c = int(rng.integers(h)), int(rng.integers(w))
        local[r, c] = 0
        maps, positions = local[None], np.array([[r, c]])
        targets, masks = team_targets(maps, positions)
        want_targets, want_masks = _reference(maps, positions)
        assert targets == want_targets, (local, r, c)
        np.testing.assert_array_equal(masks, want_masks)


def test_team_targets_with_no_frontier_masks_every_sector() -> None:
    explored = np.zeros((1, 6, 6), dtype=np.int8)
    targets, masks = team_targets(explored, np.array([[2, 3]]))
    assert targets == [[None] * 8]
    assert not masks.any()


def _random_open(mask: np.ndarray, rng: np.random.Generator) -> int:
    """A uniform choice among the open sectors (0, which stays, where none is)."""
    return int(rng.choice(np.flatnonzero(mask))) if mask.any() else 0


def test_perf_times_every_observation_and_action_format() -> None:
    from benchmark.perf.environment import format_rates

    rates = format_rates(quick=True)
    labels = [r.label for r in rates]
    for obs in ("dict", "image", "flat"):
        for act in ("moves", "directions"):
            assert f"ExplorationEnv.step, {obs} + {act}" in labels
    assert all(r.team_steps > 0 and r.seconds > 0 and r.episodes == 1 for r in rates)
    by_action = {r.label.split(" + ")[1]: r.team_steps for r in rates}
    assert by_action["moves"] == 300  # random moves never finish a map in 300 steps


def _nearest_open(k: int, mask: np.ndarray) -> int:
    """The rule as docs/env.md states it: the open sector least far from k around the circle,
    the clockwise one (k + 1 before k - 1) on a tie; -1 if none is open."""
    open_ = [j for j in range(8) if mask[j]]
    if not open_:
        return -1
    return min(open_, key=lambda j: (min(abs(k - j), 8 - abs(k - j)), (j - k) % 8 > 4))


def test_resolve_directions_takes_the_nearest_open_sector_on_every_mask() -> None:
    """Every direction against every one of the 256 masks, in one call on a [8, 256] batch."""
    masks = np.array(list(itertools.product([0, 1], repeat=8)), dtype=np.int8)
    directions = np.repeat(np.arange(8)[:, None], len(masks), axis=1)
    taken = resolve_directions(directions, np.broadcast_to(masks, (8, *masks.shape)))
    assert taken.shape == (8, 256) and taken.dtype == np.int64
    want = [[_nearest_open(k, m) for m in masks] for k in range(8)]
    np.testing.assert_array_equal(taken, want)


def test_resolve_directions_by_hand() -> None:
    """N with NE and NW open: NE (clockwise); N with NW and E open: NW (45 degrees off, not
    90); E with only W open: W; an open direction is itself; nothing open: -1."""
    masks = np.zeros((5, 8), dtype=np.int8)
    masks[0, [1, 7]] = masks[1, [7, 2]] = masks[2, 6] = masks[3, [4, 5]] = 1
    directions = np.array([0, 0, 2, 4, 3])
    np.testing.assert_array_equal(resolve_directions(directions, masks), [1, 7, 6, 4, -1])
    as_bool = resolve_directions(directions[None], masks[None].astype(bool))
    np.testing.assert_array_equal(as_bool, [[1, 7, 6, 4, -1]])


def test_resolve_directions_refuses_bad_arrays_by_name() -> None:
    masks = np.ones((2, 3, 8), dtype=np.int8)
    with pytest.raises(ValueError, match=r"directions\[1, 0\] is 8, not a direction in 0\.\.7"):
        resolve_directions(np.array([[0, 1, 2], [8, 0, 0]]), masks)
    with pytest.raises(ValueError, match=r"directions\[0, 2\] is -1, not a direction"):
        resolve_directions(np.array([[0, 1, -1], [0, 0, 0]]), masks)
    with pytest.raises(ValueError, match="directions have dtype float64, not an integer"):
        resolve_directions(np.zeros((2, 3)), masks)
    with pytest.raises(ValueError, match=r"masks have shape \(2, 3, 8\), not \(3, 2, 8\)"):
        resolve_directions(np.zeros((3, 2), dtype=np.int64), masks)


def test_sector_cells_on_a_batch_of_teams_are_each_team_s_targets() -> None:
    env = ExplorationEnv(DS, action_format="directions")
    rng = np.random.default_rng(3)
    maps, positions = [], []
    for seed in range(4):
        observations, _ = env.reset(seed=seed)
        for _ in range(5 * seed):
            actions = {a: _random_open(o["action_mask"], rng) for a, o in observations.items()}
            observations, *_ = env.step(actions)
        maps.append(np.stack([observations[a]["local_map"] for a in env.possible_agents]))
        positions.append(np.stack([observations[a]["position"] for a in env.possible_agents]))
    cells, masks = sector_cells(np.stack(maps), np.stack(positions))
    assert cells.shape == masks.shape == (4, 3, 8) and masks.dtype == np.int8
    for k in range(4):
        targets, want_masks = team_targets(maps[k], positions[k])
        np.testing.assert_array_equal(masks[k], want_masks)
        w = maps[k].shape[-1]
        assert [[(c // w, c % w) if c >= 0 else None for c in row] for row in cells[k]] == targets
    one_cells, one_masks = sector_cells(maps[2][1], positions[2][1])  # no leading shape at all
    np.testing.assert_array_equal(one_cells, cells[2, 1])
    np.testing.assert_array_equal(one_masks, masks[2, 1])
    with pytest.raises(ValueError, match=r"positions have shape \(3, 2\), not \(4, 3, 2\)"):
        sector_cells(np.stack(maps), positions[0])


def test_a_masked_direction_plays_the_target_of_the_nearest_open_sector() -> None:
    """Each robot asks for a masked direction whenever it has one: the team moves exactly as
    the protocol goals at the nearest open sectors' targets move it, and ``direction_taken``
    names those sectors."""
    env, reference = ExplorationEnv(DS, action_format="directions"), ExplorationEnv(DS)
    obs, infos = env.reset(seed=5)
    reference.reset(seed=5)
    assert all(infos[a]["direction_taken"] == -1 for a in env.possible_agents)
    rng = np.random.default_rng(9)
    redirected = 0
    while env.agents:
        actions, goals, want = {}, {}, {}
        for agent in env.agents:
            o = obs[agent]
            closed = np.flatnonzero(o["action_mask"] == 0)
            k = int(rng.choice(closed)) if len(closed) else int(rng.integers(8))
            want[agent] = _nearest_open(k, o["action_mask"])
            redirected += want[agent] not in (k, -1)
            targets, _ = sector_targets(
                o["local_map"], (int(o["position"][0]), int(o["position"][1]))
            )
            actions[agent] = k
            target = targets[want[agent]] if want[agent] >= 0 else None
            goals[agent] = Action(0) if target is None else Action.to(target)
        obs, _, _, _, infos = env.step(actions)
        reference_obs, *_ = reference.step(goals)
        for agent in env.possible_agents:
            np.testing.assert_array_equal(obs[agent]["position"], reference_obs[agent]["position"])
            assert infos[agent]["direction_taken"] == want[agent]
    assert redirected > 100


def test_strict_refuses_a_masked_direction_before_anything_is_played() -> None:
    env = ExplorationEnv(DS, action_format="directions", strict=True)
    obs, _ = env.reset(seed=2)
    mask = obs["robot_1"]["action_mask"]
    assert mask.any() and not mask.all()  # at placement some sectors hold no frontier
    masked = int(np.flatnonzero(mask == 0)[0])
    before = env.state().copy()
    allowed = np.flatnonzero(mask).tolist()
    message = f"robot_1: direction {masked} is masked (no frontier reachable on its own map in "
    with pytest.raises(
        ValueError, match=re.escape(message) + f".*allows {re.escape(str(allowed))}"
    ):
        env.step(
            {"robot_0": int(np.flatnonzero(obs["robot_0"]["action_mask"])[0]), "robot_1": masked}
        )
    np.testing.assert_array_equal(env.state(), before)
    *_, infos = env.step({"robot_1": allowed[0]})  # an open one plays, strict or not
    assert infos["robot_1"]["direction_taken"] == allowed[0]


def test_infos_say_which_sector_each_direction_took_and_may_carry_the_mask() -> None:
    """``direction_taken`` every step (-1 at reset, for an agent left out and for a protocol
    Action); with ``info_action_mask`` the observation's mask too, a copy of its own."""
    plain = ExplorationEnv(DS, action_format="directions")
    _, infos = plain.reset(seed=1)
    assert "action_mask" not in infos["robot_0"] and infos["robot_0"]["direction_taken"] == -1
    env = ExplorationEnv(DS, action_format="directions", info_action_mask=True)
    obs, infos = env.reset(seed=1)
    keys = set(infos["robot_0"])
    for t in range(6):
        for agent in env.possible_agents:
            mask = infos[agent]["action_mask"]
            assert mask.dtype == np.int8 and mask.shape == (8,)
            np.testing.assert_array_equal(mask, obs[agent]["action_mask"])
            assert not np.shares_memory(mask, obs[agent]["action_mask"])
            assert set(infos[agent]) == keys
        infos["robot_0"]["action_mask"][:] = 7  # changes nothing the env or the obs hold
        assert (obs["robot_0"]["action_mask"] <= 1).all()
        open_ = int(np.flatnonzero(obs["robot_0"]["action_mask"])[0])
        obs, *_, infos = env.step({"robot_0": open_, "robot_2": Action(0)})
        assert infos["robot_0"]["direction_taken"] == open_, t
        assert infos["robot_1"]["direction_taken"] == infos["robot_2"]["direction_taken"] == -1
    with pytest.raises(ValueError, match="info_action_mask: action_format 'moves' has no mask"):
        ExplorationEnv(DS, info_action_mask=True)
    assert "direction_taken" not in ExplorationEnv(DS).reset(seed=1)[1]["robot_0"]
