"""``mre-bench train`` and ``train-compare`` for a submission whose ``training.toml`` says
``algorithm = "mappo"`` (``baselines/mappo``): MAPPO's training on the batched environment
(PyTorch only) and its check. ``benchmark.cli.train`` dispatches here on that field; what both
methods do alike is ``benchmark.cli.train_common``, which this imports (never
``benchmark.cli.train``)."""

from __future__ import annotations

from pathlib import Path

from benchmark.cli.console import err, fail, stdout
from benchmark.cli.train_common import (
    check_dataset,
    resumable,
    ship_run,
    show_comparison,
    training_folder,
)


def is_mappo(track: Path) -> bool:
    """Whether ``track/training.toml`` names MAPPO (read without TorchRL)."""
    from benchmark.mappo.config import ALGORITHM, read_algorithm

    return read_algorithm(track) == ALGORITHM


def train_mappo(submission: Path, dataset: str | None, track: Path, iterations: int | None,
                seed: int, out: Path | None, resume: bool, device: str, tensorboard: bool,
                ship: bool) -> None:  # fmt: skip
    """MAPPO's run (``--episodes`` counts iterations here), its curve, and ``--ship``."""
    from benchmark.cli.progress import progress_bar
    from benchmark.harness.submission import SubmissionError, read_manifest
    from benchmark.learning.shipping import CURVE_NAME
    from benchmark.learning.tracks import WEIGHTS_NAME
    from benchmark.mappo.config import CONFIG_NAME, MappoConfigError, load_config
    from benchmark.mappo.curves import plot_learning_curve
    from benchmark.mappo.train import LOG_NAME, TrainingError, train

    if tensorboard:
        raise fail(f"{track / CONFIG_NAME}: MAPPO logs to log.csv and selection.csv only "
                   "(no --tensorboard)")  # fmt: skip
    try:
        name = read_manifest(submission).name
        config = load_config(track)
    except (SubmissionError, MappoConfigError) as exc:
        raise fail(str(exc)) from None
    check_dataset(track / CONFIG_NAME, config.dataset, dataset)
    folder = training_folder(out, name, dataset, seed)
    total = iterations or config.iterations
    bar = progress_bar(err, "training {task.description}", "return {task.fields[reward]}",
                       "steps {task.fields[steps]}")  # fmt: skip
    task = bar.add_task(name, total=total, reward="-", steps="-")

    def progress(done: int, all_: int, row: dict) -> None:
        reward = "-" if row["score_return"] == "" else f"{row['score_return']:.1f}"
        steps = "-" if row["steps"] == "" else f"{row['steps']:.0f}"
        bar.update(task, completed=done, reward=reward, steps=steps)

    try:
        with resumable(folder), bar:
            train(config, folder, seed, total, resume, progress, device)
    except (TrainingError, ValueError) as exc:
        raise fail(str(exc)) from None
    plot_learning_curve(folder / LOG_NAME, folder / CURVE_NAME)
    stdout.print(f"training run: {folder} (weights {folder / WEIGHTS_NAME})")
    if ship:
        ship_run(submission, folder, dataset, seed)


def compare_mappo(weights: Path, dataset: str | None, maps: int, seed: int) -> None:
    """The trained actor against its untrained weights and random directions; exits 1 if it
    does not beat both."""
    from benchmark.mappo.compare import compare
    from benchmark.mappo.weights import WeightsError

    try:
        show_comparison(compare, weights, dataset, maps, seed)
    except WeightsError as exc:
        raise fail(str(exc)) from None
