"""The warm-up episode: a short episode on a map drawn here, played before a submission's first
timed decision, so that its own numba kernels compile (seconds, more on a loaded machine)
outside every decision's time limit. Its result is dropped; no dataset map is ever shown.

:class:`~benchmark.harness.isolation.IsolatedRunner` plays it in the sandbox and keeps the
caches it compiled; :func:`warm_up_in_process` plays it where trusted code runs in process
(``mre-bench run`` without ``--isolated``, the check's team in one process).
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from benchmark.api.policy import PolicyFactory
from benchmark.sim.episode import EpisodeSpec, run_episode
from benchmark.sim.maps import generate_cluttered
from benchmark.sim.watchdog import DecisionTimer

WARM_UP_STEPS = 12
"""Length of the warm-up episode."""

_SEED = 20261223
"""The warm-up map's and policies' seed: fixed, so every run warms up on the same episode."""


def python_code(folder: Path, files: Iterable[Path]) -> str:
    """The text of the submission's Python files (``files``, relative to ``folder``)."""
    return "\n".join((folder / p).read_text(errors="replace") for p in files if p.suffix == ".py")


def has_own_kernels(code: str) -> bool:
    """Whether the submission's Python code (:func:`python_code`) uses numba: read off the
    text, so a submission that hides it compiles inside its first decision."""
    return "numba" in code


def warm_up_spec(spec: EpisodeSpec) -> EpisodeSpec:
    """An episode of ``spec``'s size, rules and starts on a map drawn here, at most
    :data:`WARM_UP_STEPS` long."""
    rng = np.random.default_rng(_SEED)
    grid, _, _ = generate_cluttered(rng, spec.grid.shape, (0.2, 0.25), spec.starts,
                                    fill_enclaves=True)  # fmt: skip
    seed = np.random.SeedSequence(_SEED)
    rules = dataclasses.replace(spec.rules, t_max=min(spec.rules.t_max, WARM_UP_STEPS))
    return dataclasses.replace(
        spec, grid=grid, rules=rules, schedule_seed=seed, sight=None, schedule_digest=None,
        policy_seeds=tuple(seed.spawn(len(spec.starts))), label="warm-up",
    )  # fmt: skip


def warm_up_in_process(factory: PolicyFactory, spec: EpisodeSpec, limit: float) -> None:
    """Play the warm-up episode of ``spec`` with the whole team in this process, each decision
    bounded by ``limit`` (a setup timeout, not the decision timeout). Call it outside any other
    :class:`DecisionTimer`; a policy that fails here fails again, and is reported, in the
    episodes that count."""
    with DecisionTimer(limit) as timer, contextlib.suppress(Exception):
        run_episode(factory, warm_up_spec(spec), timer=timer)
