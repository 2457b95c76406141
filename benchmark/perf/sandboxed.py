"""What a sandboxed episode costs beside the same episode in process (``mre-bench perf
--sandboxed PATH``), and so how long the pull-request check's replay of a full protocol takes.

On a spread sample of a track's test episodes (every k-th in canonical order, so every
condition and map is in it): the episodes in process (trusted code: the measure runs the
submission in this process too), then in one isolated runner as a replay plays them (the
runner's sandboxes started once, timed apart, then reused episode after episode), with the CPU
time of this process and of every sandboxed process (read from ``/proc``: on a shared machine
the CPU time says what the episodes cost, the wall time what the machine gave them); then the
same sample on ``workers`` processes through the very executor the replay uses
(:func:`benchmark.harness.executors.play_all`), start-up included. The full protocol's replay
is estimated from the last: its episodes at that rate plus one start-up.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

from benchmark.dataset import load_dataset
from benchmark.harness.executors import play_all
from benchmark.harness.isolation import IsolatedRunner
from benchmark.harness.run_plan import default_options, select_keys
from benchmark.harness.submission import load_factory, read_manifest
from benchmark.sim.episode import run_episode
from benchmark.sim.watchdog import DecisionTimer


@dataclass(frozen=True)
class EpisodeCost:
    """Seconds per episode of one submission on one track's sample, and around it."""

    dataset: str
    episodes: int
    """Episodes of the sample."""
    protocol: int
    """Episodes of the track's full test protocol."""
    in_process: float
    """Wall seconds per episode, the team in this process."""
    in_process_cpu: float
    """CPU seconds per episode of that run."""
    sandboxed: float
    """Wall seconds per episode, one isolated runner, its sandboxes already started."""
    sandboxed_cpu: float
    """CPU seconds per episode of that run: this process and every sandboxed process."""
    start: float
    """Wall seconds the runner took to start its sandboxes (once per worker and record)."""
    workers: int
    on_workers: float
    """Wall seconds per episode of the sample replayed on ``workers`` processes at once (each
    worker's episode wall time over the workers; its slowest, the workers' first, left out)."""

    @property
    def protocol_estimate(self) -> float:
        """Wall seconds to replay the full protocol on ``workers`` processes."""
        return self.start + self.on_workers * self.protocol


def _tick() -> float:
    return 1.0 / os.sysconf("SC_CLK_TCK")


def sandbox_cpu_seconds(root: int | None = None) -> float:
    """CPU seconds of every live process below ``root`` (default: this one), with what each
    has reaped (an episode's processes are reaped by their sandbox's policy host). Linux."""
    root = os.getpid() if root is None else root
    parent: dict[int, int] = {}
    spent: dict[int, float] = {}
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            text = Path("/proc", name, "stat").read_text()
        except OSError:
            continue
        fields = text[text.rindex(")") + 2 :].split()
        parent[int(name)] = int(fields[1])
        spent[int(name)] = sum(int(x) for x in fields[11:15]) * _tick()

    def below(pid: int) -> bool:
        while pid in parent and pid > 1:
            pid = parent[pid]
            if pid == root:
                return True
        return False

    return sum(seconds for pid, seconds in spent.items() if below(pid))


def episode_cost(folder: Path, dataset: str, episodes: int, workers: int) -> EpisodeCost:
    """Measure :class:`EpisodeCost` of the submission ``folder`` on ``episodes`` of
    ``dataset``'s test protocol. Runs the submission in this process: trusted code only."""
    ds = load_dataset(dataset)
    options = default_options(ds)
    keys = select_keys(ds, options)
    sample = keys[:: max(1, len(keys) // episodes)][:episodes]
    entry = read_manifest(folder).entry_point
    factory = load_factory(folder, entry)
    with DecisionTimer(options.decision_timeout) as timer:
        run_episode(factory, ds.episode(sample[0]), timer=timer)  # compile, load caches
        began, own = time.perf_counter(), time.process_time()
        for key in sample:
            run_episode(factory, ds.episode(key), timer=timer)
        in_process = (time.perf_counter() - began) / len(sample)
        in_process_cpu = (time.process_time() - own) / len(sample)
    with IsolatedRunner(folder, entry, options.decision_timeout) as runner:
        began = time.perf_counter()
        runner.run(ds.episode(sample[0]))  # the sandboxes start here
        start = time.perf_counter() - began
        cpu, began, own = sandbox_cpu_seconds(), time.perf_counter(), time.process_time()
        for key in sample:
            runner.run(ds.episode(key))
        sandboxed = (time.perf_counter() - began) / len(sample)
        spent = sandbox_cpu_seconds() - cpu + time.process_time() - own
    isolated = options.model_copy(update={"isolated": True})
    args = (str(folder), entry, ds.id, isolated.model_dump_json())
    # Each worker plays its episodes one after another: the rate of the whole is the workers'
    # number over an episode's mean wall time there (start-up apart, which the first holds).
    walls = sorted(played[1] for _, played in play_all("local", args, sample, workers, ds, None))
    steady = walls[:-workers] if len(walls) > workers else walls
    on_workers = sum(steady) / len(steady) / workers
    return EpisodeCost(ds.id, len(sample), len(keys), in_process, in_process_cpu, sandboxed,
                       spent / len(sample), start, workers, on_workers)  # fmt: skip
