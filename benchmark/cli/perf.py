"""``mre-bench perf``: the simulator's speed in team-steps per second, and the runner's figures."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.table import Table

from benchmark import PACKAGE_ROOT
from benchmark.cli.console import fail, stdout

if TYPE_CHECKING:
    from benchmark.api.policy import PolicyFactory
    from benchmark.dataset import Dataset


def perf_command(
    dataset: Annotated[str, typer.Option(help="Dataset whose test maps are timed.")] = "usar-v1",
    quick: Annotated[
        bool, typer.Option(help="Fewer episodes (a smoke test, not a figure).")
    ] = False,
    scaling: Annotated[
        bool,
        typer.Option(
            help="Instead: every classic baseline's cost by map size (20, 50, 100, 200), as a "
            "table (CSV, JSON) and a log-log figure (PNG) in --out (docs/speed.md)."
        ),
    ] = False,
    out: Annotated[
        Path | None,
        typer.Option(help="With --scaling: folder of the files (default: out/perf-scaling)."),
    ] = None,
    steps: Annotated[
        int | None,
        typer.Option(min=1, help="With --scaling: team-steps after which an episode is cut."),
    ] = None,
    env: Annotated[
        bool,
        typer.Option(
            "--env",
            help="Instead: the training environments' speed, the ParallelEnv in every format "
            "beside the batched env (1 and 2 threads), its SB3 and TorchRL wrappers and VMAS "
            "(docs/env.md, 'Speed').",
        ),
    ] = False,
    sandboxed: Annotated[
        Path | None,
        typer.Option(
            help="Instead: this submission's cost per episode sandboxed (as `pr-check` replays "
            "it) beside in process, on each of --tracks, and the full replay's expected time "
            "(docs/speed.md). Runs the code in process too: your own code only.",
        ),
    ] = None,
    tracks: Annotated[
        str, typer.Option(help="With --sandboxed: comma-separated datasets.")
    ] = "usar-v1,floorplan-v1",
    episodes: Annotated[
        int, typer.Option(min=1, help="With --sandboxed: episodes per track, spread out.")
    ] = 40,
    workers: Annotated[
        int | None,
        typer.Option(min=1, help="With --sandboxed: replay processes (default: one per core)."),
    ] = None,
) -> None:
    """Measure the simulator's speed and print team-steps per second."""
    # Why this is long: one typer option per measurement's setting; the body only dispatches.
    if sandboxed is not None:
        _sandboxed_table(sandboxed, tracks.split(","), episodes, workers)
        return
    if env:
        stdout.print(_env_table(quick))
        return
    if scaling:
        _scaling(out or PACKAGE_ROOT / "out" / "perf-scaling", steps, quick)
        return
    from benchmark.dataset import DatasetError, load_dataset
    from benchmark.harness.submission import SubmissionError, load_submission

    try:
        ds = load_dataset(dataset)
        root = PACKAGE_ROOT
        walk = load_submission(root / "baselines" / "random_walk").factory
        nf = load_submission(root / "baselines" / "nearest_frontier").factory
    except (SubmissionError, DatasetError) as exc:
        raise fail(str(exc)) from None
    stdout.print(_rates_table(ds, walk, nf, quick))
    _print_startup()
    if not quick:
        _print_protocol_figures(ds, dataset)


