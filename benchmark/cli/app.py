"""``mre-bench``: the command line, a thin layer over the library."""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from benchmark import PACKAGE_ROOT
from benchmark.api.protocol import START_CORNERS
from benchmark.cli.check import check_command
from benchmark.cli.dataset import app as dataset_app
from benchmark.cli.leaderboard import app as leaderboard_app
from benchmark.cli.train import compare_command, train_command
from benchmark.dataset import DatasetError, load_dataset
from benchmark.harness.submission import Submission, SubmissionError, load_submission
from benchmark.perf import simulator as perf
from benchmark.sim.schedule import EpisodeKey

app = typer.Typer(
    help="MRE-Bench: decentralized multi-robot exploration under frozen, seeded conditions.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
app.add_typer(dataset_app, name="dataset", help="List, inspect, verify and rebuild datasets.")
app.command(name="check")(check_command)
app.command(name="train")(train_command)
app.command(name="train-compare")(compare_command)
app.add_typer(leaderboard_app, name="leaderboard", help="Build the static leaderboard site.")
err = Console(stderr=True)
stdout = Console()


def fail(message: str) -> typer.Exit:
    err.print(f"[bold red]error:[/] {message}", highlight=False)
    return typer.Exit(2)


@app.command()
def episode(
    submission: Annotated[
        Path, typer.Argument(help="Submission folder, e.g. baselines/nearest_frontier.")
    ],
    dataset: Annotated[str, typer.Option(help="Dataset id or folder.")] = "usar-v1",
    split: Annotated[str, typer.Option(help="train or test.")] = "test",
    map_index: Annotated[int, typer.Option("--map", help="Map index within the split.")] = 0,
    condition: Annotated[str, typer.Option(help="Condition name, e.g. comm-80.")] = "comm-100",
    start: Annotated[
        str, typer.Option(help=f"Start corner: {', '.join(START_CORNERS)}.")
    ] = "top-left",
    replicate: Annotated[int, typer.Option(help="Failure-schedule replicate.")] = 0,
    png: Annotated[
        Path | None, typer.Option(help="Write a PNG of the team's paths and maps.")
    ] = None,
    gif: Annotated[Path | None, typer.Option(help="Write an animated GIF replay.")] = None,
    isolated: Annotated[bool, typer.Option(help="Run each policy in its own process.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the metrics as JSON.")] = False,
) -> None:
    """Play one episode of a dataset and print its metrics."""
    from benchmark.sim.metrics import episode_metrics, metrics_dict

    try:
        sub = load_submission(submission)
        ds = load_dataset(dataset)
        if split not in ("train", "test"):
            raise DatasetError(f"--split must be train or test, not {split!r}")
        if not 0 <= map_index < ds.split_size(split):
            raise DatasetError(
                f"--map {map_index} is out of range: {ds.manifest.id} {split} has maps "
                f"0..{ds.split_size(split) - 1}"
            )
        if start not in START_CORNERS:
            raise DatasetError(f"--start {start!r} is not one of {', '.join(START_CORNERS)}")
        if not 0 <= replicate < ds.manifest.replicates:
            raise DatasetError(f"--replicate must be in 0..{ds.manifest.replicates - 1}")
        key = EpisodeKey(
            split, map_index, ds.condition_index(condition), ds.start_index(start), replicate
        )
    except (SubmissionError, DatasetError) as exc:
        raise fail(str(exc)) from None
    spec = ds.episode(key)
    began = time.perf_counter()
    if isolated:
        from benchmark.harness.isolation import IsolatedRunner

        with IsolatedRunner(sub.root, sub.manifest.entry_point) as runner:
            result = runner.run(spec, record_maps=True)
    else:
        from benchmark.sim.episode import run_episode

        result = run_episode(sub.factory, spec, record_maps=True)
    wall = time.perf_counter() - began
    metrics = metrics_dict(episode_metrics(result.trajectory, spec.rules))
    metrics["trajectory_sha256"] = result.trajectory.digest()
    metrics["error"] = result.error
    if as_json:
        stdout.print_json(json.dumps(metrics))
    else:
        table = Table(title=f"{sub.manifest.name} on {ds.manifest.id} {split} map {map_index}, "
                      f"{condition}, {start}, replicate {replicate}")  # fmt: skip
        table.add_column("metric")
        table.add_column("value", justify="right")
        for name, value in metrics.items():
            if name != "coverage_curve":
                table.add_row(name, _fmt(value))
        table.add_row("wall time", f"{wall:.3f} s")
        stdout.print(table)
    if png is not None or gif is not None:
        from benchmark import render

        if png is not None:
            title = table_title(sub, key)
            render.save_episode_png(
                spec.grid, result.trajectory, png, title=title, local_maps=result.final_maps
            )
            stdout.print(f"wrote {png}")
        if gif is not None:
            render.save_episode_gif(
                spec.grid, result.trajectory, gif, known_frames=result.known_frames
            )
            stdout.print(f"wrote {gif}")
    if result.error:
        err.print(f"[bold red]episode failed:[/] {result.error}", highlight=False)
        raise typer.Exit(1)


def table_title(sub: Submission, key: EpisodeKey) -> str:
    return f"{sub.manifest.name}: {key.split} map {key.map_index}, start {START_CORNERS[key.start]}"


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, dict):
        return ", ".join(f"{k}: {v}" for k, v in value.items())
    if isinstance(value, list | tuple):
        return ", ".join(_fmt(v) for v in value)
    return str(value)


