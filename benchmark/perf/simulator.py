"""``mre-bench perf``: the simulator's speed, measured and printed as numbers.

Figures are single-process team-steps per second (one team-step: every robot observes, decides,
moves, scans and exchanges once), with the policy in the loop.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.api.geometry import sight_table
from benchmark.api.policy import PolicyFactory
from benchmark.api.protocol import START_CORNERS, USAR_CONDITIONS, Rules, corner_starts
from benchmark.sim.episode import EpisodeSpec, run_episode
from benchmark.sim.maps import generate_cluttered
from benchmark.sim.schedule import EpisodeKey


@dataclass(frozen=True)
class Rate:
    label: str
    episodes: int
    team_steps: int
    seconds: float
    """Median wall time of one pass over the episodes."""

    @property
    def per_second(self) -> float:
        return self.team_steps / self.seconds


def measure(label: str, factory: PolicyFactory, specs: list[EpisodeSpec], repeats: int = 3) -> Rate:
    """Play every spec ``repeats`` times and keep the median time (this machine's speed varies
    by a third from run to run); the first spec is played once beforehand to load compiled code."""
    run_episode(factory, specs[0])
    times = []
    for _ in range(repeats):
        steps = 0
        start = time.perf_counter()
        for spec in specs:
            steps += run_episode(factory, spec).trajectory.steps
        times.append(time.perf_counter() - start)
    return Rate(label, len(specs), steps, statistics.median(times))


def cluttered_specs(
    size: int, n_maps: int, rng: np.random.Generator, t_max: int, seed: int
) -> list[EpisodeSpec]:
    """Fresh usar-like maps of any size (same clutter as usar-v1), one episode per start corner."""
    rules = Rules(t_max=t_max)
    keep = [c for corner in START_CORNERS for c in corner_starts(size, size, corner)]
    specs = []
    for m in range(n_maps):
        grid, _, _ = generate_cluttered(rng, (size, size), (0.30, 0.40), keep, fill_enclaves=True)
        sight = sight_table(grid, rules.sensor_range)
        for s, corner in enumerate(START_CORNERS):
            key = EpisodeKey("test", m, 1, s, 0)
            specs.append(
                EpisodeSpec(
                    grid=grid,
                    starts=corner_starts(size, size, corner),
                    rules=rules,
                    condition=USAR_CONDITIONS[1],
                    schedule_seed=key.schedule_seed(seed),
                    policy_seeds=tuple(key.policy_seed(seed, i) for i in range(rules.n_robots)),
                    sight=sight,
                )
            )
    return specs


def end_to_end_seconds(argv: list[str], cwd: Path) -> float:
    """Wall time of a fresh interpreter running ``argv``, start-up and compiled code included."""
    start = time.perf_counter()
    subprocess.run([sys.executable, *argv], cwd=cwd, check=True, capture_output=True)
    return time.perf_counter() - start


def startup_seconds(cwd: Path, runs: int = 5) -> tuple[float, float]:
    """Median wall times of ``runs`` fresh ``mre-bench --help`` and ``mre-bench run <folder>
    --limit 0`` (an argument error, exit code 2) processes: what every command pays first."""
    help_ = [end_to_end_seconds(["-m", "benchmark", "--help"], cwd) for _ in range(runs)]
    bad = ["-m", "benchmark", "run", "baselines/nearest_frontier", "--limit", "0"]
    errors = []
    for _ in range(runs):
        start = time.perf_counter()
        code = subprocess.run([sys.executable, *bad], cwd=cwd, capture_output=True).returncode
        errors.append(time.perf_counter() - start)
        if code != 2:
            raise RuntimeError(f"{' '.join(bad)} exited {code}, not 2 (an argument error)")
    return statistics.median(help_), statistics.median(errors)


@dataclass(frozen=True)
class RunnerFigures:
    bare: float
    """Seconds of the bare episodes (play, then metrics) interleaved with the runner's pass."""
    runner: float
    """Seconds of ``run_submission`` with 1 worker (records, provenance, fsyncs), the bare
    episodes played inside it taken out."""
    one_worker: float
    """A pass of ``run_submission`` with 1 worker, on its own: of the (1 worker, 2 workers)
    pairs of passes run back to back, the pair of median speedup."""
    two_workers: float
    """The pass with 2 worker processes of that pair."""

    @property
    def overhead(self) -> float:
        return self.runner / self.bare - 1.0

    @property
    def speedup(self) -> float:
        return self.one_worker / self.two_workers


def runner_figures(submission: Path, dataset: str, repeats: int = 5) -> RunnerFigures:
    """The runner against a bare loop over the same episodes, all in this (warm) process.

    The overhead compares the two interleaved episode by episode: the runner's progress hook
    plays the bare episode of the key just recorded, timed apart and subtracted from the run.
    Both then see the same machine from one millisecond to the next, which separate passes do
    not (they differ by up to a fifth here, run to run). Median of ``repeats`` passes.
    """
    import tempfile

    from benchmark.dataset import load_dataset
    from benchmark.harness.runner import default_options, run_submission
    from benchmark.harness.submission import load_submission
    from benchmark.sim.metrics import episode_metrics

    factory = load_submission(submission).factory
    ds = load_dataset(dataset)
    options = default_options(ds)
    keys = ds.episode_keys("test")
    bare: list[float] = []
    runner: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:

        def timed_run(workers: int, name: str, hook: Any = None) -> float:
            start = time.perf_counter()
            run_submission(submission, options, Path(tmp) / name, workers=workers, progress=hook)
            return time.perf_counter() - start

        timed_run(1, "warm-up")
        for i in range(repeats):
            inside = 0.0

            def play_bare(done: int, total: int, failed: int) -> None:
                nonlocal inside
                start = time.perf_counter()
                result = run_episode(factory, ds.episode(keys[done - 1]))
                episode_metrics(result.trajectory, ds.rules)
                inside += time.perf_counter() - start

            total = timed_run(1, f"paired-{i}", play_bare)
            bare.append(inside)
            runner.append(total - inside)
        # One worker, then two, alternately: each pair sees the same machine, whose speed drifts
        # by up to a fifth within a minute. (After a pool has forked this process, its next
        # single-process run pays a minor page fault per page it writes: tens of milliseconds.)
        pairs_12 = [(timed_run(1, f"1-{i}"), timed_run(2, f"2-{i}")) for i in range(repeats)]
    pairs = sorted(zip(runner, bare, strict=True), key=lambda rb: rb[0] / rb[1])
    median_runner, median_bare = pairs[len(pairs) // 2]
    one, two = sorted(pairs_12, key=lambda p: p[0] / p[1])[len(pairs_12) // 2]
    return RunnerFigures(median_bare, median_runner, one, two)


def play_protocol(submission: Path, dataset: str, split: str = "test") -> int:
    """Every episode of a split, in order, in this process; returns the team-steps played."""
    from benchmark.dataset import load_dataset
    from benchmark.harness.submission import load_submission

    factory = load_submission(submission).factory
    ds = load_dataset(dataset)
    return sum(run_episode(factory, ds.episode(k)).trajectory.steps for k in ds.episode_keys(split))


if __name__ == "__main__" and len(sys.argv) == 4 and sys.argv[1] == "protocol":
    print(play_protocol(Path(sys.argv[2]), sys.argv[3]))
