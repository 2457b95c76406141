"""``mre-bench train`` and ``mre-bench train-compare``: DME-DRL's training and its check."""

from __future__ import annotations

import hashlib
import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from benchmark import PACKAGE_ROOT
from benchmark.cli.console import err, fail, stdout, styled
from benchmark.cli.train_mappo import compare_mappo, is_mappo, train_mappo

if TYPE_CHECKING:
    from benchmark.dme_drl.compare import Report
    from benchmark.dme_drl.config import TrainingConfig
    from benchmark.scoring.stats import Estimate


DATASET_HELP = (
    "The track, for a submission that trains per dataset: its DATASET/ folder holds "
    "that track's training.toml and shipped weights."
)


def track_folder(submission: Path, dataset: str | None) -> Path:
    """Where a submission keeps a track's training.toml and weights: DATASET/, or itself."""
    return submission / dataset if dataset else submission


def train_command(
    submission: Annotated[Path, typer.Argument(help="A trainable submission (has training.toml).")],
    dataset: Annotated[str | None, typer.Option(help=DATASET_HELP)] = None,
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
    settings: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            metavar="FIELD=VALUE",
            help="Change one training.toml field for this run (repeatable): a variant, which "
            "does not ship.",
        ),
    ] = None,
) -> None:
    """Train a submission's policy on its training split, with checkpoints and resume."""
    from benchmark.dme_drl.curves import plot_learning_curve
    from benchmark.dme_drl.train import LOG_NAME, WEIGHTS_NAME
    from benchmark.harness.submission import SubmissionError

    if device not in ("cpu", "cuda") and not device.startswith("cuda:"):
        raise fail(f"--device must be cpu or cuda, not {device!r}")
    track = track_folder(submission, dataset)
    if settings and ship:
        raise fail("--ship ships what the track's training.toml trains; a run with --set is a "
                   "variant: train it without --ship, or change training.toml")  # fmt: skip
    if is_mappo(track):  # TorchRL's MAPPO (baselines/mappo): benchmark.cli.train_mappo
        if settings:
            raise fail(f"--set changes a DME-DRL training.toml; {track} trains MAPPO")
        return train_mappo(submission, dataset, track, episodes, seed, out, resume, device,
                           tensorboard, ship)  # fmt: skip
    name, config = _track_config(submission, dataset, track, settings or [])
    label = f"{name}-{dataset}" if dataset else name
    folder = out or PACKAGE_ROOT / "training" / f"{label}-seed{seed}{_variant(settings or [])}"
    _train_with_bar(config, folder, name, seed, episodes or config.episodes, resume, device,
                    tensorboard)  # fmt: skip
    plot_learning_curve(folder / LOG_NAME, folder / "learning_curve.png", config.warmup_episodes)
    stdout.print(f"training run: {folder} (weights {folder / WEIGHTS_NAME})")
    if ship:
        try:
            digest, shipped = ship_weights(submission, folder, dataset, seed)
        except SubmissionError as exc:
            raise fail(str(exc)) from None
        stdout.print(f"shipped into {submission}: {', '.join(shipped)} sha256 {digest}")


def _variant(settings: list[str]) -> str:
    """A variant's default folder suffix, so it never lands in the track's own run folder."""
    return "".join("-" + re.sub(r"[^A-Za-z0-9_.=-]", "", s) for s in settings)


def _track_config(
    submission: Path, dataset: str | None, track: Path, settings: list[str]
) -> tuple[str, TrainingConfig]:
    """The submission's name and the track's training config, with any ``--set`` applied; a
    missing or wrong one exits 2."""
    from benchmark.dme_drl.config import (
        CONFIG_NAME,
        TrainingConfigError,
        load_config,
        with_settings,
    )
    from benchmark.harness.submission import SubmissionError, read_manifest

    try:
        manifest = read_manifest(submission)
        config = load_config(track)
    except (SubmissionError, TrainingConfigError) as exc:
        tracks = sorted(p.parent.name for p in submission.glob(f"*/{CONFIG_NAME}"))
        hint = f" (it trains per track: pass --dataset {' or '.join(tracks)})" if tracks else ""
        raise fail(f"{exc}{'' if dataset else hint}") from None
    if dataset and config.dataset != dataset:
        raise fail(f"{track / CONFIG_NAME}: field 'dataset' is {config.dataset!r}, "
                   f"but this is the folder of {dataset!r}")  # fmt: skip
    if settings:
        try:
            config = with_settings(config, settings)
        except TrainingConfigError as exc:
            raise fail(str(exc)) from None
        stdout.print(f"a variant of {track / CONFIG_NAME}: {', '.join(settings)}")
    return manifest.name, config