@app.command(name="perf")
def perf_command(
    dataset: Annotated[str, typer.Option(help="Dataset whose test maps are timed.")] = "usar-v1",
    quick: Annotated[
        bool, typer.Option(help="Fewer episodes (a smoke test, not a figure).")
    ] = False,
) -> None:
    """Measure the simulator's speed and print team-steps per second."""
    try:
        ds = load_dataset(dataset)
        root = PACKAGE_ROOT
        walk = load_submission(root / "baselines" / "random_walk").factory
        nf = load_submission(root / "baselines" / "nearest_frontier").factory
    except (SubmissionError, DatasetError) as exc:
        raise fail(str(exc)) from None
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
    stdout.print(table)
    if not quick:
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
            f"full {ds.manifest.id} test protocol ({len(keys)} episodes) of nearest frontier, "
            f"fresh process, start-up included: {seconds:.2f} s"
        )


def _csv(value: str | None, cast: Callable[[str], Any] = str) -> list[Any] | None:
    return None if value is None else [cast(v.strip()) for v in value.split(",") if v.strip()]


@app.command()
def run(
    submission: Annotated[
        Path, typer.Argument(help="Submission folder, e.g. baselines/nearest_frontier.")
    ],
    dataset: Annotated[str, typer.Option(help="Dataset id.")] = "usar-v1",
    split: Annotated[str, typer.Option(help="train or test.")] = "test",
    conditions: Annotated[
        str | None, typer.Option(help="Comma-separated condition names (default: all).")
    ] = None,
    starts: Annotated[
        str | None, typer.Option(help="Comma-separated start corners (default: all).")
    ] = None,
    replicates: Annotated[
        str | None, typer.Option(help="Comma-separated replicate numbers (default: all).")
    ] = None,
    maps: Annotated[
        str | None, typer.Option(help="Comma-separated map indices (default: all).")
    ] = None,
    limit: Annotated[
        int | None, typer.Option(help="Only the first N selected episodes: a quick try.")
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(help="Run folder (default: submissions/<name>/runs/<dataset>-<split>)."),
    ] = None,
    workers: Annotated[int, typer.Option(help="Local worker processes (default: all cores).")] = 0,
    executor: Annotated[str, typer.Option(help="local (a process pool) or ray.")] = "local",
    address: Annotated[
        str | None, typer.Option(help="Ray cluster address (default: a local Ray).")
    ] = None,
    isolated: Annotated[
        bool, typer.Option(help="Each policy in its own process (for untrusted code).")
    ] = False,
    decision_timeout: Annotated[float, typer.Option(help="Seconds one decision may take.")] = 10.0,
    memory_mb: Annotated[
        int | None, typer.Option(help="Memory limit per policy process (with --isolated).")
    ] = None,
) -> None:
    """Run a submission over a dataset's protocol into a resumable, verifiable run record."""
    from benchmark.cli.progress import progress_bar
    from benchmark.harness.records import RecordError
    from benchmark.harness.runner import RunError, default_options, run_submission
    from benchmark.harness.submission import read_manifest

    try:
        manifest = read_manifest(submission)
        ds = load_dataset(dataset)
        options = default_options(
            ds, split, conditions=_csv(conditions), starts=_csv(starts),
            replicates=_csv(replicates, int), maps=_csv(maps, int), limit=limit,
            isolated=isolated, decision_timeout=decision_timeout, memory_mb=memory_mb,
        )  # fmt: skip
        for name in options.conditions:
            ds.condition_index(name)
        for corner in options.starts:
            ds.start_index(corner)
    except (SubmissionError, DatasetError, ValueError) as exc:
        raise fail(str(exc)) from None
    folder = out or PACKAGE_ROOT / "submissions" / manifest.name / "runs" / f"{ds.id}-{split}"
    n_workers = workers or os.cpu_count() or 1
    bar = progress_bar(err, "{task.description}", "{task.fields[rate]} ep/s",
                       "failed {task.fields[failed]}")  # fmt: skip
    task = bar.add_task(manifest.name, total=None, rate="-", failed=0)
    began = time.monotonic()

    resumed_at = [0]

    def on_start(total: int, done: int) -> None:
        resumed_at[0] = done
        bar.start()  # only once the run is known to be valid: errors print without a bar
        bar.update(task, total=total, completed=done)
        if done:
            err.print(f"resuming {folder}: {done} of {total} episodes already recorded")

    def progress(done: int, total: int, failed: int) -> None:
        rate = (done - (bar.tasks[0].completed or 0) + 1) and done / max(
            time.monotonic() - began, 1e-9
        )
        bar.update(task, completed=done, failed=failed, rate=f"{rate:.1f}")

    try:
        summary = run_submission(
            submission, options, folder, workers=n_workers, executor=executor,
            address=address, progress=progress, on_start=on_start,
        )  # fmt: skip
    except (SubmissionError, DatasetError, RecordError, RunError) as exc:
        raise fail(str(exc)) from None
    finally:
        bar.stop()
    _print_run_table(folder)
    if summary.interrupted:
        err.print(
            f"interrupted: {summary.already_done + summary.ran} of {summary.total} episodes are "
            "recorded; run the same command again to finish", highlight=False,
        )  # fmt: skip
        raise typer.Exit(130)
    stdout.print(f"run record: {folder}")
    if summary.failed:
        err.print(f"[bold red]{summary.failed} episode(s) failed[/] (see the error field)")
        raise typer.Exit(1)


