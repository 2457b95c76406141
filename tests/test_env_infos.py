"""What the environment reports besides observations and rewards (infos: the step's events, and
the benchmark's metrics at an episode's end), that it observes the team once a step, and its
speed line's inputs."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from benchmark import PACKAGE_ROOT
from benchmark.api.policy import Action
from benchmark.dataset import load_dataset
from benchmark.envs import ExplorationEnv
from benchmark.envs.episode_info import EPISODE_INFO_KEYS
from benchmark.harness.submission import load_submission
from benchmark.perf.environment import env_rates
from benchmark.sim.episode import InProcessTeam, play, robot_contexts
from benchmark.sim.metrics import episode_metrics
from benchmark.sim.schedule import EpisodeKey
from benchmark.sim.world import World

DS = load_dataset("usar-v1")
KEYS = {"own_coverage", "team_coverage", "exchanged_with", "collided", "action_failed",
        "goal_unreachable", *EPISODE_INFO_KEYS}  # fmt: skip


def test_infos_report_coverage_exchanges_collisions_failures_and_unreachable_goals() -> None:
    env = ExplorationEnv(DS, conditions=["comm-80"])
    _, infos = env.reset(seed=4, options={"map": 1, "start": "top-left"})
    assert set(infos) == set(env.possible_agents)
    assert all(
        set(i) == KEYS and not i["collided"] and not i["action_failed"] for i in infos.values()
    )
    world = env._require_world()
    rng = np.random.default_rng(0)
    seen = {"collided": False, "action_failed": False, "exchanged": False}
    t = 0
    while env.agents:
        actions: dict[str, Any] = {a: int(rng.integers(9)) for a in env.agents}
        if t == 0:
            actions["robot_2"] = Action.to((19, 19))  # unknown to its map: unreachable
        _, _, _, _, infos = env.step(actions)
        traj, s = world.trajectory(), world.step
        n = len(env.possible_agents)
        for i, agent in enumerate(env.possible_agents):
            info = infos[agent]
            assert info["team_coverage"] == world.coverage
            own = env.observe_robot(i).local_map != -1
            assert 0 < info["own_coverage"] <= info["team_coverage"] <= 1
            assert info["own_coverage"] == pytest.approx(own.sum() / world.n_explorable)
            assert info["collided"] == bool(traj.collisions[s, i])
            assert info["action_failed"] == bool(traj.act_failed[s, i])
            assert info["goal_unreachable"] == bool(traj.goal_unreachable[s, i])
            partners = info["exchanged_with"]
            assert partners.shape == (n,) and partners.dtype == bool and not partners[i]
            for j in range(n):
                pair = DS.rules.pairs.index((min(i, j), max(i, j))) if i != j else None
                expected = pair is not None and bool(int(traj.exchanged[s]) >> pair & 1)
                assert partners[j] == expected == infos[env.possible_agents[j]]["exchanged_with"][i]
        seen["collided"] |= any(i["collided"] for i in infos.values())
        seen["action_failed"] |= any(i["action_failed"] for i in infos.values())
        seen["exchanged"] |= any(i["exchanged_with"].any() for i in infos.values())
        if t == 0:
            assert infos["robot_2"]["goal_unreachable"] and not infos["robot_0"]["goal_unreachable"]
        t += 1
    assert all(seen.values()), seen  # every kind of event was reported at least once


def _nearest_frontier_in_env(env: ExplorationEnv, **reset: Any) -> list[dict[str, Any]]:
    """Every step's infos of the bundled Nearest Frontier, one policy per robot, through ``env``."""
    factory = load_submission(PACKAGE_ROOT / "baselines" / "nearest_frontier").factory
    env.reset(**reset)
    assert env.spec is not None
    policies = [factory(ctx) for ctx in robot_contexts(env.spec)]
    infos = []
    while env.agents:
        actions = {a: policies[i].act(env.observe_robot(i)) for i, a in enumerate(env.agents)}
        infos.append(env.step(actions)[4])
    return infos