def _rates_table(ds: Dataset, walk: PolicyFactory, nf: PolicyFactory, quick: bool) -> Table:
    """Team-steps per second of random walk and nearest frontier on the test maps, then of nearest
    frontier on cluttered maps of growing size."""
    import numpy as np

    from benchmark.perf import simulator as perf

    keys = ds.episode_keys("test")
    specs = [ds.episode(k) for k in (keys[::12] if quick else keys)]
    rng = np.random.default_rng(20261214)
    table = Table(title="mre-bench perf (single process)")
    for column in ("measure", "episodes", "team-steps", "seconds", "team-steps/s"):
        table.add_column(column, justify="right" if column != "measure" else "left")

    def row(rate: perf.Rate) -> None:
        table.add_row(
            rate.label, str(rate.episodes), str(rate.team_steps), f"{rate.seconds:.2f}",
            f"{rate.per_second:,.0f}",
        )  # fmt: skip

    # Random walk never completes (T_max steps every episode): a sixth of the episodes, spread
    # over every map, condition and start, is enough for a stable figure.
    row(perf.measure(f"random walk, {ds.manifest.id} test", walk, specs[::6]))
    row(perf.measure(f"nearest frontier, {ds.manifest.id} test", nf, specs))
    for size in (20, 50, 100, 200):
        n_maps = 1 if quick or size >= 100 else 2
        sized = perf.cluttered_specs(size, n_maps, rng, t_max=max(300, 4 * size * size), seed=7)
        row(
            perf.measure(f"nearest frontier, {size}x{size} clutter", nf, sized[: 2 if quick else 4])
        )
    from benchmark.perf.learned import dme_drl_rate

    row(dme_drl_rate(PACKAGE_ROOT / "baselines" / "dme_drl", quick))
    from benchmark.perf.environment import env_rates, format_rates

    env, world = env_rates(quick)
    row(env)
    row(world)
    for rate in format_rates(quick):  # every observation and action format (docs/env.md)
        row(rate)
    table.caption = (
        f"ExplorationEnv: {env.per_second / world.per_second:.0%} of the bare simulator's "
        "team-steps/s on the same episodes and moves"
    )
    return table


def _sandboxed_table(folder: Path, tracks: list[str], episodes: int, workers: int | None) -> None:
    """Per-episode cost sandboxed and in process, per track, and the full replays' estimate."""
    import os

    from benchmark.dataset import DatasetError
    from benchmark.harness.sandbox import SandboxUnavailable
    from benchmark.harness.submission import SubmissionError
    from benchmark.perf.sandboxed import episode_cost

    n = workers or os.cpu_count() or 1
    table = Table(title=f"mre-bench perf --sandboxed {folder}: seconds per episode")
    for column in ("track", "sample", "in process", "CPU", "sandboxed", "CPU", "start",
                   f"{n} workers", "replay"):  # fmt: skip
        table.add_column(column, justify="left" if column == "track" else "right", no_wrap=True)
    total = 0.0
    try:
        for track in tracks:
            c = episode_cost(folder, track.strip(), episodes, n)
            total += c.protocol_estimate
            table.add_row(
                c.dataset, str(c.episodes), f"{c.in_process:.3f}", f"{c.in_process_cpu:.3f}",
                f"{c.sandboxed:.3f}", f"{c.sandboxed_cpu:.3f}", f"{c.start:.1f}",
                f"{c.on_workers:.3f}", f"{c.protocol_estimate / 60:.1f} min",
            )  # fmt: skip
    except (SubmissionError, DatasetError, SandboxUnavailable) as exc:
        raise fail(str(exc)) from None
    table.caption = (
        "CPU: of this process (and, sandboxed, of every sandboxed one); start: a runner's "
        "sandboxes (once per worker and record); replay: the full protocol's on "
        f"{n} workers, estimated. Load average {os.getloadavg()[0]:.1f} on "
        f"{os.cpu_count()} cores; every track's replay: about {total / 60:.1f} min, plus the "
        "conformance check"
    )
    narrow = stdout.width
    if not stdout.is_terminal:
        stdout.width = max(narrow, 130)  # a log or a pipe is as wide as the table
    try:
        stdout.print(table)
    finally:
        stdout.width = narrow