@app.command()
def verify(
    path: Annotated[
        Path, typer.Argument(help="A run folder, or a submission folder (all its runs).")
    ],
    sample: Annotated[int, typer.Option(help="Episodes to replay per run (seeded sample).")] = 20,
    all_episodes: Annotated[bool, typer.Option("--all", help="Replay every episode.")] = False,
    seed: Annotated[int, typer.Option(help="Seed of the sample.")] = 0,
    isolated: Annotated[
        bool | None,
        typer.Option(
            "--isolated/--in-process", help="Override how policies run (default: as recorded)."
        ),
    ] = None,
    submission: Annotated[
        Path | None, typer.Option(help="Submission folder, if not the recorded one.")
    ] = None,
) -> None:
    """Check a run record and replay its episodes; report every difference."""
    from rich.progress import Progress, TaskID

    from benchmark.harness.records import RecordError
    from benchmark.harness.verify import run_folders, verify_run

    try:
        folders = run_folders(path)
    except RecordError as exc:
        raise fail(str(exc)) from None
    bad = 0
    for folder in folders:
        try:
            with Progress(console=err, transient=True) as bar:
                task = bar.add_task(f"replaying {folder.name}", total=None)

                def advance(done: int, total: int, task: TaskID = task) -> None:
                    bar.update(task, completed=done, total=total)

                verdict = verify_run(
                    folder, None if all_episodes else sample, seed, isolated, submission, advance
                )
        except (RecordError, SubmissionError, DatasetError) as exc:
            err.print(f"[bold red]FAIL[/] {folder}: {exc}", highlight=False)
            bad += 1
            continue
        if verdict.ok:
            stdout.print(
                f"OK {folder}: record complete, {verdict.checked} episodes replayed identically"
            )
        else:
            bad += 1
            err.print(
                f"[bold red]FAIL[/] {folder}: {len(verdict.problems)} problem(s)", highlight=False
            )
            for problem in verdict.problems:
                err.print(f"  {problem}", highlight=False)
    if bad:
        raise typer.Exit(1)


