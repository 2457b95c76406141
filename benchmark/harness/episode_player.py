"""Playing one episode into its sealed record line: :class:`EpisodePlayer`, which every executor
(in process, worker pool, Ray) and the verifier use."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

from benchmark.api.policy import PolicyFactory
from benchmark.dataset import Dataset, load_dataset
from benchmark.harness.records import CompactTrajectory, EpisodeLine, RunOptions
from benchmark.harness.run_plan import line_key
from benchmark.harness.submission import digest_files, load_factory
from benchmark.harness.warm_up import has_own_kernels, python_code, warm_up_in_process
from benchmark.sim.episode import EpisodeResult, EpisodeSpec, run_episode
from benchmark.sim.metrics import episode_metrics
from benchmark.sim.schedule import EpisodeKey
from benchmark.sim.watchdog import DecisionTimer


def record_episode(ds: Dataset, key: EpisodeKey, result: EpisodeResult) -> EpisodeLine:
    split, map_index, condition, start, replicate = line_key(ds, key)
    traj = result.trajectory
    # Built from values this code made itself, so pydantic's validation is skipped here; every
    # reader validates the line in full (records.parse_line).
    return EpisodeLine.model_construct(
        split=split,
        map=map_index,
        condition=condition,
        start=start,
        replicate=replicate,
        error=result.error,
        metrics=episode_metrics(traj, ds.rules),
        trajectory=CompactTrajectory.model_construct(None, **traj.to_compact()),
        trajectory_sha256=traj.digest(),
        checksum="",
    )


def with_training_run(factory: PolicyFactory, training_run: int | None) -> PolicyFactory:
    """The factory, its robots told which training run plays. The training run is the method's,
    not the episode's, so the harness adds it here rather than the simulator's episode spec."""
    if training_run is None:
        return factory
    return lambda ctx: factory(dataclasses.replace(ctx, training_run=training_run))


Played = tuple[str, float, float | None, bool, str]
"""An episode's record line, wall seconds, CPU seconds (in process: this worker's, simulator and
policy; None isolated, where the policies' CPU is spent in their sandboxes), whether it failed,
and what its policies printed (isolated runs; empty in process, where output goes where the
policy sends it)."""


class EpisodePlayer:
    """Plays episodes of one submission on one dataset, as the options say (in-process or
    isolated); one per worker process, reused for every episode it is given."""

    def __init__(
        self, folder: Path, entry_point: str, dataset: str | Dataset, options: RunOptions
    ) -> None:
        self.ds = dataset if isinstance(dataset, Dataset) else load_dataset(dataset)
        self.options = options
        self.folder, self.entry_point = folder, entry_point
        self._isolated: Any = None
        self._factory: Any = None
        self._timer: DecisionTimer | None = None

    def play(self, key: EpisodeKey) -> Played:
        """The sealed record line of one episode, its wall and CPU time, whether it failed, and
        what its policies printed."""
        spec = self.ds.episode(key)
        began, cpu = time.perf_counter(), time.process_time()
        result = self._run(spec)
        wall, cpu = time.perf_counter() - began, time.process_time() - cpu
        line = record_episode(self.ds, key, result).to_line()
        in_process = not self.options.isolated
        return line, wall, cpu if in_process else None, result.error is not None, self._printed(key)

    def _printed(self, key: EpisodeKey) -> str:
        if self._isolated is None:
            return ""
        where = "/".join(map(str, line_key(self.ds, key)))
        return "".join(
            f"=== {where}, robot {robot} ===\n{text.rstrip(chr(10))}\n"
            for robot, text in sorted(self._isolated.outputs.items())
            if text
        )

    def _run(self, spec: EpisodeSpec) -> EpisodeResult:
        if self.options.isolated:
            if self._isolated is None:
                from benchmark.harness.isolation import IsolatedRunner

                memory = None if self.options.memory_mb is None else self.options.memory_mb << 20
                self._isolated = IsolatedRunner(
                    self.folder,
                    self.entry_point,
                    self.options.decision_timeout,
                    memory,
                    setup_timeout=self.options.setup_timeout,
                    training_run=self.options.training_run,
                )
            return self._isolated.run(spec)
        if self._factory is None:
            self._factory = with_training_run(
                load_factory(self.folder, self.entry_point), self.options.training_run
            )
            if has_own_kernels(python_code(self.folder, digest_files(self.folder))):
                warm_up_in_process(self._factory, spec, self.options.setup_timeout)
            self._timer = DecisionTimer(self.options.decision_timeout).__enter__()
        return run_episode(self._factory, spec, timer=self._timer)

    def close(self) -> None:
        if self._isolated is not None:
            self._isolated.close()
        if self._timer is not None:
            self._timer.__exit__(None, None, None)
