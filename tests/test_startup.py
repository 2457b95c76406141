"""Start-up stays light: the command line and the public interface import their libraries lazily.

A command imports what it runs, so ``mre-bench --help`` and an argument error never load numba
(and its caches), torch, matplotlib or the pydantic models of the datasets. Each check runs in a
fresh interpreter and reads ``sys.modules``: a module-level import added anywhere on the path
fails it. (Speed itself is measured by ``mre-bench perf``, not here.)
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Heavy libraries no start-up path may load. Pydantic is checked only where typer does not load
# it itself (typer 0.29 builds a command's parameters, and words their errors, with it).
HEAVY = ("numba", "numpy", "torch", "matplotlib", "pandas", "PIL", "jinja2", "pettingzoo")
# The only modules of the package outside the command line that start-up may load.
LIGHT = {
    "benchmark",
    "benchmark.api",
    "benchmark.api.protocol",
    "benchmark.api.text",
    "benchmark.numerics",
}
"""Modules that import only the standard library (``numerics``: a few environment variables)."""


def _loaded(code: str) -> list[str]:
    """The modules a fresh interpreter holds after ``code``, printed at exit as one JSON line."""
    prelude = (
        "import atexit, json, sys\n"
        "atexit.register(lambda: print('MODULES ' + json.dumps(sorted(sys.modules))))\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", prelude + textwrap.dedent(code)],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    lines = [line for line in run.stdout.splitlines() if line.startswith("MODULES ")]
    assert lines, run.stdout + run.stderr
    return json.loads(lines[-1].removeprefix("MODULES "))


def _too_heavy(modules: list[str], heavy: tuple[str, ...]) -> list[str]:
    tops = {m.split(".")[0] for m in modules}
    ours = {m for m in modules if m.startswith("benchmark") and not m.startswith("benchmark.cli")}
    return sorted({*(tops & set(heavy)), *(ours - LIGHT)})


def test_importing_the_command_line_loads_no_library() -> None:
    modules = _loaded("import benchmark.cli.app")
    assert "benchmark.cli.app" in modules
    assert _too_heavy(modules, (*HEAVY, "pydantic")) == []


@pytest.mark.parametrize(
    ("argv", "heavy"),
    [
        (["--help"], (*HEAVY, "pydantic")),
        (["run", "--help"], HEAVY),
        (["dataset", "--help"], HEAVY),
        (["run", "baselines/nearest_frontier", "--limit", "0"], HEAVY),
        (["episode", "baselines/nearest_frontier", "--map", "x"], HEAVY),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) else None,
)
def test_help_and_argument_errors_load_no_library(argv: list[str], heavy: tuple[str, ...]) -> None:
    modules = _loaded(
        f"""
        sys.argv = ["mre-bench", *{argv!r}]
        from benchmark.cli import main
        main()
        """
    )
    assert "benchmark.cli.app" in modules
    assert _too_heavy(modules, heavy) == []


def test_the_public_interface_loads_its_modules_on_first_use() -> None:
    modules = _loaded("import benchmark.api\nfrom benchmark.api import START_CORNERS, Rules")
    assert "numba" not in modules and "benchmark.api.planning" not in modules
    modules = _loaded("from benchmark.api import nearest_frontier")
    assert {"numba", "benchmark.api.planning", "benchmark.api.search"} <= set(modules)


def test_every_name_the_interface_lists_is_its_module_s_object() -> None:
    import importlib

    import benchmark.api as api

    for module, names in api._SOURCES.items():
        source = importlib.import_module(f"benchmark.api.{module}")
        for name in names:
            assert getattr(api, name) is getattr(source, name), name
    assert sorted(api.__all__) == sorted(api._MODULE_OF)
    assert set(api.__all__) <= set(dir(api))
    star: dict[str, object] = {}
    exec("from benchmark.api import *", star)
    assert set(api.__all__) <= set(star)
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        _ = api.no_such_name  # type: ignore[attr-defined]