@app.command()
def score(
    root: Annotated[
        Path, typer.Argument(help="Folder of submissions (each with runs/*), or one run.")
    ],
    out: Annotated[
        Path | None, typer.Option(help="Scores file (default: leaderboard/scores.json).")
    ] = None,
) -> None:
    """Validate every run record, score the complete ones, and write the scores file."""
    from benchmark.scoring.scores import SCORES_FILE, write_scores
    from benchmark.scoring.scores import score as score_records

    if not root.is_dir():
        raise fail(f"{root}: not a folder")
    with err.status("scoring") as status:
        scores = score_records(root, progress=lambda rel: status.update(f"reading {rel}"))
    target = out or PACKAGE_ROOT / "leaderboard" / SCORES_FILE
    write_scores(scores, target)
    _print_scores(scores)
    for refusal in scores.refused:
        err.print(f"[bold red]refused[/] {refusal.record}:", highlight=False)
        for reason in refusal.reasons:
            err.print(f"  {reason}", highlight=False)
    stdout.print(f"scores of {len(scores.entries)} record(s) written to {target}")
    if scores.refused:
        raise typer.Exit(1)


def _print_scores(scores: Any) -> None:
    by_name = {(e.name, e.dataset): e for e in scores.entries}
    for ranking in scores.rankings:
        table = Table(title=f"{ranking.dataset} {ranking.condition}: ranked by {ranking.metric} "
                      "(= : not distinguishable from the row above, 95 %)")  # fmt: skip
        table.add_column("rank", justify="right")
        table.add_column("method", overflow="fold", min_width=16)  # names are never cut
        for column in ("steps", "distance", "objective", "done", "Δsteps vs ref", "won"):
            table.add_column(column, justify="right")
        for row in ranking.rows:
            entry = by_name[row.name, ranking.dataset]
            cond = next(c for c in entry.conditions if c.condition == ranking.condition)
            m = cond.metrics

            def ci(name: str, digits: int = 1, m: Any = m) -> str:
                e = m[name].estimate
                return f"{e.mean:.{digits}f} [{e.low:.{digits}f}, {e.high:.{digits}f}]"

            vs = m["steps"].vs_reference
            diff = "-" if vs is None else (
                f"{vs.difference.mean:+.1f} [{vs.difference.low:+.1f}, {vs.difference.high:+.1f}]"
            )  # fmt: skip
            table.add_row(
                f"{'=' if row.tied_with_previous else ''}{row.rank}", row.name, ci("steps"),
                ci("distance"), ci("objective", 0), f"{m['completion'].estimate.mean:.0%}", diff,
                "-" if vs is None else f"{vs.won:.0%}",
            )  # fmt: skip
        stdout.print(table)


def _print_run_table(folder: Path) -> None:
    from benchmark.harness.records import read_episodes

    lines, _ = read_episodes(folder, allow_torn_tail=True)
    table = Table(title=f"{folder}")
    for column in (
        "condition",
        "episodes",
        "failed",
        "completed",
        "steps",
        "distance",
        "objective",
    ):
        table.add_column(column, justify="left" if column == "condition" else "right")
    by_condition: dict[str, list] = {}
    for line in lines:
        by_condition.setdefault(line.condition, []).append(line)
    for condition, group in by_condition.items():
        ok = [g for g in group if g.error is None]

        def mean(values: list[float]) -> str:
            return f"{sum(values) / len(values):.1f}" if values else "-"

        table.add_row(
            condition, str(len(group)), str(len(group) - len(ok)),
            str(sum(g.metrics.completed for g in ok)),
            mean([g.metrics.steps for g in ok]), mean([g.metrics.distance for g in ok]),
            mean([g.metrics.objective for g in ok]),
        )  # fmt: skip
    stdout.print(table)


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        err.print("interrupted")
        sys.exit(130)
