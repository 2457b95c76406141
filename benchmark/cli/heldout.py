"""``mre-bench heldout``: held-out rounds, from the secret seed to the flag on the leaderboard.

``start`` opens a round (in ``leaderboard/heldout.toml``), ``build`` draws its maps outside the
repository, ``run`` plays every method on them (each within a wall-clock budget; one method's
failure never stops the others), ``score`` scores those records, ``site`` builds the leaderboard
with them beside the public ones, ``reveal`` publishes a finished round's seed and ``verify``
rebuilds every revealed round. The seed is read from ``$MRE_HELDOUT_SEED`` and never printed; a
seed already another round's is refused. ``docs/heldout.md`` describes the process.
"""

from __future__ import annotations

import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from benchmark import PACKAGE_ROOT
from benchmark.cli.console import err, fail, stdout, styled

if TYPE_CHECKING:
    from benchmark.dataset.heldout_rounds import HeldoutRound

app = typer.Typer(no_args_is_help=True, pretty_exceptions_enable=False)

RoundsOption = Annotated[
    Path | None, typer.Option(help="Rounds file (default: leaderboard/heldout.toml).")
]
DatasetsOption = Annotated[
    Path, typer.Option(help="Folder the held-out sets were built into (`heldout build --out`).")
]
RecordsOption = Annotated[
    Path, typer.Option(help="Folder of held-out run records, outside the repository.")
]


@app.callback()
def main() -> None:
    """Held-out test sets: maps drawn at evaluation time from a secret seed."""


def _rounds_path(rounds: Path | None) -> Path:
    from benchmark.dataset.heldout_rounds import ROUNDS_FILE

    return ROUNDS_FILE if rounds is None else rounds


def _today() -> str:
    return datetime.datetime.now(datetime.UTC).date().isoformat()


@app.command()
def start(
    track: Annotated[str, typer.Option(help="Track (a frozen dataset id).")] = "usar-v1",
    rounds: RoundsOption = None,
) -> None:
    """Open the next round of a track from $MRE_HELDOUT_SEED: list it with its manifest digest."""
    from benchmark.dataset import DatasetError
    from benchmark.dataset.heldout import heldout_id, regenerate_digest, secret_seed
    from benchmark.dataset.heldout_rounds import (
        HeldoutRound,
        read_rounds,
        refuse_reused_seed,
        write_rounds,
    )

    path = _rounds_path(rounds)
    try:
        known = read_rounds(path)
        mine = [r for r in known.round if r.track == track]
        # A round listed without its digest is declared, not started: it is the one to start.
        number = len(mine) + (0 if mine and mine[-1].manifest_sha256 is None else 1)
        seed = secret_seed()
        refuse_reused_seed(known, heldout_id(track, number), seed, path)
        digest = regenerate_digest(track, number, seed)
        new = HeldoutRound(id=heldout_id(track, number), track=track, started=_today(),
                           manifest_sha256=digest)  # fmt: skip
        write_rounds(known.replaced(new), path)
    except DatasetError as exc:
        raise fail(str(exc)) from None
    stdout.print(f"round {new.id} started: manifest sha256 {digest}, listed in {path}")


@app.command()
def build(
    out: Annotated[Path, typer.Option(help="Folder to build into, outside the repository.")],
    track: Annotated[str, typer.Option(help="Track (a frozen dataset id).")] = "usar-v1",
    round_id: Annotated[
        str | None,
        typer.Option("--round", help="Round id (default: the track's current round)."),
    ] = None,
    rounds: RoundsOption = None,
) -> None:
    """Build a round's maps into OUT/<round>: a revealed round from its seed, the current one
    from $MRE_HELDOUT_SEED; its manifest digest must be the one the rounds file lists."""
    from benchmark.dataset import DatasetError
    from benchmark.dataset.heldout import HeldoutError, build_heldout, secret_seed
    from benchmark.dataset.heldout_rounds import read_rounds, refuse_reused_seed

    path = _rounds_path(rounds)
    try:
        r = _round(path, track, round_id)
        seed = int(r.seed) if r.seed is not None else secret_seed()
        refuse_reused_seed(read_rounds(path), r.id, seed, path)
        ds = build_heldout(r.track, r.number, seed, out)
        digest = ds.manifest_sha256()
        if r.manifest_sha256 is not None and digest != r.manifest_sha256:
            source = "field 'seed'" if r.seed is not None else "MRE_HELDOUT_SEED"
            raise HeldoutError(
                f"{path}: round {r.id!r} field 'manifest_sha256' is {r.manifest_sha256[:12]}..., "
                f"{source} builds {digest[:12]}...: not this round's seed"
            )
    except DatasetError as exc:
        raise fail(str(exc)) from None
    stdout.print(f"{ds.id}: {ds.n_episodes()} episodes in {ds.root}; manifest sha256 {digest}")


