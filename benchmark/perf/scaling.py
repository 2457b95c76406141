"""How each classic baseline's cost grows with map size: team-steps per second on fresh cluttered
maps of side 20, 50, 100 and 200, every episode cut at a step budget, as a table (CSV, JSON) and a
log-log figure (PNG).

``mre-bench perf --scaling`` writes them; ``docs/speed.md`` shows the figures measured. Every
baseline plays the same episode per size, on a map that depends only on the seed and the size.
"""

from __future__ import annotations

import csv
import json
import os
import platform
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from benchmark.api.protocol import USAR_CONDITIONS
from benchmark.harness.submission import load_submission, read_manifest
from benchmark.numerics import cpu_name
from benchmark.perf.simulator import cluttered_specs, measure
from benchmark.sim.episode import EpisodeSpec

SIZES: tuple[int, ...] = (20, 50, 100, 200)
STEP_BUDGET = 800
"""Team-steps after which an episode is cut (its ``t_max``): planning, the slowest baseline,
then takes about a minute at 200x200 on a 2-core 2.0 GHz Xeon, its warm-up play included."""
SEED = 20261214
CONDITION = USAR_CONDITIONS[1]
"""The condition :func:`~benchmark.perf.simulator.cluttered_specs` plays (comm-80)."""
SMALL_SIDE = 50
SMALL_REPEATS = 5
"""Maps up to this side take milliseconds per pass for most baselines (planning: seconds at
50x50): the median of five steadies them. Larger ones are timed once, after
:func:`~benchmark.perf.simulator.measure`'s warm-up play, as every size is."""


@dataclass(frozen=True)
class ScalingPoint:
    baseline: str
    side: int
    team_steps: int
    """Team-steps of one pass: the budget, or fewer where the team explored the map sooner."""
    seconds: float
    """Median wall time of one pass over ``repeats`` passes."""
    repeats: int

    @property
    def per_second(self) -> float:
        return self.team_steps / self.seconds

    @property
    def ms_per_step(self) -> float:
        return 1000.0 * self.seconds / self.team_steps


def classic_baselines(baselines_root: Path) -> list[Path]:
    """Every bundled baseline that learns nothing (``trained = false``), in name order."""
    folders = sorted(p for p in baselines_root.iterdir() if (p / "submission.toml").is_file())
    return [p for p in folders if not read_manifest(p).trained]


def scaling_spec(side: int, steps: int, seed: int = SEED) -> EpisodeSpec:
    """The episode played at ``side``: a fresh side x side clutter map (usar-v1's clutter), the
    top-left start, cut at ``steps`` team-steps. The map is drawn from ``(seed, side)`` alone, so
    it stays the same whichever other sizes are measured."""
    rng = np.random.default_rng([seed, side])
    return cluttered_specs(side, 1, rng, t_max=steps, seed=seed)[0]


def repeats_for(side: int) -> int:
    return SMALL_REPEATS if side <= SMALL_SIDE else 1


def measure_scaling(
    folders: Sequence[Path],
    sizes: Sequence[int] = SIZES,
    steps: int = STEP_BUDGET,
    seed: int = SEED,
    progress: Callable[[ScalingPoint], None] | None = None,
) -> list[ScalingPoint]:
    """One point per (baseline, size), baselines in the order given, each loaded in this process
    (trusted code only); ``progress`` is told each point as it is measured."""
    specs = {side: scaling_spec(side, steps, seed) for side in sizes}
    points = []
    for folder in folders:
        sub = load_submission(folder)
        for side in sizes:
            rate = measure(f"{sub.manifest.name} {side}x{side}", sub.factory, [specs[side]],
                           repeats_for(side))  # fmt: skip
            point = ScalingPoint(
                sub.manifest.name, side, rate.team_steps, rate.seconds, repeats_for(side)
            )
            points.append(point)
            if progress is not None:
                progress(point)
    return points


