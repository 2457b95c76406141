"""``mre-bench train`` and ``mre-bench train-compare``: DME-DRL's training and its check."""

from __future__ import annotations

import hashlib
import re
import shutil
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from benchmark import PACKAGE_ROOT

err = Console(stderr=True)
stdout = Console()

SHIPPED_LOG = "training/log.csv"
SHIPPED_CURVE = "training/learning_curve.png"


def _fail(message: str) -> typer.Exit:
    err.print(f"[bold red]error:[/] {message}", highlight=False)
    return typer.Exit(2)


def train_command(
    submission: Annotated[Path, typer.Argument(help="A trainable submission (has training.toml).")],
    episodes: Annotated[
        int | None, typer.Option(help="Episodes in all (default: training.toml's).")
    ] = None,
    seed: Annotated[int, typer.Option(help="Seed of everything random in the run.")] = 0,
    out: Annotated[
        Path | None, typer.Option(help="Output folder (default: training/<name>-seed<S>/).")
    ] = None,
    resume: Annotated[
        bool, typer.Option(help="Continue the run in --out from its checkpoint.")
    ] = False,
    device: Annotated[str, typer.Option(help="cpu or cuda.")] = "cpu",
    tensorboard: Annotated[bool, typer.Option(help="Also write a TensorBoard log.")] = False,
    ship: Annotated[
        bool,
        typer.Option(
            help="Copy the weights, log and curve into the submission, update its sha256."
        ),
    ] = False,
) -> None:
    """Train a submission's policy on its training split, with checkpoints and resume."""
    from benchmark.cli_progress import progress_bar
    from benchmark.dme_drl.config import TrainingConfigError, load_config
    from benchmark.dme_drl.curves import plot_learning_curve
    from benchmark.dme_drl.train import LOG_NAME, WEIGHTS_NAME, EpisodeLog, TrainingError, train
    from benchmark.submission import SubmissionError, read_manifest

    if device not in ("cpu", "cuda") and not device.startswith("cuda:"):
        raise _fail(f"--device must be cpu or cuda, not {device!r}")
    try:
        manifest = read_manifest(submission)
        config = load_config(submission)
    except (SubmissionError, TrainingConfigError) as exc:
        raise _fail(str(exc)) from None
    folder = out or PACKAGE_ROOT / "training" / f"{manifest.name}-seed{seed}"
    total = episodes or config.episodes
    bar = progress_bar(err, "training {task.description}", "episode reward {task.fields[reward]}",
                       "steps {task.fields[steps]}")  # fmt: skip
    task = bar.add_task(manifest.name, total=total, reward="-", steps="-")

    def progress(done: int, all_: int, log: EpisodeLog) -> None:
        row = log.row
        bar.update(task, completed=done, reward=f"{row['team_reward']:.1f}", steps=row["steps"])

    try:
        with bar:
            train(config, folder, seed, total, resume, device, tensorboard, progress)
    except (TrainingError, ValueError) as exc:
        raise _fail(str(exc)) from None
    except KeyboardInterrupt:
        err.print(f"interrupted: resume with the same command and --resume --out {folder}")
        raise typer.Exit(130) from None
    plot_learning_curve(folder / LOG_NAME, folder / "learning_curve.png", config.warmup_episodes)
    stdout.print(f"training run: {folder} (weights {folder / WEIGHTS_NAME})")
    if ship:
        digest = ship_weights(submission, folder)
        stdout.print(f"shipped into {submission}: {WEIGHTS_NAME} sha256 {digest}")


def ship_weights(submission: Path, run: Path) -> str:
    """Copy a run's weights, log and curve into the submission, and set the weights' sha256 in
    its manifest (whose ``files`` must already list the weights)."""
    from benchmark.dme_drl.train import LOG_NAME, WEIGHTS_NAME
    from benchmark.submission import MANIFEST_NAME, SubmissionError

    manifest = submission / MANIFEST_NAME
    text = manifest.read_text(encoding="utf-8")
    line = re.compile(rf'^("?{re.escape(WEIGHTS_NAME)}"?\s*=\s*)"[0-9a-f]*"', re.MULTILINE)
    if not line.search(text):
        raise SubmissionError(f"{manifest}: field 'files' has no {WEIGHTS_NAME!r} entry to update")
    (submission / SHIPPED_LOG).parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(run / WEIGHTS_NAME, submission / WEIGHTS_NAME)
    shutil.copyfile(run / LOG_NAME, submission / SHIPPED_LOG)
    shutil.copyfile(run / "learning_curve.png", submission / SHIPPED_CURVE)
    digest = hashlib.sha256((submission / WEIGHTS_NAME).read_bytes()).hexdigest()
    manifest.write_text(line.sub(rf'\g<1>"{digest}"', text), encoding="utf-8")
    return digest


def compare_command(
    submission: Annotated[Path, typer.Argument(help="A trained DME-DRL submission.")],
    maps: Annotated[int, typer.Option(help="Training maps to play (16 episodes each).")] = 20,
    seed: Annotated[int, typer.Option(help="Seed of the untrained weights and the intervals.")] = 0,
) -> None:
    """The trained actor against the same network untrained and random directions, on training
    maps, with 95% paired intervals; exits 1 if it does not beat both."""
    from rich.progress import Progress
    from rich.table import Table

    from benchmark.dme_drl.compare import compare
    from benchmark.dme_drl.train import WEIGHTS_NAME
    from benchmark.stats import Estimate

    weights = submission / WEIGHTS_NAME
    if not weights.is_file():
        raise _fail(f"{weights}: missing")
    with Progress(console=err, transient=True) as bar:
        task = bar.add_task("playing", total=None)
        report = compare(weights, maps=maps, seed=seed,
                         progress=lambda d, t: bar.update(task, completed=d, total=t))  # fmt: skip

    def ci(e: Estimate) -> str:
        return f"{e.mean:.1f} [{e.low:.1f}, {e.high:.1f}]"

    table = Table(title=f"{report.episodes} training episodes on {report.maps} maps")
    for column in ("policy", "steps", "distance", "Δsteps trained-control", "trained won"):
        table.add_column(column)
    table.add_row("trained", ci(report.trained_steps), ci(report.trained_distance), "", "")
    for c in report.comparisons:
        table.add_row(c.control, ci(c.steps), ci(c.distance), ci(c.steps_vs.difference),
                      f"{c.steps_vs.won:.0%}")  # fmt: skip
    stdout.print(table)
    if not report.learned:
        err.print("[bold red]the trained actor does not beat every control[/]")
        raise typer.Exit(1)
