"""A policy sees only its own robot's observation: attempts to reach further must fail."""

from __future__ import annotations

import gc
import sys
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

from benchmark.api.policy import Action, Observation, RobotContext
from benchmark.api.protocol import USAR_CONDITIONS, Rules, corner_starts
from benchmark.harness.isolation import IsolatedRunner
from benchmark.sim.episode import EpisodeSpec, InProcessTeam, play, run_episode
from benchmark.sim.maps import generate_cluttered
from benchmark.sim.schedule import EpisodeKey
from benchmark.sim.world import World

ROOT = Path(__file__).resolve().parents[1]


def small_spec(t_max: int = 40, condition: int = 0) -> EpisodeSpec:
    rng = np.random.default_rng(5)
    starts = corner_starts(12, 12, "top-left")
    grid, _, _ = generate_cluttered(rng, (12, 12), (0.2, 0.25), starts)
    key = EpisodeKey("test", 0, condition, 0, 0)
    return EpisodeSpec(
        grid=grid,
        starts=starts,
        rules=Rules(t_max=t_max),
        condition=USAR_CONDITIONS[condition],
        schedule_seed=key.schedule_seed(1),
        policy_seeds=tuple(key.policy_seed(1, i) for i in range(3)),
    )


def reachable(*roots: object, limit: int = 100_000) -> list[object]:
    """Every object reachable from ``roots`` through references (what a policy can walk to)."""
    seen: dict[int, object] = {}
    stack = list(roots)
    while stack and len(seen) < limit:
        obj = stack.pop()
        if id(obj) in seen or isinstance(obj, type) or type(obj).__name__ == "module":
            continue
        seen[id(obj)] = obj
        stack.extend(gc.get_referents(obj))
        if isinstance(obj, np.ndarray) and obj.base is not None:
            stack.append(obj.base)
    return list(seen.values())


class Snoop:
    """Records everything reachable from what it is given, and tries to write to its map."""

    found: ClassVar[list[list[object]]] = []
    write_errors: ClassVar[list[type]] = []

    def __init__(self, ctx: RobotContext) -> None:
        Snoop.found.append(reachable(ctx))

    def act(self, obs: Observation) -> Action:
        Snoop.found.append(reachable(obs))
        try:
            obs.local_map[obs.position] = 1
        except ValueError as exc:
            Snoop.write_errors.append(type(exc))
        # Even forcing the copy writeable changes only the copy.
        local = obs.local_map
        local.flags.writeable = True
        local[:] = 0
        return Action(move=3, message={"from": obs.robot, "list": [1, 2]})


def test_object_graph_of_an_in_process_policy_holds_no_world_truth_or_teammate() -> None:
    Snoop.found, Snoop.write_errors = [], []
    spec = small_spec()
    world = World(spec.grid, spec.starts, spec.rules, spec.schedule())
    assert play(world, InProcessTeam(Snoop, spec)) is None
    assert Snoop.write_errors and set(Snoop.write_errors) == {ValueError}
    everything = [obj for group in Snoop.found for obj in group]
    assert not any(isinstance(obj, World | EpisodeSpec) for obj in everything)
    assert not any(isinstance(obj, Snoop) for obj in everything)  # no teammate's policy
    # No array a policy can reach is one of the world's or shares memory with one.
    world_arrays = [v for v in vars(world).values() if isinstance(v, np.ndarray)]
    assert len(world_arrays) > 10
    for obj in everything:
        if isinstance(obj, np.ndarray):
            assert not any(np.shares_memory(obj, arr) for arr in world_arrays)
    # The writes changed nothing the simulator uses: the episode replays identically.
    Snoop.found = []
    assert run_episode(Snoop, spec).trajectory.digest() == world.trajectory().digest()


def test_received_messages_are_separate_copies() -> None:
    received: list[dict] = []

    class Mutator:
        def __init__(self, ctx: RobotContext) -> None:
            self.robot = ctx.robot

        def act(self, obs: Observation) -> Action:
            for msg in obs.messages.values():
                received.append(msg)
                msg["list"].append(99)  # mutate our copy
            return Action(move=0, message={"from": self.robot, "list": [1, 2]})

    run_episode(Mutator, small_spec(t_max=3))
    assert received, "robots start together, so messages must arrive"
    # Each received message was decoded anew: nobody saw another robot's mutation.
    assert all(msg["list"] == [1, 2, 99] for msg in received)