def growth_exponent(points: Sequence[ScalingPoint]) -> float:
    """The least-squares slope of log(seconds per team-step) against log(map side): cost per
    team-step grows as side**k. Needs points at two sizes at least."""
    sides = {p.side for p in points}
    if len(sides) < 2:
        raise ValueError(f"a growth exponent needs two map sizes at least, got {sorted(sides)}")
    x = np.log([p.side for p in points])
    y = np.log([p.seconds / p.team_steps for p in points])
    return float(np.polyfit(x, y, 1)[0])


def by_baseline(points: Sequence[ScalingPoint]) -> dict[str, list[ScalingPoint]]:
    groups: dict[str, list[ScalingPoint]] = {}
    for p in points:
        groups.setdefault(p.baseline, []).append(p)
    return groups


def machine() -> dict[str, object]:
    """What the figures were measured on, as far as Python can tell."""
    return {
        "platform": platform.platform(),
        "processor": cpu_name(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
    }


CSV_COLUMNS = ("baseline", "side", "team_steps", "seconds", "repeats", "team_steps_per_s",
               "ms_per_team_step")  # fmt: skip


def write_table(points: Sequence[ScalingPoint], steps: int, seed: int, out: Path) -> list[Path]:
    """``scaling.csv`` (one row per point) and ``scaling.json`` (the points, each baseline's
    growth exponent, the budget, seed, condition and machine) in ``out``; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    csv_path, json_path = out / "scaling.csv", out / "scaling.json"
    with csv_path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(CSV_COLUMNS)
        for p in points:
            writer.writerow([p.baseline, p.side, p.team_steps, f"{p.seconds:.6f}", p.repeats,
                             f"{p.per_second:.1f}", f"{p.ms_per_step:.4f}"])  # fmt: skip
    groups = by_baseline(points)
    document = {
        "step_budget": steps,
        "seed": seed,
        "condition": CONDITION.name,
        "map": "cluttered (usar-v1's clutter, 30-40 %), top-left start, one episode per size",
        "machine": machine(),
        "growth_exponent": {
            name: growth_exponent(group) if len({p.side for p in group}) > 1 else None
            for name, group in groups.items()
        },
        "points": [asdict(p) | {"team_steps_per_s": p.per_second} for p in points],
    }
    json_path.write_text(json.dumps(document, indent=2) + "\n")
    return [csv_path, json_path]


def plot_scaling(points: Sequence[ScalingPoint], steps: int, path: Path) -> None:
    """Milliseconds per team-step against map side, log-log, one line per baseline (its
    leaderboard colour, marker and line style; its growth exponent in the legend)."""
    from matplotlib.ticker import FuncFormatter

    from benchmark.leaderboard.plot_style import stable_style
    from benchmark.render.style import WIDTH_IN, chart_style, figure

    groups = by_baseline(points)
    sides = sorted({p.side for p in points})
    with chart_style():
        fig = figure(WIDTH_IN, 4.2)
        ax = fig.subplots()
        for name, group in groups.items():
            style = stable_style(name)
            slope = f", k = {growth_exponent(group):.2f}" if len(sides) > 1 else ""
            ax.plot([p.side for p in group], [p.ms_per_step for p in group], color=style.colour,
                    marker=style.marker, linestyle=style.linestyle, lw=1.4, ms=5,
                    label=f"{name}{slope}")  # fmt: skip
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(sides, [f"{s}x{s}" for s in sides])
        ax.minorticks_off()
        ax.grid(True, which="major", axis="both")
        ax.set_xlabel("map (cluttered, side x side cells)")
        ax.set_ylabel("ms per team-step (log)")
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.set_title(
            f"cost per team-step by map size (first {steps} team-steps of one episode)\n"
            "k: cost per team-step grows as side^k"
        )
        fig.legend(loc="outside right upper")
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, format="png", dpi=150, metadata={})


def write_scaling(points: Sequence[ScalingPoint], steps: int, seed: int, out: Path) -> list[Path]:
    """The table and the figure (``scaling.png``) in ``out``; returns every path written."""
    paths = write_table(points, steps, seed, out)
    plot_scaling(points, steps, out / "scaling.png")
    return [*paths, out / "scaling.png"]
