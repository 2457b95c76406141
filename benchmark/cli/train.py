"""``mre-bench train`` and ``mre-bench train-compare``: each dispatches on the track's
``training.toml`` (MAPPO's to ``benchmark.cli.train_mappo``) and runs DME-DRL's training and
its check itself; what both methods do alike is ``benchmark.cli.train_common``."""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from benchmark.cli.console import err, fail, stdout
from benchmark.cli.options import DeviceOption
from benchmark.cli.train_common import (
    check_dataset,
    resumable,
    ship_run,
    show_comparison,
    training_folder,
)
from benchmark.cli.train_mappo import compare_mappo, is_mappo, train_mappo

if TYPE_CHECKING:
    from benchmark.dme_drl.config import TrainingConfig


DATASET_HELP = (
    "The track, for a submission that trains per dataset: its DATASET/ folder holds "
    "that track's training.toml and shipped weights."
)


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
    device: DeviceOption = "cpu",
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
    from benchmark.learning.shipping import CURVE_NAME, LOG_NAME
    from benchmark.learning.tracks import WEIGHTS_NAME, track_folder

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
    folder = training_folder(out, name, dataset, seed, _variant(settings or []))
    _train_with_bar(config, folder, name, seed, episodes or config.episodes, resume, device,
                    tensorboard)  # fmt: skip
    plot_learning_curve(folder / LOG_NAME, folder / CURVE_NAME, config.warmup_episodes)
    stdout.print(f"training run: {folder} (weights {folder / WEIGHTS_NAME})")
    if ship:
        ship_run(submission, folder, dataset, seed)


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
    check_dataset(track / CONFIG_NAME, config.dataset, dataset)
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
    from benchmark.dme_drl.train import EpisodeLog, TrainingError, describe_times, train

    bar = progress_bar(err, "training {task.description}", "episode reward {task.fields[reward]}",
                       "steps {task.fields[steps]}")  # fmt: skip
    task = bar.add_task(name, total=total, reward="-", steps="-")

    def progress(done: int, all_: int, log: EpisodeLog) -> None:
        row = log.row
        bar.update(task, completed=done, reward=f"{row['team_reward']:.1f}", steps=row["steps"])

    try:
        with resumable(folder), bar:
            trainer = train(config, folder, seed, total, resume, device, tensorboard, progress)
    except (TrainingError, ValueError) as exc:
        raise fail(str(exc)) from None
    stdout.print(describe_times(trainer.times))


def compare_command(
    submission: Annotated[Path, typer.Argument(help="A trained DME-DRL or MAPPO submission.")],
    dataset: Annotated[str | None, typer.Option(help=DATASET_HELP)] = None,
    maps: Annotated[int, typer.Option(help="Training maps to play (16 episodes each).")] = 20,
    seed: Annotated[int, typer.Option(help="Seed of the untrained weights.")] = 0,
) -> None:
    """The trained actor against the same network untrained and random directions, on training
    maps, with 95% paired intervals; exits 1 if it does not beat both."""
    from benchmark.dme_drl.compare import compare
    from benchmark.learning.tracks import WEIGHTS_NAME, track_folder

    weights = track_folder(submission, dataset) / WEIGHTS_NAME
    if not weights.is_file():
        raise fail(f"{weights}: missing")
    if is_mappo(weights.parent):
        return compare_mappo(weights, dataset, maps, seed)
    show_comparison(compare, weights, dataset, maps, seed)
