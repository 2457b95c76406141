"""How planning's ``FORGET`` was chosen, measured on training episodes only.

``python -m benchmark.perf.forget_timing [--out FILE]`` plays the planning baseline in this
process with every candidate cutoff (a teammate out of contact for more steps no longer repels;
"none": it always repels) on the training sample its other parameters were tuned on: every 10th
usar-v1 training episode (480) and every 8th floorplan-v1 one (375). Per track and cutoff it
prints the mean steps and the CPU seconds of the episodes. The candidates are interleaved
episode by episode, so a change of the machine's load during the run falls on all of them alike.
No test map is played.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import cast

from benchmark import PACKAGE_ROOT
from benchmark.api.policy import PolicyFactory
from benchmark.dataset import load_dataset
from benchmark.harness.submission import load_factory
from benchmark.sim.episode import run_episode
from benchmark.sim.metrics import episode_metrics

CANDIDATES: dict[str, int] = {"none": 10**9, "5": 5, "10": 10, "20": 20, "30": 30}
"""Cutoff label -> steps out of contact after which a teammate no longer repels."""
SAMPLES: dict[str, int] = {"usar-v1": 10, "floorplan-v1": 8}
"""Track -> every how many-th training episode is played (the sample the steps were tuned on)."""
PLANNING = PACKAGE_ROOT / "baselines" / "planning"


def time_track(dataset: str, every: int) -> dict[str, dict[str, float]]:
    """Cutoff label -> mean steps, CPU seconds and episodes on ``dataset``'s training sample."""
    # The factory of factories is not a policy factory: its type says what it is.
    make_with = cast(
        Callable[..., PolicyFactory], load_factory(PLANNING, "policy:make_policy_with")
    )
    factories = {label: make_with(forget=steps) for label, steps in CANDIDATES.items()}
    ds = load_dataset(dataset)
    keys = ds.episode_keys("train")[::every]
    run_episode(factories["10"], ds.episode(keys[0]))  # loads the compiled kernels
    cpu = dict.fromkeys(CANDIDATES, 0.0)
    steps = dict.fromkeys(CANDIDATES, 0.0)
    for key in keys:
        spec = ds.episode(key)
        for label, factory in factories.items():
            start = time.process_time()
            result = run_episode(factory, spec)
            cpu[label] += time.process_time() - start
            if result.error is not None:
                raise RuntimeError(f"planning, FORGET {label}, on {key}: {result.error}")
            steps[label] += episode_metrics(result.trajectory, ds.rules).steps
    return {
        label: {"mean_steps": steps[label] / len(keys), "cpu_s": cpu[label],
                "episodes": len(keys)}
        for label in CANDIDATES
    }  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="also write the figures as JSON here")
    args = parser.parse_args(argv)
    figures = {}
    for dataset, every in SAMPLES.items():
        figures[dataset] = time_track(dataset, every)
        for label, row in figures[dataset].items():
            print(f"{dataset} FORGET {label:>4}: {row['mean_steps']:.2f} mean steps, "
                  f"{row['cpu_s']:.1f} CPU s over {row['episodes']} training episodes",
                  flush=True)  # fmt: skip
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(figures, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