def _train_with_bar(
    config: TrainingConfig,
    folder: Path,
    name: str,
    seed: int,
    total: int,
    resume: bool,
    device: str,
    tensorboard: bool,
) -> None:
    """:func:`train` with a progress bar; a bad run exits 2, an interrupted one 130."""
    from benchmark.cli.progress import progress_bar
    from benchmark.dme_drl.train import EpisodeLog, TrainingError, train

    bar = progress_bar(err, "training {task.description}", "episode reward {task.fields[reward]}",
                       "steps {task.fields[steps]}")  # fmt: skip
    task = bar.add_task(name, total=total, reward="-", steps="-")

    def progress(done: int, all_: int, log: EpisodeLog) -> None:
        row = log.row
        bar.update(task, completed=done, reward=f"{row['team_reward']:.1f}", steps=row["steps"])

    try:
        with bar:
            train(config, folder, seed, total, resume, device, tensorboard, progress)
    except (TrainingError, ValueError) as exc:
        raise fail(str(exc)) from None
    except KeyboardInterrupt:
        err.print(f"interrupted: resume with the same command and --resume --out {folder}")
        raise typer.Exit(130) from None


def ship_weights(
    submission: Path, run: Path, dataset: str | None = None, seed: int = 0
) -> tuple[str, list[str]]:
    """Copy a run's weights, log and curve (and checkpoint selection, if any) into the
    submission, and set the weights' sha256 in its manifest, whose ``files`` must list them.

    Where ``files`` lists ``TRACK/run-S/weights.pt`` for the run's seed S, the run ships as
    training run S: weights to ``run-S/``, documentation to ``training/run-S/``; the lowest such
    run is also the track's default (``TRACK/weights.pt``, ``training/``), if that is listed.
    Otherwise the run ships as the default weights. Returns the weights' sha256 and the paths
    (inside the submission) it wrote them to.
    """
    from benchmark.checkpoints import MACHINE
    from benchmark.dme_drl.acting import run_folder
    from benchmark.dme_drl.selection import SELECTION_NAME
    from benchmark.dme_drl.train import LOG_NAME, WEIGHTS_NAME
    from benchmark.harness.submission import MANIFEST_NAME, SubmissionError

    track = track_folder(submission, dataset)
    prefix = f"{dataset}/" if dataset else ""
    manifest = submission / MANIFEST_NAME
    text = manifest.read_text(encoding="utf-8")

    def entry(rel: str) -> re.Pattern[str]:
        return re.compile(rf'^("?{re.escape(rel)}"?\s*=\s*)"[0-9a-f]*"', re.MULTILINE)

    listed_runs = sorted(int(m) for m in re.findall(
        rf'^"?{re.escape(prefix)}run-(\d+)/{re.escape(WEIGHTS_NAME)}"?\s*=', text, re.MULTILINE
    ))  # fmt: skip
    # (weights inside the track, its documentation folder), each to receive this run
    targets: list[tuple[str, str]] = []
    if seed in listed_runs:
        targets.append((run_folder(seed), f"training/run-{seed}"))
    if seed not in listed_runs or (
        seed == listed_runs[0] and entry(prefix + WEIGHTS_NAME).search(text)
    ):
        targets.append((WEIGHTS_NAME, "training"))
    for weights, _docs in targets:
        if not entry(prefix + weights).search(text):
            raise SubmissionError(
                f"{manifest}: field 'files' has no {prefix + weights!r} entry to update"
            )
    digest = hashlib.sha256((run / WEIGHTS_NAME).read_bytes()).hexdigest()
    for weights, docs in targets:
        (track / weights).parent.mkdir(parents=True, exist_ok=True)
        (track / docs).mkdir(parents=True, exist_ok=True)
        shutil.copyfile(run / WEIGHTS_NAME, track / weights)
        for name in (LOG_NAME, "learning_curve.png", SELECTION_NAME, MACHINE):
            if (run / name).is_file():
                shutil.copyfile(run / name, track / docs / name)
        text = entry(prefix + weights).sub(rf'\g<1>"{digest}"', text)
    manifest.write_text(text, encoding="utf-8")
    return digest, [prefix + weights for weights, _ in targets]


def compare_command(
    submission: Annotated[Path, typer.Argument(help="A trained DME-DRL submission.")],
    dataset: Annotated[str | None, typer.Option(help=DATASET_HELP)] = None,
    maps: Annotated[int, typer.Option(help="Training maps to play (16 episodes each).")] = 20,
    seed: Annotated[int, typer.Option(help="Seed of the untrained weights and the intervals.")] = 0,
) -> None:
    """The trained actor against the same network untrained and random directions, on training
    maps, with 95% paired intervals; exits 1 if it does not beat both."""
    from benchmark.dme_drl.compare import compare
    from benchmark.dme_drl.train import WEIGHTS_NAME

    weights = track_folder(submission, dataset) / WEIGHTS_NAME
    if not weights.is_file():
        raise fail(f"{weights}: missing")
    if is_mappo(weights.parent):
        return compare_mappo(weights, dataset, maps, seed)
    show_comparison(compare, weights, dataset, maps, seed)


def show_comparison(compare: Callable[..., Report], weights: Path, dataset: str | None,
                    maps: int, seed: int) -> None:  # fmt: skip
    """Play ``compare`` (DME-DRL's or MAPPO's: the same report) with a progress bar, print its
    table, and exit 1 if the trained actor does not beat every control."""
    from rich.progress import Progress
    from rich.table import Table

    with Progress(console=err, transient=True) as bar:
        task = bar.add_task("playing", total=None)
        report = compare(weights, dataset, maps=maps, seed=seed,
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
        err.print(styled("bold red", "the trained actor does not beat every control"))
        raise typer.Exit(1)
