"""``mre-bench dataset``: list, inspect, verify, rebuild and freeze datasets.

A thin layer over :mod:`benchmark.dataset`; every check here is a library function too.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from benchmark.api.protocol import START_CORNERS
from benchmark.dataset import (
    MANIFEST_NAME,
    SPECS,
    SPLITS,
    Dataset,
    DatasetError,
    UnknownDatasetError,
    build_dataset,
    datasets_root,
    list_datasets,
    load_dataset,
    rebuild_and_compare,
)

app = typer.Typer(
    help="List, inspect, verify and rebuild the frozen datasets.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
out = Console(highlight=False, soft_wrap=True)
err = Console(stderr=True, highlight=False, soft_wrap=True)

NameArg = Annotated[str, typer.Argument(help="Dataset id (e.g. usar-v1) or dataset folder.")]


def _fail(message: str, code: int = 2) -> typer.Exit:
    """Print ``message`` to stderr; the caller raises the returned Exit."""
    err.print(f"[bold red]error:[/] {escape(message)}")
    return typer.Exit(code)


def _load(name: str) -> Dataset:
    """Load by id or folder: an unknown id is a usage mistake (2), a broken dataset an error (1)."""
    try:
        return load_dataset(name)
    except UnknownDatasetError as exc:
        raise _fail(str(exc), 2) from None
    except DatasetError as exc:
        raise _fail(str(exc), 1) from None


@contextlib.contextmanager
def _progress(label: str) -> Iterator[Callable[[int, int], None]]:
    """A progress bar on stderr, as a ``progress(done, total)`` callback."""
    bar = Progress(
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err,
        transient=True,
    )
    task = bar.add_task(label, total=None)

    def update(done: int, total: int) -> None:
        if done == 1 or done == total or done % 64 == 0:
            bar.update(task, completed=done, total=total)

    with bar:
        yield update


@app.command("list")
def list_() -> None:
    """Table of the datasets found under the datasets folder."""
    root = datasets_root()
    table = Table(title=f"datasets in {root}")
    for column in ("id", "version", "protocol", "train", "test", "test episodes"):
        table.add_column(column, justify="left" if column == "id" else "right")
    broken = []
    for name in list_datasets(root):
        try:
            ds = load_dataset(name, root)
        except DatasetError as exc:
            broken.append(str(exc))
            table.add_row(name, "?", "?", "?", "?", "invalid manifest")
            continue
        m = ds.manifest
        table.add_row(
            m.id,
            str(m.version),
            m.protocol,
            str(ds.split_size("train")),
            str(ds.split_size("test")),
            str(ds.n_episodes("test")),
        )
    out.print(table)
    if broken:
        for message in broken:
            err.print(f"[bold red]error:[/] {escape(message)}")
        raise typer.Exit(1)


@app.command()
def show(
    name: NameArg,
    split: Annotated[str, typer.Option(help="train or test.")] = "test",
    map_index: Annotated[
        int | None, typer.Option("--map", help="Show this map only (index within the split).")
    ] = None,
    png: Annotated[
        Path | None, typer.Option(help="With --map: write a PNG of the map to this file.")
    ] = None,
) -> None:
    """Summary of a dataset and a table of the maps of one split."""
    ds = _load(name)
    if split not in SPLITS:
        raise _fail(f"--split must be one of {', '.join(SPLITS)}, not {split!r}")
    n = ds.split_size(split)
    if map_index is not None and not 0 <= map_index < n:
        raise _fail(f"--map {map_index} is out of range: {ds.id} {split} has maps 0..{n - 1}")
    if png is not None and map_index is None:
        raise _fail("--png needs --map to say which map to draw")
    m = ds.manifest
    g = m.generator
    out.print(
        f"[bold]{escape(m.id)}[/] (version {m.version}, protocol {m.protocol}): "
        f"{escape(m.description)}"
    )
    out.print(
        f"generator {escape(g.describe())}, seed {g.seed}; {g.n_train} train, {g.n_test} test"
    )
    r = m.rules
    out.print(
        f"rules: {r.n_robots} robots, r_s={r.sensor_range}, r_c={r.comm_range}, radio down "
        f"{r.radio_down_steps} steps, t_max={r.t_max}, messages <= {r.message_bytes} B"
    )
    conditions = ", ".join(
        f"{c.name} (p_comm={c.p_comm}, p_scan={c.p_scan}, p_act={c.p_act})" for c in m.conditions
    )
    out.print(f"conditions: {conditions}")
    out.print(
        f"starts: {', '.join(m.start_corners)}; {m.replicates} replicates; "
        f"{ds.n_episodes(split)} {split} episodes"
    )
    table = Table(title=f"{m.id} {split} maps")
    for column in ("map", "density", "obstacles", "explorable", "rejected draws", "file"):
        table.add_column(column, justify="left" if column == "file" else "right")
    indices = range(n) if map_index is None else [map_index]
    for i in indices:
        rec = ds.record(split, i)
        table.add_row(
            str(i),
            f"{rec.density:.4f}",
            str(rec.obstacles),
            str(rec.explorable),
            str(rec.rejected),
            rec.path,
        )
    out.print(table)
    if map_index is not None:
        try:
            grid = ds.map(split, map_index)
        except DatasetError as exc:
            raise _fail(str(exc), 1) from None
        if png is None:
            out.print(
                ds.root.joinpath(ds.record(split, map_index).path).read_text(), end="", markup=False
            )
        else:
            from benchmark.render import save_map_png

            save_map_png(grid, png, title=f"{m.id} {split} map {map_index}")
            out.print(f"wrote {png}")


@app.command()
def verify(name: NameArg) -> None:
    """Re-hash every file, re-check every map, regenerate every failure schedule.

    Exit code 0 when everything matches the manifest, 1 with one line per problem otherwise.
    """
    ds = _load(name)
    try:
        with _progress("regenerating schedules") as progress:
            ds.verify(progress)
    except DatasetError as exc:
        lines = str(exc).splitlines()
        err.print(f"[bold red]FAILED[/] {escape(lines[0])}")
        for line in lines[1:]:
            err.print(f"  {escape(line)}")
        raise typer.Exit(1) from None
    m = ds.manifest
    out.print(
        f"[bold green]OK[/] {escape(m.id)}: {len(m.files)} files, "
        f"{ds.split_size('train')} train + {ds.split_size('test')} test maps, "
        f"{len(m.schedules)} failure schedules ({ds.n_episodes('test')} test episodes) "
        f"match {MANIFEST_NAME}"
    )


@app.command()
def build(
    name: NameArg,
    out_dir: Annotated[
        Path | None,
        typer.Option("--out", help="Build here (must not exist or be empty); default: a temp dir."),
    ] = None,
    freeze: Annotated[
        bool,
        typer.Option(
            help="Create a new frozen dataset from its definition in code (benchmark.dataset."
            "generate.SPECS), into the datasets folder or --out; never overwrites."
        ),
    ] = False,
) -> None:
    """Rebuild a dataset from its frozen manifest and prove it byte-identical to the frozen copy."""
    if freeze:
        _freeze(name, out_dir)
        return
    ds = _load(name)
    try:
        with _progress("rebuilding") as progress:
            problems = rebuild_and_compare(ds.root, out_dir, progress)
    except DatasetError as exc:
        raise _fail(str(exc), 1) from None
    where = "a temporary folder" if out_dir is None else str(out_dir)
    if problems:
        err.print(f"[bold red]DIFFERENT[/] rebuilding {escape(ds.id)} in {escape(where)}:")
        for line in problems:
            err.print(f"  {escape(line)}")
        raise typer.Exit(1)
    n_files = len(ds.manifest.files) + 1
    out.print(
        f"[bold green]IDENTICAL[/] {escape(ds.id)}: rebuilt in {escape(where)} from its manifest, "
        f"all {n_files} files (maps and {MANIFEST_NAME}) byte-identical to {escape(str(ds.root))}"
    )


def _freeze(name: str, out_dir: Path | None) -> None:
    if name not in SPECS:
        raise _fail(f"no definition of {name!r} to freeze; defined: {', '.join(sorted(SPECS))}")
    target = datasets_root() / name if out_dir is None else out_dir
    if target.exists():
        raise _fail(
            f"{target} already exists; a frozen dataset never changes (a fix is a new version)"
        )
    try:
        with _progress(f"freezing {name}") as progress:
            build_dataset(SPECS[name], target, progress)
        ds = load_dataset(target, verify=True)
    except DatasetError as exc:
        raise _fail(str(exc), 1) from None
    out.print(
        f"[bold green]FROZEN[/] {escape(name)} in {escape(str(target))}: {len(ds.manifest.files)} "
        f"map files, {len(ds.manifest.schedules)} schedule digests; commit it and never edit it"
    )


@app.command("import")
def import_(
    src: Annotated[Path, typer.Argument(help="Folder of maps (.png, .npy, .txt; train/ test/).")],
    name: Annotated[str, typer.Option(help="Dataset id, or a name that becomes <name>-v1.")],
    out_dir: Annotated[
        Path | None,
        typer.Option("--out", help="Write here (default: the datasets folder)."),
    ] = None,
    conditions: Annotated[
        str, typer.Option(help="all (ideal + usar), ideal (no failures) or usar.")
    ] = "all",
    corners: Annotated[
        str, typer.Option(help=f"Comma-separated start corners ({', '.join(START_CORNERS)}).")
    ] = ",".join(START_CORNERS),
    replicates: Annotated[int, typer.Option(help="Failure schedules per episode.")] = 3,
    t_max: Annotated[
        int | None, typer.Option(help="Last step (default: max(300, 3/4 of the cells)).")
    ] = None,
    seed: Annotated[int | None, typer.Option(help="Dataset seed (default: from the id).")] = None,
    repair: Annotated[
        bool, typer.Option(help="Clear start cells and fill walled-off cells, not refuse.")
    ] = False,
) -> None:
    """Freeze a folder of your own maps as a dataset that every command can use."""
    from benchmark.dataset.importer import ImportOptions, dataset_id, import_dataset
    from benchmark.dataset.manifest import ImportedGenerator

    try:
        id_ = dataset_id(name)
        target = datasets_root() / id_ if out_dir is None else out_dir
        if target.exists():
            raise DatasetError(f"{target} already exists; a frozen dataset never changes")
        options = ImportOptions(
            conditions=conditions,
            start_corners=tuple(c.strip() for c in corners.split(",") if c.strip()),
            replicates=replicates,
            t_max=t_max,
            seed=seed,
            repair=repair,
        )
        with _progress(f"importing {id_}") as progress:
            import_dataset(src, id_, target, options, progress)
        ds = load_dataset(target, verify=True)
    except (DatasetError, ValueError) as exc:
        lines = str(exc).splitlines()
        err.print(f"[bold red]error:[/] {escape(lines[0])}")
        for line in lines[1:]:
            err.print(f"  {escape(line)}")
        raise typer.Exit(1) from None
    m = ds.manifest
    g = m.generator
    assert isinstance(g, ImportedGenerator)
    repaired = [e.source for e in (*g.train, *g.test) if e.repaired]
    out.print(
        f"[bold green]IMPORTED[/] {escape(m.id)} in {escape(str(target))}: "
        f"{ds.split_size('train')} train + {ds.split_size('test')} test maps, "
        f"{ds.n_episodes('test')} test episodes"
        + (f"; repaired: {escape(', '.join(repaired))}" if repaired else "")
    )
    if target.resolve().parent != datasets_root():
        out.print(
            f"to use it by id with run, verify and score: MRE_BENCH_DATASETS={target.parent} "
            f"(datasets are found by id in one folder)"
        )


@app.command()
def speed(
    names: Annotated[
        list[str] | None, typer.Argument(help="Dataset ids (default: every dataset found).")
    ] = None,
    protocol: Annotated[
        str | None,
        typer.Option(
            help="Also time the full test protocol of these baselines (comma-separated names, "
            "or 'all'), one process each pass."
        ),
    ] = None,
    every: Annotated[int, typer.Option(min=1, help="Time every N-th test episode only.")] = 1,
) -> None:
    """Team-steps per second of Nearest Frontier on each track, by map size; full protocols."""
    from benchmark import PACKAGE_ROOT
    from benchmark.harness.submission import SubmissionError, load_submission
    from benchmark.perf.tracks import protocol_time, track_rates

    baselines = PACKAGE_ROOT / "baselines"
    try:
        datasets = [load_dataset(n) for n in (names or list_datasets())]
        nf = load_submission(baselines / "nearest_frontier").factory
        chosen = [] if protocol is None else (
            sorted(p.parent.name for p in baselines.glob("*/submission.toml"))
            if protocol == "all" else [n.strip() for n in protocol.split(",") if n.strip()]
        )  # fmt: skip
        for n in chosen:
            if not (baselines / n).is_dir():
                raise SubmissionError(f"--protocol: no baseline {n!r} in {baselines}")
    except (DatasetError, SubmissionError) as exc:
        raise _fail(str(exc), 1) from None
    table = Table(title="nearest frontier per track (single process, median of 3 passes)")
    for column in ("track and map size", "episodes", "team-steps", "seconds", "team-steps/s"):
        table.add_column(column, justify="left" if column.startswith("track") else "right")
    for ds in datasets:
        for rate in track_rates(ds, nf, "nearest frontier", every=every):
            table.add_row(rate.label, str(rate.episodes), str(rate.team_steps),
                          f"{rate.seconds:.2f}", f"{rate.per_second:,.0f}")  # fmt: skip
    out.print(table)
    if not chosen:
        return
    times = Table(title="full test protocol, one pass in one process")
    for column in ("baseline", "track", "episodes", "team-steps", "seconds", "team-steps/s"):
        times.add_column(column, justify="left" if column in ("baseline", "track") else "right")
    for ds in datasets:
        for n in chosen:
            try:
                t = protocol_time(baselines / n, ds)
            except SubmissionError as exc:
                err.print(f"[bold red]skipped[/] {escape(n)}: {escape(str(exc))}")
                continue
            times.add_row(t.submission, t.dataset, str(t.episodes), str(t.team_steps),
                          f"{t.seconds:.1f}", f"{t.team_steps / t.seconds:,.0f}")  # fmt: skip
    out.print(times)


@app.command()
def sheet(
    name: NameArg,
    png: Annotated[Path, typer.Option(help="PNG file to write.")],
    split: Annotated[str, typer.Option(help="train or test.")] = "test",
    count: Annotated[int, typer.Option(min=1, help="Maps to draw, from index 0.")] = 10,
    columns: Annotated[int, typer.Option(min=1, help="Maps per row.")] = 5,
) -> None:
    """A sheet of a split's maps side by side (the figures of docs/datasets.md)."""
    from benchmark.render import save_map_sheet

    ds = _load(name)
    if split not in SPLITS:
        raise _fail(f"--split must be one of {', '.join(SPLITS)}, not {split!r}")
    indices = range(min(count, ds.split_size(split)))
    try:
        grids = [ds.map(split, i) for i in indices]
    except DatasetError as exc:
        raise _fail(str(exc), 1) from None
    titles = [
        f"{split} {i}: {g.shape[0]}x{g.shape[1]}, {g.mean():.0%} walls"
        for i, g in zip(indices, grids, strict=True)
    ]
    save_map_sheet(grids, png, titles, columns)
    out.print(f"wrote {png}")
