"""Items 3 to 6 of the conformance check in its two modes: sandboxed (every episode through
:class:`~benchmark.harness.isolation.IsolatedRunner`, the one-process half of item 5 in a sandbox
of its own) and trusted (the team in one unsandboxed child process).
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

from benchmark.harness.check_child import play_in_child
from benchmark.harness.check_child_main import Job
from benchmark.harness.check_items import (
    ENTRY_POINT,
    EPISODE,
    ISOLATION,
    CheckItem,
    Pair,
    determinism_item,
    episode_item,
    isolation_item,
)
from benchmark.harness.isolation import IsolatedRunner
from benchmark.harness.sandbox import Limits, sandbox_problem
from benchmark.harness.submission import MANIFEST_NAME, SubmissionManifest
from benchmark.sim.episode import EpisodeResult, EpisodeSpec

_AT_START = re.compile(r"robot -?\d+ at step 0: ")
"""How an isolated episode fails before any step: starting the sandbox (robot -1), importing the
module or building a policy (the steps of an episode are numbered from 1)."""

_SANDBOXED = "each policy in a sandbox of its own"


def sandboxed_items(
    folder: Path,
    manifest: SubmissionManifest,
    first: EpisodeSpec,
    second: EpisodeSpec | None,
    decision_timeout: float,
    one_process: bool,
) -> list[CheckItem]:
    """Items 3 to 6, every episode played through :class:`IsolatedRunner`, so nothing of the
    submission runs in this process and every trajectory they judge is this process' own; with
    ``one_process``, item 5 compares the first with the team in one process, in a sandbox."""
    module = manifest.entry_point.partition(":")[0].replace(".", "/") + ".py"
    where = f"{folder / MANIFEST_NAME}: field 'entry_point' ({manifest.entry_point!r})"
    if not (folder / module).is_file():
        return [CheckItem(ENTRY_POINT, False, f"{where}: no file {module} in {folder}")]
    with IsolatedRunner(folder, manifest.entry_point, decision_timeout) as runner:
        a = runner.run(first)
        if a.error is not None and _AT_START.match(a.error):
            return [CheckItem(ENTRY_POINT, False, f"{where}: in the sandbox, {a.error}")]
        a_again = runner.run(first)
        b = b_again = None
        if second is not None:
            b, b_again = runner.run(second), runner.run(second)
        together = None
        if one_process:  # with the kernels the runner's warm-up compiled
            together = _one_process_isolation(
                folder, manifest, first, a, decision_timeout, runner.seed
            )
    entry = CheckItem(
        ENTRY_POINT,
        True,
        f"{manifest.entry_point} imports in the sandbox and builds every robot's policy",
    )
    if together is not None:
        isolation = together
    elif a.error is None:
        isolation = CheckItem(
            ISOLATION,
            True,
            f"{first.label}: trajectory {a.trajectory.digest()[:12]}, {_SANDBOXED} (the "
            "one-process comparison is mre-bench check's; the replay of the run records holds "
            "the code to them)",
        )
    else:
        isolation = CheckItem(ISOLATION, False, f"{first.label}, isolated: {a.error}")
    pairs: list[Pair] = [(first, a, a_again), (second, b, b_again)]
    return [entry, episode_item(first, a), isolation, determinism_item(pairs)]


def _one_process_isolation(
    folder: Path,
    manifest: SubmissionManifest,
    first: EpisodeSpec,
    isolated: EpisodeResult,
    decision_timeout: float,
    seed: Path,
) -> CheckItem:
    """Item 5 of the sandboxed check: the first episode played twice with the whole team in one
    process, in a sandbox of its own, against ``isolated``; ``seed`` is the numba seed of the
    runner that played ``isolated``."""
    n = first.rules.n_robots
    memory = Limits().memory_bytes
    limits = Limits(memory_bytes=None if memory is None else memory * n)  # the team's, together
    job = Job(folder.resolve(), manifest.entry_point, (first, first), decision_timeout, limits)
    played = play_in_child(job, sandboxed=True, seed=seed)
    doing = f"{first.label}, the team in one process (sandboxed)"
    if played.failure is not None or played.entry is not None:
        return CheckItem(ISOLATION, False, f"{doing}: {played.failure or played.entry}")
    together, together_again = played.episodes
    item = isolation_item(first, together, together_again, isolated, _SANDBOXED)
    if item.ok:
        return dataclasses.replace(item, detail=item.detail + " (both sandboxed)")
    return item


# ------------------------------------------------------------------------------ trusted


def trusted_items(
    folder: Path,
    manifest: SubmissionManifest,
    first: EpisodeSpec,
    second: EpisodeSpec | None,
    decision_timeout: float,
) -> list[CheckItem]:
    """Items 3 to 6 with the team in one unsandboxed child process; the isolated run in the
    sandbox, or where none can be built, in a forked process per robot."""
    specs = (first, first) if second is None else (first, first, second, second)
    problem = sandbox_problem()
    job = Job(
        folder.resolve(),
        manifest.entry_point,
        specs,
        decision_timeout,
        fork_isolated=problem is not None,
    )
    played = play_in_child(job, sandboxed=False)
    if not played.loaded or played.entry is not None:
        where = f"{folder / MANIFEST_NAME}: field 'entry_point' ({manifest.entry_point!r})"
        detail = played.entry or f"{where}: loading it, {played.failure}"
        return [CheckItem(ENTRY_POINT, False, detail)]
    entry = CheckItem(ENTRY_POINT, True, f"{manifest.entry_point} imports and is callable")
    if played.failure is not None:
        return [entry, CheckItem(EPISODE, False, f"{first.label}: {played.failure}")]
    a, a_again, *rest = played.episodes
    b, b_again = rest if rest else (None, None)
    if problem is None:
        with IsolatedRunner(folder, manifest.entry_point, decision_timeout) as runner:
            isolated = runner.run(first)
        how = _SANDBOXED
    else:
        assert played.isolated is not None
        isolated = played.isolated
        how = "each policy in a process of its own (unsandboxed: no sandbox can be built here)"
    pairs: list[Pair] = [(first, a, a_again), (second, b, b_again)]
    return [
        entry,
        episode_item(first, a),
        isolation_item(first, a, a_again, isolated, how),
        determinism_item(pairs),
    ]