@pytest.fixture(scope="module")
def snoop_submission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("snoop")
    (folder / "policy.py").write_text(
        '''
import gc, sys
from benchmark.api.policy import Action

def _hunt():
    """Look everywhere a Python program can: the gc heap, every frame, every module."""
    hits = []
    for obj in gc.get_objects():
        if type(obj).__name__ in ("World", "FailureSchedule", "EpisodeSpec", "IsolatedRunner"):
            hits.append(type(obj).__name__)
    frame = sys._getframe()
    while frame is not None:
        for value in frame.f_locals.values():
            if type(value).__name__ in ("World", "EpisodeSpec"):
                hits.append("frame:" + type(value).__name__)
        frame = frame.f_back
    for mod in list(sys.modules.values()):
        for value in list(getattr(mod, "__dict__", {}).values()):
            if type(value).__name__ in ("World", "EpisodeSpec"):
                hits.append("module:" + type(value).__name__)
    return hits

class Hunter:
    def __init__(self, ctx):
        self.hits = _hunt()

    def act(self, obs):
        hits = self.hits + _hunt()
        return Action(move=3, message={"hits": sorted(set(hits))})

def make_policy(ctx):
    return Hunter(ctx)
'''
    )
    return folder


def hunt_in_process() -> list[str]:
    """The same hunt, in this process: the in-process mode is no boundary, as documented."""
    return [
        type(o).__name__ for o in gc.get_objects() if type(o).__name__ in ("World", "EpisodeSpec")
    ]


@pytest.mark.slow
def test_isolated_policy_finds_no_world_anywhere_in_its_process(snoop_submission: Path) -> None:
    spec = small_spec(t_max=6)
    # In this process an EpisodeSpec is alive, so an in-process hunt would find it...
    assert "EpisodeSpec" in hunt_in_process()
    # ...but the hunters, searching the gc heap, every frame and every module, find nothing.
    reports = _collect_reports(snoop_submission, spec)
    assert len(reports) == 3 * 6
    assert all(hits == [] for hits in reports)


def _collect_reports(folder: Path, spec: EpisodeSpec) -> list[list[str]]:
    """Run the hunter isolated and read the reports it returns in its messages."""
    from benchmark.harness import isolation

    seen: list[list[str]] = []
    original = isolation._RemoteTeam.act

    def spy(self: isolation._RemoteTeam, robot: int, obs: Observation) -> object:
        action = original(self, robot, obs)
        assert isinstance(action, Action)
        seen.append(action.message["hits"])
        return action

    isolation._RemoteTeam.act = spy  # type: ignore[method-assign]
    try:
        with IsolatedRunner(folder, "policy:make_policy") as runner:
            assert runner.run(spec).error is None
    finally:
        isolation._RemoteTeam.act = original  # type: ignore[method-assign]
    return seen


def test_isolated_and_in_process_runs_are_identical() -> None:
    from benchmark.harness.submission import load_submission

    sub = load_submission(ROOT / "baselines" / "nearest_frontier")
    spec = small_spec(t_max=60, condition=1)
    local = run_episode(sub.factory, spec)
    with IsolatedRunner(sub.root, sub.manifest.entry_point) as runner:
        remote = runner.run(spec)
    assert remote.error is None
    assert remote.trajectory.digest() == local.trajectory.digest()


@pytest.mark.slow
def test_a_policy_is_told_its_dataset_in_process_and_isolated(tmp_path: Path) -> None:
    """Trained methods choose their weights by ``ctx.dataset``: it must reach them both ways."""
    import dataclasses

    (tmp_path / "policy.py").write_text(
        "from benchmark.api.policy import Action\n"
        "class Told:\n"
        "    def __init__(self, dataset):\n"
        "        self.move = 1 if dataset == 'usar-v1' else 0\n"
        "    def act(self, obs):\n"
        "        return Action(move=self.move)\n"
        "def make_policy(ctx):\n"
        "    return Told(ctx.dataset)\n"
    )
    from benchmark.harness.submission import load_factory

    factory = load_factory(tmp_path, "policy:make_policy")
    told = dataclasses.replace(small_spec(t_max=5), dataset="usar-v1")
    local = run_episode(factory, told)
    untold = run_episode(factory, small_spec(t_max=5))
    assert local.trajectory.digest() != untold.trajectory.digest()
    with IsolatedRunner(tmp_path, "policy:make_policy") as runner:
        remote = runner.run(told)
    assert remote.error is None
    assert remote.trajectory.digest() == local.trajectory.digest()


