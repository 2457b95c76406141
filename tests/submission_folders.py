"""Small submission folders written for tests: a manifest, a policy, nothing else.

:func:`write_submission` writes a folder from a policy's source text and manifest overrides.
:func:`misbehaving_policy` is a random mover that does something wrong as robot 1 at step 5 of
the episodes that start in chosen corners (by default top-left), so one run holds failed
episodes and good ones side by side. :func:`descendants` and :func:`still_alive` find the
processes a run started, to show it left none behind. :data:`SHARED_STATE` is a team that
talks through a module global, which only a one-process run lets it do.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

MANIFEST: dict[str, Any] = {
    "name": "test_submission",
    "version": "0.1.0",
    "authors": ["MRE-Bench tests"],
    "description": "A submission written by the test suite.",
    "entry_point": "policy:make_policy",
}
"""A valid manifest; :func:`write_submission` applies its overrides to this."""

DROP = object()
"""An override value that removes the field from the manifest."""

SLOW_ENV = "MRE_BENCH_TEST_PAUSE_S"
"""Seconds the policies below sleep per decision when this environment variable is set: a run
slow enough to interrupt, whose record is the same as a fast run's (wall time is not recorded in
``episodes.jsonl``)."""

BAD_ROBOT, BAD_STEP = 1, 5
"""Who misbehaves, and when, in :func:`misbehaving_policy`."""

_TEMPLATE = '''\
"""A random mover written by the test suite."""

import os
import time

from benchmark.api.policy import Action


class Policy:
    def __init__(self, ctx):
        self.ctx = ctx
        self.rng = ctx.rng
        self.pause = float(os.environ.get({slow_env!r}, "0") or 0)
        self.corner = None

    def misbehave(self, obs):
{misbehave}

    def act(self, obs):
        if self.corner is None:  # where the team started, seen at the first step
            r, c = obs.position
            h, w = self.ctx.shape
            self.corner = ("top" if r < h // 2 else "bottom") + "-" + (
                "left" if c < w // 2 else "right"
            )
        if self.corner in {corners!r} and self.ctx.robot == {robot} and obs.step == {step}:
            bad = self.misbehave(obs)
            if bad is not None:
                return bad
        if self.pause:
            time.sleep(self.pause)
        return Action(move=int(self.rng.integers(0, 9)))


def make_policy(ctx):
    return Policy(ctx)
'''


def misbehaving_policy(
    misbehave: str = "return None", corners: tuple[str, ...] = ("top-left",)
) -> str:
    """Source of a random mover that runs ``misbehave`` as robot 1 at step 5 of every episode
    that starts in one of ``corners``.

    ``misbehave`` is statements, with ``obs``, ``self.corner`` (the start corner's name) and
    ``Action`` in scope; a value it returns is played instead of the random move. The default
    misbehaves in no way.
    """
    body = "\n".join("        " + line for line in misbehave.strip().splitlines())
    return _TEMPLATE.format(
        slow_env=SLOW_ENV, misbehave=body, corners=tuple(corners), robot=BAD_ROBOT, step=BAD_STEP
    )


RANDOM_MOVER = misbehaving_policy()
"""A policy that behaves: a random move each step, from the robot's own generator."""


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string of printable text is a TOML basic string
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"no TOML form for {value!r}")


def manifest_text(**overrides: Any) -> str:
    """The text of :data:`MANIFEST` with ``overrides`` applied (:data:`DROP` removes a field)."""
    fields = {**MANIFEST, **overrides}
    return "".join(f"{k} = {_toml(v)}\n" for k, v in fields.items() if v is not DROP)


def write_submission(
    folder: Path,
    policy: str | None = RANDOM_MOVER,
    manifest: str | None = None,
    extra_files: dict[str, str] | None = None,
    **overrides: Any,
) -> Path:
    """Write a submission folder and return it.

    ``policy`` is the text of ``policy.py`` (None: no such file); ``manifest`` replaces the
    whole ``submission.toml`` text (for malformed ones), else :func:`manifest_text` of
    ``overrides`` is written; ``extra_files`` are further files, relative path -> text.
    """
    folder.mkdir(parents=True, exist_ok=True)
    text = manifest if manifest is not None else manifest_text(**overrides)
    (folder / "submission.toml").write_text(text, encoding="utf-8")
    if policy is not None:
        (folder / "policy.py").write_text(policy, encoding="utf-8")
    for rel, content in (extra_files or {}).items():
        path = folder / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(content, encoding="utf-8")
    return folder


# ------------------------------------------------------------------------------ processes


def _parents() -> dict[int, int]:
    """pid -> parent pid of every live process (Linux ``/proc``); zombies left out."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        state, ppid = stat.rsplit(")", 1)[1].split()[:2]
        if state != "Z":
            found[int(entry.name)] = int(ppid)
    return found


def descendants(pid: int) -> set[int]:
    """Every live process below ``pid``: its children, theirs, and so on."""
    children: dict[int, list[int]] = {}
    for child, parent in _parents().items():
        children.setdefault(parent, []).append(child)
    found: set[int] = set()
    todo = [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


def still_alive(pids: set[int], wait_s: float) -> set[int]:
    """Those of ``pids`` still running (not zombies) after waiting up to ``wait_s`` for them."""
    deadline = time.monotonic() + wait_s
    while True:
        alive = pids & set(_parents())
        if not alive or time.monotonic() > deadline:
            return alive
        time.sleep(0.05)


SHARED_STATE = """\
from benchmark.api.policy import Action

_board = {}  # one dict for the whole team in one process; one per robot when isolated


class Policy:
    def __init__(self, ctx):
        self.robot = ctx.robot
        if ctx.robot == 0:
            _board.clear()

    def act(self, obs):
        if self.robot == 0:
            _board["leader"] = obs.position
            return Action.stay()
        # A follower that "hears" the leader through the module goes south; alone, it stays.
        return Action(move=5 if "leader" in _board else 0)


def make_policy(ctx):
    return Policy(ctx)
"""