def _round(path: Path, track: str, round_id: str | None) -> HeldoutRound:
    from benchmark.dataset.heldout_rounds import read_rounds

    known = read_rounds(path)
    return known.current(track, path) if round_id is None else known.find(round_id, path)


def _report(outcome: Any, folder: Path) -> None:
    """One line for a method's held-out run: its record, or what went wrong and what is kept."""
    from benchmark.harness.records import PROVENANCE_FILE

    if outcome.ok:
        assert outcome.summary is not None
        stdout.print(f"{outcome.name}: {outcome.summary.total} episodes, "
                     f"{outcome.summary.failed} failed, record {outcome.summary.out} "
                     f"({outcome.elapsed_s:.0f} s)", highlight=False)  # fmt: skip
        return
    kept = (
        f"its partial record is kept in {outcome.record} (a rerun resumes it)"
        if outcome.record is not None and (outcome.record / PROVENANCE_FILE).exists()
        else "nothing recorded"
    )
    err.print(styled("bold red", "failed:", f" {outcome.name} ({folder}): {outcome.failure};"
                     f" {kept}"), highlight=False)  # fmt: skip


@app.command()
def run(
    submissions: Annotated[
        list[Path] | None,
        typer.Argument(help="Submission folders (default: every method with a public record)."),
    ] = None,
    *,
    datasets: DatasetsOption,
    records: RecordsOption,
    track: Annotated[str, typer.Option(help="Track (a frozen dataset id).")] = "usar-v1",
    round_id: Annotated[str | None, typer.Option("--round", help="Round id.")] = None,
    rounds: RoundsOption = None,
    isolated: Annotated[
        bool, typer.Option(help="Bundled baselines sandboxed too (contributed ones always are).")
    ] = False,
    workers: Annotated[int, typer.Option(min=1, help="Worker processes per method.")] = 1,
    budget: Annotated[
        float | None,
        typer.Option(
            min=0.001,
            help="Wall-clock seconds per method, then it is stopped (default: 30 s per episode "
            "of the round, over the workers).",
        ),
    ] = None,
) -> None:
    """Run every method over a held-out round's full test protocol, each within a wall-clock
    budget; a method that fails is reported and the others still run (exit 1 if any failed)."""
    # Why this is long: typer's options are the signature; the body is a short loop.
    from benchmark.dataset import DatasetError, load_dataset
    from benchmark.harness.heldout_run import (
        default_budget,
        public_methods,
        run_bounded,
        use_dataset_root,
    )
    from benchmark.harness.records import RecordError

    use_dataset_root(datasets)
    try:
        r = _round(_rounds_path(rounds), track, round_id)
        ds = load_dataset(r.id)
        folders = submissions or public_methods(r.track, PACKAGE_ROOT / "submissions")
    except (DatasetError, RecordError) as exc:
        raise fail(str(exc)) from None
    limit = default_budget(ds.n_episodes(), workers) if budget is None else budget
    stdout.print(f"{ds.id}: {len(folders)} method(s), each within {limit:g} s", highlight=False)
    outcomes = []
    for i, folder in enumerate(folders):
        try:
            outcome = run_bounded(folder, ds, records, isolated, workers, limit)
        except KeyboardInterrupt:
            rest = ", ".join(str(f) for f in folders[i + 1 :]) or "none"
            err.print(styled("bold red", "stopped:", f" Ctrl-C during {folder}; its record is "
                             f"kept and a rerun resumes it; not run: {rest}"),
                      highlight=False)  # fmt: skip
            raise typer.Exit(130) from None
        outcomes.append(outcome)
        _report(outcome, folder)
    failed = [o for o in outcomes if not o.ok]
    if failed:
        which = ", ".join(f"{o.name} ({o.cause})" for o in failed)
        err.print(styled("bold red", "error:", f" {len(failed)} of {len(outcomes)} method(s) "
                         f"failed: {which}"), highlight=False)  # fmt: skip
        raise typer.Exit(1)