@pytest.mark.slow
def test_isolated_policy_that_hangs_is_stopped(tmp_path: Path) -> None:
    (tmp_path / "policy.py").write_text(
        "import time\n"
        "class Slow:\n"
        "    def act(self, obs):\n"
        "        if obs.step == 3:\n"
        "            time.sleep(60)\n"
        "        from benchmark.api.policy import Action\n"
        "        return Action(move=0)\n"
        "def make_policy(ctx):\n"
        "    return Slow()\n"
    )
    with IsolatedRunner(tmp_path, "policy:make_policy", decision_timeout=0.5) as runner:
        result = runner.run(small_spec(t_max=10))
        assert result.error is not None and "step 3" in result.error and "no answer" in result.error
        assert result.trajectory.steps == 2  # steps 1 and 2 were played and kept
        # The runner recovers: fresh processes serve the next episode.
        again = runner.run(small_spec(t_max=2))
        assert again.error is None


@pytest.mark.slow
def test_isolated_policy_is_memory_limited(tmp_path: Path) -> None:
    (tmp_path / "policy.py").write_text(
        "class Greedy:\n"
        "    def act(self, obs):\n"
        "        self.block = bytearray(3 << 30)\n"
        "def make_policy(ctx):\n"
        "    return Greedy()\n"
    )
    with IsolatedRunner(tmp_path, "policy:make_policy", memory_bytes=2 << 30) as runner:
        result = runner.run(small_spec(t_max=5))
    assert result.error is not None and "MemoryError" in result.error


def test_in_process_mode_is_documented_as_trusted_only() -> None:
    # The honest limit: in one process, a policy can always walk frames to the simulator.
    # This is why untrusted code runs under benchmark.harness.isolation (see docs/protocol.md).
    found = []

    class FrameWalker:
        def __init__(self, ctx: RobotContext) -> None:
            pass

        def act(self, obs: Observation) -> Action:
            frame = sys._getframe()
            while frame is not None:
                found.extend(v for v in frame.f_locals.values() if isinstance(v, World))
                frame = frame.f_back
            return Action()

    run_episode(FrameWalker, small_spec(t_max=1))
    assert found


@pytest.mark.slow
def test_isolated_nonsense_is_judged_like_in_process_nonsense(tmp_path: Path) -> None:
    (tmp_path / "policy.py").write_text(
        "from benchmark.api.policy import Action\n"
        "class Odd:\n"
        "    def act(self, obs):\n"
        "        return Action(goal=(1.5, 2)) if obs.step == 2 else Action(move=0)\n"
        "def make_policy(ctx):\n"
        "    return Odd()\n"
    )
    with IsolatedRunner(tmp_path, "policy:make_policy") as runner:
        result = runner.run(small_spec(t_max=5))
    assert result.error == "robot 0 at step 2: goal (1.5, 2) is not a (row, col) pair of ints"


def test_in_process_policy_that_hangs_is_stopped_at_its_time_limit() -> None:
    from benchmark.sim.watchdog import DecisionTimer

    class Spinner:
        def __init__(self, ctx: RobotContext) -> None:
            self.robot = ctx.robot

        def act(self, obs: Observation) -> Action:
            while obs.step == 4 and self.robot == 1:
                pass  # a busy loop, interrupted between bytecodes
            return Action(move=0)

    with DecisionTimer(0.3) as timer:
        result = run_episode(Spinner, small_spec(t_max=10), timer=timer)
        assert result.error == "robot 1 at step 4: no answer within 0.3 s (stopped)"
        assert result.trajectory.steps == 3
        # The timer is idle between decisions: a normal episode under it is unaffected.
        assert run_episode(Spinner, small_spec(t_max=3), timer=timer).error is None