def _env_table(quick: bool) -> Table:
    """Team-steps per second of every training environment, measured in this one run."""
    from benchmark.perf.batched import batched_rates
    from benchmark.perf.collectors import collector_rates
    from benchmark.perf.environment import format_rates
    from benchmark.perf.vector import vector_rates

    table = Table(title="mre-bench perf --env (team-steps/s, usar-v1 training draws)")
    for column in ("measure", "team-steps", "seconds", "team-steps/s"):
        table.add_column(column, justify="right" if column != "measure" else "left")
    groups = (format_rates(quick), batched_rates(quick), vector_rates(quick),
              collector_rates(quick))  # fmt: skip
    for rate in (rate for group in groups for rate in group):
        table.add_row(rate.label, str(rate.team_steps), f"{rate.seconds:.2f}",
                      f"{rate.per_second:,.0f}")  # fmt: skip
    table.caption = "random actions; the batched env's targets: 50,000 (moves), 20,000 (directions)"
    return table


def _print_startup(runs: int = 5) -> None:
    """Start-up: fresh processes that print the help, or stop at a bad argument."""
    from benchmark.perf import simulator as perf

    help_, error = perf.startup_seconds(PACKAGE_ROOT, runs)
    stdout.print(
        f"start-up, median of {runs} fresh processes: mre-bench --help {help_:.2f} s, "
        f"an argument error (run --limit 0) {error:.2f} s"
    )


def _print_protocol_figures(ds: Dataset, dataset: str) -> None:
    """The runner's overhead and speed-up, and the full protocol in a fresh process."""
    from benchmark.perf import simulator as perf

    root = PACKAGE_ROOT
    figures = perf.runner_figures(root / "baselines" / "nearest_frontier", dataset)
    stdout.print(
        f"runner, full {ds.manifest.id} test protocol of nearest frontier: bare episodes "
        f"{figures.bare:.2f} s, the runner around them {figures.runner:.2f} s (overhead "
        f"{figures.overhead:+.1%}, interleaved); runner alone with 1 worker "
        f"{figures.one_worker:.2f} s, with 2 workers {figures.two_workers:.2f} s "
        f"(speedup {figures.speedup:.2f}x)"
    )
    seconds = perf.end_to_end_seconds(
        [
            "-m",
            "benchmark.perf.simulator",
            "protocol",
            str(root / "baselines" / "nearest_frontier"),
            dataset,
        ],
        cwd=root,
    )
    stdout.print(
        f"full {ds.manifest.id} test protocol ({ds.n_episodes('test')} episodes) of nearest "
        f"frontier, fresh process, start-up included: {seconds:.2f} s"
    )


def _scaling(out: Path, steps: int | None, quick: bool) -> None:
    """Each classic baseline on cluttered maps of growing size: a line per point as it is
    measured, then a table of team-steps per second with each baseline's growth exponent."""
    from benchmark.harness.submission import SubmissionError
    from benchmark.perf import scaling as sc

    sizes = sc.SIZES[:2] if quick else sc.SIZES
    budget = steps or (20 if quick else sc.STEP_BUDGET)
    try:
        folders = sc.classic_baselines(PACKAGE_ROOT / "baselines")
        points = sc.measure_scaling(
            folders, sizes, budget, progress=lambda p: stdout.print(
                f"{p.baseline} {p.side}x{p.side}: {p.team_steps} team-steps in "
                f"{p.seconds:.2f} s, {p.per_second:,.0f} team-steps/s"
            ),
        )  # fmt: skip
    except SubmissionError as exc:
        raise fail(str(exc)) from None
    table = Table(title=f"team-steps per second by map size (first {budget} team-steps)")
    for column in ("baseline", *(f"{s}x{s}" for s in sizes), "k (cost ~ side^k)"):
        table.add_column(column, justify="left" if column == "baseline" else "right")
    for name, group in sc.by_baseline(points).items():
        k = sc.growth_exponent(group)
        table.add_row(name, *(f"{p.per_second:,.0f}" for p in group), f"{k:.2f}")
    stdout.print(table)
    for path in sc.write_scaling(points, budget, sc.SEED, out):
        stdout.print(f"wrote {path}")