def test_the_step_that_ends_an_episode_carries_the_benchmarks_metrics_of_it() -> None:
    """Nearest Frontier on a frozen test episode through the env: its last infos hold the metrics
    of the same episode played by the benchmark's own loop; every earlier step holds -1."""
    key = EpisodeKey("test", 3, 2, 1, 0)
    spec = DS.episode(key)
    world = World(spec.grid, spec.starts, spec.rules, spec.schedule(), spec.sight)
    play(world, InProcessTeam(load_submission(PACKAGE_ROOT / "baselines" / "nearest_frontier")
                              .factory, spec))  # fmt: skip
    reference = episode_metrics(world.trajectory(), spec.rules)
    assert reference.completed and reference.steps < spec.rules.t_max  # ends by termination

    env = ExplorationEnv(DS, split="test")
    condition = DS.conditions[key.condition].name
    start = DS.manifest.start_corners[key.start]
    infos = _nearest_frontier_in_env(
        env, options={"map": 3, "condition": condition, "start": start, "replicate": 0}
    )
    assert len(infos) == reference.steps
    expected = {
        "episode_steps": reference.steps,
        "episode_distance": reference.distance,
        "episode_local_interactions": reference.local_interactions,
        "episode_objective": reference.objective,
        "episode_completed": 1.0,
        "episode_coverage": 1.0,
    }
    for agent in env.possible_agents:
        last = infos[-1][agent]
        assert {k: last[k] for k in EPISODE_INFO_KEYS} == expected
        assert all(type(last[k]) is float for k in EPISODE_INFO_KEYS)
        assert all(i[agent][k] == -1.0 for i in infos[:-1] for k in EPISODE_INFO_KEYS)


def test_a_truncated_episode_reports_its_steps_and_coverage_uncompleted() -> None:
    env = ExplorationEnv(DS, max_cycles=12)
    infos = _nearest_frontier_in_env(env, seed=7)
    assert len(infos) == 12
    last = infos[-1]["robot_1"]
    assert last["episode_steps"] == 12.0 and last["episode_completed"] == 0.0
    assert last["episode_coverage"] == last["team_coverage"] < 1.0
    assert last["episode_distance"] > 0 and last["episode_objective"] > 0
    _, infos_at_reset = env.reset(seed=7)
    assert all(infos_at_reset["robot_0"][k] == -1.0 for k in EPISODE_INFO_KEYS)


class _Counted:
    """Counts calls of a World method while it still does its work."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, name: str) -> None:
        self.calls = 0
        original = getattr(World, name)

        def counted(world: World, *args: Any) -> Any:
            self.calls += 1
            return original(world, *args)

        monkeypatch.setattr(World, name, counted)


def test_the_team_is_observed_once_a_step_and_robots_only_when_asked(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    team, robot = _Counted(monkeypatch, "observe_team"), _Counted(monkeypatch, "observe")
    env = ExplorationEnv(DS)
    env.reset(seed=0)
    assert (team.calls, robot.calls) == (1, 0)
    for step in range(1, 11):
        env.step({a: 3 for a in env.agents})
        env.state()
        for r in range(len(env.possible_agents)):
            assert env.observe_robot(r) is env.observe_robot(r)
        assert (team.calls, robot.calls) == (step + 1, 3 * step)


def test_the_team_observation_holds_what_each_robot_observes() -> None:
    env = ExplorationEnv(DS, conditions=["comm-100"])
    env.reset(seed=3)
    world = env._require_world()
    for _ in range(40):
        obs, *_ = env.step({a: 4 for a in env.agents})
        team = world.observe_team()
        for i, agent in enumerate(env.possible_agents):
            one = world.observe(i)
            assert team.step == one.step
            assert (team.local_maps[i] == one.local_map).all()
            assert tuple(team.positions[i]) == one.position
            mates = [tuple(p) if p[0] >= 0 else None for p in team.teammate_positions[i].tolist()]
            assert mates == list(one.teammate_positions)
            assert tuple(team.teammate_seen_at[i].tolist()) == one.teammate_seen_at
            assert team.exchanged_with[i] == one.exchanged_with
            assert team.goal_unreachable[i] == one.goal_unreachable
            assert (obs[agent]["local_map"] == one.local_map).all()


def test_changing_a_handed_out_observation_changes_nothing_the_env_reads() -> None:
    changed, untouched = ExplorationEnv(DS), ExplorationEnv(DS)
    untouched.reset(seed=0)
    obs, _ = changed.reset(seed=0)
    for o in obs.values():
        o["local_map"][:] = 1
        o["position"][:] = 0
    assert (changed.state() == untouched.state()).all()
    for _ in range(5):
        moves = {a: 5 for a in changed.possible_agents}
        step_changed, step_untouched = changed.step(moves), untouched.step(moves)
        assert step_changed[1] == step_untouched[1]  # rewards: distances and new cells
        assert (changed.last_distance == untouched.last_distance).all()


def test_the_speed_line_times_the_env_and_the_world_on_the_same_steps() -> None:
    env, world = env_rates(quick=True)
    assert env.team_steps == world.team_steps > 0
    assert env.episodes == world.episodes == 3
    assert "ExplorationEnv" in env.label and "World.play" in world.label
