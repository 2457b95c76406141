"""Policies in processes of their own: the boundary for code that is not trusted.

Each robot's policy runs in a separate interpreter (``spawn``) that receives only observations;
no world object, ground truth or other policy exists in its memory. Answers come back as JSON
text, never as pickles, so a hostile policy cannot run code in the simulator's process. Each
decision has a time limit and each process a memory limit.
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing as mp
import resource
from multiprocessing.connection import Connection
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from benchmark.api.policy import Action, Observation, PolicyError, RobotContext
from benchmark.sim.episode import (
    EpisodeResult,
    EpisodeSpec,
    finish,
    make_world,
    play,
    robot_contexts,
)

_START_TIMEOUT_S = 120.0


def _context_fields(ctx: RobotContext, seed: np.random.SeedSequence) -> dict[str, Any]:
    return {
        "robot": ctx.robot,
        "n_robots": ctx.n_robots,
        "shape": ctx.shape,
        "sensor_range": ctx.sensor_range,
        "comm_range": ctx.comm_range,
        "t_max": ctx.t_max,
        "dataset": ctx.dataset,
        "seed": seed,
    }


def _obs_fields(obs: Observation) -> tuple:
    return (
        obs.robot,
        obs.step,
        obs.position,
        obs.local_map,
        obs.teammate_positions,
        obs.teammate_seen_at,
        dict(obs.messages),
        obs.exchanged_with,
        obs.goal_unreachable,
    )


def _plain(value: object) -> object:
    return int(value) if isinstance(value, np.integer) else value


def _serve(conn: Connection, folder: str, entry_point: str, memory_bytes: int | None) -> None:
    """The policy process: build policies on request, answer each observation with JSON."""
    if memory_bytes:
        resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
    from benchmark.harness.submission import load_factory

    factory = load_factory(Path(folder), entry_point)
    policy = None
    while True:
        request = conn.recv()
        if request is None:
            return
        kind, payload = request
        try:
            if kind == "new":
                seed = payload.pop("seed")
                rng = np.random.Generator(np.random.PCG64(seed))
                policy = factory(RobotContext(**payload, rng=rng))
                conn.send_bytes(b'{"ok":true}')
                continue
            fields = list(payload)
            fields[3].flags.writeable = False
            fields[6] = MappingProxyType(fields[6])
            action = policy.act(Observation(*fields))  # type: ignore[union-attr]
            if not isinstance(action, Action):
                reply: dict[str, Any] = {
                    "error": f"act() returned {type(action).__name__}, not an Action"
                }
            else:
                # Only numpy integers are made plain; anything else goes back as it is, so the
                # simulator's own check judges what the policy really returned.
                goal: object = action.goal
                if isinstance(goal, tuple | list):
                    goal = [_plain(v) for v in goal]
                reply = {"move": _plain(action.move), "goal": goal, "message": action.message}
            text = json.dumps(reply, allow_nan=False)
        except Exception as exc:
            text = json.dumps(
                {"error": f"{'act()' if kind == 'obs' else 'factory'} raised {exc!r}"}
            )
        conn.send_bytes(text.encode())


class _Host:
    """One policy process and its pipe."""

    def __init__(self, folder: Path, entry_point: str, memory_bytes: int | None) -> None:
        ctx = mp.get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(
            target=_serve, args=(child, str(folder), entry_point, memory_bytes), daemon=True
        )
        self.proc.start()
        child.close()

    def ask(self, request: tuple, timeout: float, robot: int, step: int) -> dict[str, Any]:
        self.conn.send(request)
        if not self.conn.poll(timeout):
            self.kill()
            raise PolicyError(robot, step, f"no answer within {timeout:g} s (stopped)")
        try:
            reply = json.loads(self.conn.recv_bytes(1 << 20))
        except (EOFError, OSError):
            self.proc.join(1)
            raise PolicyError(
                robot, step, f"policy process died (exit code {self.proc.exitcode})"
            ) from None
        if "error" in reply:
            raise PolicyError(robot, step, str(reply["error"]))
        return reply

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(5)
        self.conn.close()


class IsolatedRunner:
    """Runs episodes with every robot's policy in its own process; reuse it across episodes.

    ``decision_timeout`` bounds each ``act()`` call, ``memory_bytes`` each process' address space.
    A process that hangs, dies or overruns is stopped, the episode is recorded as failed, and
    fresh processes serve the next episode.
    """

    def __init__(
        self,
        folder: Path,
        entry_point: str,
        decision_timeout: float = 5.0,
        memory_bytes: int | None = 4 << 30,
    ) -> None:
        self.folder, self.entry_point = Path(folder), entry_point
        self.decision_timeout, self.memory_bytes = decision_timeout, memory_bytes
        self.hosts: list[_Host] = []

    def __enter__(self) -> IsolatedRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        for host in self.hosts:
            if host.proc.is_alive():
                with contextlib.suppress(OSError):
                    host.conn.send(None)
            host.kill()
        self.hosts = []

    def run(self, spec: EpisodeSpec, record_maps: bool = False) -> EpisodeResult:
        world = make_world(spec, record_maps)
        n = spec.rules.n_robots
        if len(self.hosts) != n or not all(h.proc.is_alive() for h in self.hosts):
            self.close()
            self.hosts = [_Host(self.folder, self.entry_point, self.memory_bytes) for _ in range(n)]
        try:
            for ctx, seed, host in zip(
                robot_contexts(spec), spec.policy_seeds, self.hosts, strict=True
            ):
                host.ask(("new", _context_fields(ctx, seed)), _START_TIMEOUT_S, ctx.robot, 0)
        except PolicyError as exc:
            self.close()
            return finish(world, str(exc), record_maps)
        error = play(world, _RemoteTeam(self))
        if error is not None:
            self.close()
        return finish(world, error, record_maps)


class _RemoteTeam:
    def __init__(self, runner: IsolatedRunner) -> None:
        self.runner = runner

    def act(self, robot: int, obs: Observation) -> object:
        reply = self.runner.hosts[robot].ask(
            ("obs", _obs_fields(obs)), self.runner.decision_timeout, robot, obs.step
        )
        goal = reply.get("goal")
        if goal is not None:
            if not isinstance(goal, list) or len(goal) != 2:
                raise PolicyError(robot, obs.step, f"goal {goal!r} is not a (row, col) pair")
            goal = (goal[0], goal[1])
        return Action(move=reply.get("move", 0), goal=goal, message=reply.get("message"))
