"""``mre-bench dataset``: list, inspect, verify, rebuild and freeze datasets.

A thin layer over :mod:`benchmark.dataset`; every check here is a library function too.
``import`` lives in :mod:`benchmark.cli.dataset_import`, the helpers all share in
:mod:`benchmark.cli.dataset_common`; this module registers every command, in ``--help`` order.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.markup import escape
from rich.table import Table

from benchmark.cli.dataset_common import (
    NameArg,
    err,
    fail,
    load,
    out,
    print_lines,
    show_progress,
    split_sizes,
)
from benchmark.cli.dataset_import import import_
from benchmark.cli.options import SplitOption

if TYPE_CHECKING:
    from benchmark.dataset import Dataset

app = typer.Typer(
    help="List, inspect, verify and rebuild the frozen datasets.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)


def list_() -> None:
    """Table of the datasets found under the datasets folder."""
    from benchmark.dataset import DatasetError, datasets_root, list_datasets, load_dataset

    root = datasets_root()
    table = Table(title=f"datasets in {root}")
    for column in ("id", "version", "protocol", "train", "validation", "test", "test episodes"):
        table.add_column(column, justify="left" if column == "id" else "right")
    broken = []
    for name in list_datasets(root):
        try:
            ds = load_dataset(name, root)
        except DatasetError as exc:
            broken.append(str(exc))
            table.add_row(name, "?", "?", "?", "?", "?", "invalid manifest")
            continue
        m = ds.manifest
        table.add_row(
            m.id,
            str(m.version),
            m.protocol,
            str(ds.split_size("train")),
            str(ds.split_size("validation")),
            str(ds.split_size("test")),
            str(ds.n_episodes("test")),
        )
    out.print(table)
    if broken:
        for message in broken:
            err.print(f"[bold red]error:[/] {escape(message)}")
        raise typer.Exit(1)


def show(
    name: NameArg,
    split: SplitOption = "test",
    map_index: Annotated[
        int | None, typer.Option("--map", help="Show this map only (index within the split).")
    ] = None,
    png: Annotated[
        Path | None, typer.Option(help="With --map: write a PNG of the map to this file.")
    ] = None,
) -> None:
    """Summary of a dataset and a table of the maps of one split."""
    from benchmark.dataset import SPLITS

    ds = load(name)
    if split not in SPLITS:
        raise fail(f"--split must be one of {', '.join(SPLITS)}, not {split!r}")
    n = ds.split_size(split)
    if map_index is not None and not 0 <= map_index < n:
        raise fail(f"--map {map_index} is out of range: {ds.id} {split} has maps 0..{n - 1}")
    if png is not None and map_index is None:
        raise fail("--png needs --map to say which map to draw")
    _print_summary(ds, split)
    out.print(_maps_table(ds, split, range(n) if map_index is None else [map_index]))
    if map_index is not None:
        _show_map(ds, split, map_index, png)


def _print_summary(ds: Dataset, split: str) -> None:
    """The manifest in a few lines: id, generator, rules, conditions, starts and episodes."""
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


def _maps_table(ds: Dataset, split: str, indices: Iterable[int]) -> Table:
    table = Table(title=f"{ds.manifest.id} {split} maps")
    for column in ("map", "density", "obstacles", "explorable", "rejected draws", "file"):
        table.add_column(column, justify="left" if column == "file" else "right")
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
    return table


def _show_map(ds: Dataset, split: str, map_index: int, png: Path | None) -> None:
    """Print one map's text file, or draw it into ``png``; a map that fails its checks exits 1."""
    from benchmark.dataset import DatasetError

    try:
        grid = ds.map(split, map_index)
    except DatasetError as exc:
        raise fail(str(exc), 1) from None
    if png is None:
        out.print(
            ds.root.joinpath(ds.record(split, map_index).path).read_text(), end="", markup=False
        )
    else:
        from benchmark.render import save_map_png

        save_map_png(grid, png, title=f"{ds.manifest.id} {split} map {map_index}")
        out.print(f"wrote {png}")


def verify(name: NameArg) -> None:
    """Re-hash every file, re-check every map, regenerate every failure schedule.

    Exit code 0 when everything matches the manifest, 1 with one line per problem otherwise.
    """
    from benchmark.dataset import MANIFEST_NAME, DatasetError

    ds = load(name)
    try:
        with show_progress("regenerating schedules") as progress:
            ds.verify(progress)
    except DatasetError as exc:
        print_lines("FAILED", str(exc))
        raise typer.Exit(1) from None
    m = ds.manifest
    out.print(
        f"[bold green]OK[/] {escape(m.id)}: {len(m.files)} files, "
        f"{split_sizes(ds)}, "
        f"{len(m.schedules)} failure schedules ({ds.n_episodes('test')} test episodes) "
        f"match {MANIFEST_NAME}"
    )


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
    from benchmark.dataset import MANIFEST_NAME, DatasetError, rebuild_and_compare

    if freeze:
        _freeze(name, out_dir)
        return
    ds = load(name)
    try:
        with show_progress("rebuilding") as progress:
            problems = rebuild_and_compare(ds.root, out_dir, progress)
    except DatasetError as exc:
        raise fail(str(exc), 1) from None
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
    from benchmark.dataset import SPECS, DatasetError, build_dataset, datasets_root, load_dataset

    if name not in SPECS:
        raise fail(f"no definition of {name!r} to freeze; defined: {', '.join(sorted(SPECS))}")
    target = datasets_root() / name if out_dir is None else out_dir
    if target.exists():
        raise fail(
            f"{target} already exists; a frozen dataset never changes (a fix is a new version)"
        )
    try:
        with show_progress(f"freezing {name}") as progress:
            build_dataset(SPECS[name], target, progress)
        ds = load_dataset(target, verify=True)
    except DatasetError as exc:
        raise fail(str(exc), 1) from None
    out.print(
        f"[bold green]FROZEN[/] {escape(name)} in {escape(str(target))}: {len(ds.manifest.files)} "
        f"map files, {len(ds.manifest.schedules)} schedule digests; commit it and never edit it"
    )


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
    from benchmark.dataset import DatasetError, list_datasets, load_dataset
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
        raise fail(str(exc), 1) from None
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


def sheet(
    name: NameArg,
    png: Annotated[Path, typer.Option(help="PNG file to write.")],
    split: SplitOption = "test",
    count: Annotated[int, typer.Option(min=1, help="Maps to draw, from index 0.")] = 10,
    columns: Annotated[int, typer.Option(min=1, help="Maps per row.")] = 5,
) -> None:
    """A sheet of a split's maps side by side (the figures of docs/datasets.md)."""
    from benchmark.dataset import SPLITS, DatasetError
    from benchmark.render import save_map_sheet

    ds = load(name)
    if split not in SPLITS:
        raise fail(f"--split must be one of {', '.join(SPLITS)}, not {split!r}")
    indices = range(min(count, ds.split_size(split)))
    try:
        grids = [ds.map(split, i) for i in indices]
    except DatasetError as exc:
        raise fail(str(exc), 1) from None
    titles = [
        f"{split} {i}: {g.shape[0]}x{g.shape[1]}, {g.mean():.0%} walls"
        for i, g in zip(indices, grids, strict=True)
    ]
    save_map_sheet(grids, png, titles, columns)
    out.print(f"wrote {png}")


app.command("list")(list_)
app.command("show")(show)
app.command("verify")(verify)
app.command("build")(build)
app.command("import")(import_)
app.command("speed")(speed)
app.command("sheet")(sheet)