@app.command()
def score(
    records: Annotated[Path, typer.Argument(help="Folder of held-out records (`heldout run`).")],
    datasets: DatasetsOption,
    out: Annotated[Path, typer.Option(help="Held-out scores file.")],
) -> None:
    """Score held-out records exactly as public ones; refusals are listed (exit 1)."""
    from benchmark.harness.heldout_run import use_dataset_root
    from benchmark.scoring.scores import score as score_records
    from benchmark.scoring.scores import write_scores

    use_dataset_root(datasets)
    scores = score_records(records)
    write_scores(scores, out)
    for refusal in scores.refused:
        reasons = "; ".join(refusal.reasons)
        err.print(styled("bold red", "refused", f" {refusal.record}: {reasons}"), highlight=False)
    stdout.print(f"held-out scores of {len(scores.entries)} record(s) written to {out}")
    if scores.refused:
        raise typer.Exit(1)


@app.command()
def site(
    heldout_scores: Annotated[Path, typer.Argument(help="Held-out scores (`heldout score`).")],
    scores: Annotated[Path | None, typer.Option(help="Public scores file.")] = None,
    records: Annotated[Path | None, typer.Option(help="Public records folder.")] = None,
    out: Annotated[
        Path | None, typer.Option(help="Site folder (default: leaderboard/site).")
    ] = None,
    rounds: RoundsOption = None,
    replays: Annotated[
        int, typer.Option(min=0, help="Replay GIFs per method (slow: drawn on request).")
    ] = 0,
) -> None:
    """Build the leaderboard with each track's held-out results beside the public ones."""
    from benchmark.dataset.heldout import HeldoutError
    from benchmark.dataset.heldout_rounds import read_rounds
    from benchmark.harness.records import RecordError
    from benchmark.leaderboard import LeaderboardError, build_from_scores
    from benchmark.scoring.heldout import compare
    from benchmark.scoring.scores import read_scores

    try:
        public = read_scores(scores or PACKAGE_ROOT / "leaderboard" / "scores.json")
        comparison = compare(public, read_scores(heldout_scores), read_rounds(_rounds_path(rounds)))
        index = build_from_scores(public, out or PACKAGE_ROOT / "leaderboard" / "site",
                                  records or PACKAGE_ROOT / "submissions", replays,
                                  heldout=comparison)  # fmt: skip
    except (RecordError, HeldoutError, LeaderboardError) as exc:
        raise fail(str(exc)) from None
    for refusal in comparison.refused:
        reasons = "; ".join(refusal.reasons)
        err.print(styled("bold red", "not shown", f" {refusal.record}: {reasons}"), highlight=False)
    flagged = [f"{t.round}: {r.name}" for t in comparison.tracks for r in t.rows if r.flagged]
    stdout.print(f"leaderboard written to {index.parent}; flagged: {', '.join(flagged) or 'none'}")


@app.command()
def reveal(
    round_id: Annotated[str, typer.Option("--round", help="Round id, e.g. usar-v1-heldout-v1.")],
    seed: Annotated[str | None, typer.Option(help="Its seed (default: $MRE_HELDOUT_SEED).")] = None,
    rounds: RoundsOption = None,
) -> None:
    """Publish a round's seed once the next has started: it must rebuild the listed digest."""
    from benchmark.dataset import DatasetError
    from benchmark.dataset.heldout import parse_seed, secret_seed
    from benchmark.dataset.heldout_rounds import (
        check_revealed,
        read_rounds,
        refuse_reused_seed,
        write_rounds,
    )

    path = _rounds_path(rounds)
    try:
        value = secret_seed() if seed is None else parse_seed(seed, "--seed")
        known = read_rounds(path)
        r = known.find(round_id, path)
        check_revealed(r, value, path)
        refuse_reused_seed(known, r.id, value, path)
        write_rounds(known.replaced(r.model_copy(update={"seed": str(value),
                                                         "revealed": _today()})), path)  # fmt: skip
    except DatasetError as exc:
        raise fail(str(exc)) from None
    stdout.print(f"round {round_id}: seed revealed in {path}; it rebuilds the listed manifest")


@app.command()
def verify(rounds: RoundsOption = None) -> None:
    """Rebuild every revealed round from its seed and check its manifest digest."""
    from benchmark.dataset import DatasetError
    from benchmark.dataset.heldout_rounds import check_revealed, read_rounds, refuse_reused_seed

    path = _rounds_path(rounds)
    try:
        known = read_rounds(path)
        revealed = [r for r in known.round if r.seed is not None]
        for r in revealed:
            check_revealed(r, None, path)
            refuse_reused_seed(known, r.id, int(r.seed or 0), path)
            stdout.print(f"{r.id}: the revealed seed rebuilds manifest {r.manifest_sha256}")
    except DatasetError as exc:
        raise fail(str(exc)) from None
    stdout.print(f"{len(revealed)} revealed round(s) reproduced")
