"""The folder layout is the architecture: layers hold, submissions use only the public interface,
modules and functions stay readable (``docs/architecture.md``)."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from architecture import (
    LAYER_OF,
    LAYERS,
    METHOD_PACKAGES,
    import_cycles,
    layering_violations,
    method_crossings,
    package_imports,
    private_imports,
    submission_violations,
    unit_of,
)

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "benchmark"
SUBMISSIONS = sorted(
    p.parent
    for pattern in ("baselines/*/submission.toml", "submissions/*/submission.toml")
    for p in ROOT.glob(pattern)
)
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60
LONG_REASON = "# Why this is long:"


def test_every_subpackage_has_a_layer_and_a_docstring() -> None:
    for init in sorted(PACKAGE.glob("*/__init__.py")):
        name = f"benchmark.{init.parent.name}"
        assert name in LAYER_OF, f"{name} is in no layer of tests/architecture.py"
        doc = ast.get_docstring(ast.parse(init.read_text()))
        assert doc and len(doc.split()) >= 15, f"{init}: say what lives here and who imports it"
    assert ast.get_docstring(ast.parse((PACKAGE / "__init__.py").read_text()))


def test_no_import_reaches_up_a_layer() -> None:
    assert layering_violations(PACKAGE) == []


def test_the_checker_catches_an_upward_or_sideways_import(tmp_path: Path) -> None:
    fake = tmp_path / "benchmark"
    for sub in ("sim", "harness", "envs", "api"):
        (fake / sub).mkdir(parents=True)
        (fake / sub / "__init__.py").write_text('"""x"""\n')
    (fake / "__init__.py").write_text("")
    (fake / "sim" / "world.py").write_text(
        "def f():\n    from benchmark.harness import runner\n    return runner\n"
    )
    (fake / "envs" / "env.py").write_text("from ..harness import records\n")
    (fake / "harness" / "ok.py").write_text("from benchmark.sim import world\nfrom . import x\n")
    (fake / "api" / "old.py").write_text("import benchmark.policy\n")
    problems = layering_violations(fake)
    assert len(problems) == 3, problems
    assert any(p.startswith("benchmark.sim.world:2 imports benchmark.harness") for p in problems)
    assert any(p.startswith("benchmark.envs.env:1 imports benchmark.harness ") for p in problems)
    assert any("deprecated alias benchmark.policy" in p for p in problems)


def _tree(root: Path, files: dict[str, str]) -> Path:
    """A made-up ``benchmark`` package under ``root``: each path's text, every folder a package."""
    fake = root / "benchmark"
    for rel, text in {"__init__.py": "", **files}.items():
        path = fake / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        for folder in path.relative_to(fake).parents:
            init = fake / folder / "__init__.py"
            if not init.exists():
                init.write_text('"""x"""\n')
        path.write_text(text)
    return fake


def test_no_import_circle() -> None:
    assert import_cycles(PACKAGE) == []


def test_the_cycle_checker_finds_a_circle_through_a_function(tmp_path: Path) -> None:
    fake = _tree(tmp_path, {
        "cli/a.py": "from benchmark.cli.b import f\n",
        "cli/b.py": "def f():\n    from benchmark.cli import a\n    return a\n",
        "cli/c.py": "from . import a\n",  # into the circle, not part of it
        "sim/x.py": "from .y import g\n",
        "sim/y.py": "def g():\n    from benchmark.sim import x\n    return x\n",
    })  # fmt: skip
    assert import_cycles(fake) == [
        ["benchmark.cli.a", "benchmark.cli.b"],
        ["benchmark.sim.x", "benchmark.sim.y"],
    ]


def test_learned_methods_do_not_import_each_other() -> None:
    assert method_crossings(PACKAGE) == []
    learning = [i for i in package_imports(PACKAGE) if unit_of(i.source) == "benchmark.learning"]
    assert learning, "the reader found no import in benchmark.learning"
    assert not {unit_of(i.target) for i in learning} & set(METHOD_PACKAGES)


def test_the_method_checker_objects_to_one_method_in_another(tmp_path: Path) -> None:
    fake = _tree(tmp_path, {
        "mappo/acting.py": "def f():\n    from benchmark.dme_drl.acting import g\n    return g\n",
        "dme_drl/acting.py": "from benchmark.learning.tracks import track_weights\n",
        "learning/tracks.py": "",
    })  # fmt: skip
    assert method_crossings(fake) == ["benchmark.mappo.acting:2 imports benchmark.dme_drl.acting"]


def test_no_private_name_crosses_a_unit() -> None:
    assert private_imports(PACKAGE) == []


def test_the_private_checker_objects_to_another_units_underscore_names(tmp_path: Path) -> None:
    fake = _tree(tmp_path, {
        "leaderboard/style.py": "from benchmark.leaderboard.plots import _save, label\n",
        "leaderboard/plots.py": "def _save(): ...\ndef label(): ...\n",
        "dme_drl/curves.py": "def f():\n    from benchmark.leaderboard.plots import _save\n",
        "perf/x.py": "from benchmark.render import _impl\nimport benchmark.sim._kernels\n",
        "cli/__main__.py": "from benchmark.cli.app import __doc__\n",
    })  # fmt: skip
    assert private_imports(fake) == [
        "benchmark.dme_drl.curves:2 imports _save of benchmark.leaderboard.plots",
        "benchmark.perf.x:1 imports _impl of benchmark.render",
        "benchmark.perf.x:2 imports _kernels of benchmark.sim._kernels",
    ]


def test_the_simulator_never_loads_the_tooling() -> None:
    # At run time too: importing and playing an episode pulls in no runner, scoring or CLI.
    code = textwrap.dedent(
        """
        import json, sys
        import benchmark.sim.episode, benchmark.sim.world, benchmark.sim.metrics
        print(json.dumps(sorted(m for m in sys.modules if m.startswith("benchmark."))))
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = {unit_of(m) for m in json.loads(out.stdout)}
    assert loaded <= {"benchmark", "benchmark.api", "benchmark.sim"}, loaded
    sim = [i for i in package_imports(PACKAGE) if unit_of(i.source) == "benchmark.sim"]
    assert sim, "the reader found no import in benchmark.sim"
    assert {unit_of(i.target) for i in sim} <= {"benchmark", "benchmark.api", "benchmark.sim"}


def test_the_public_interface_imports_nothing_above_it() -> None:
    api = [i for i in package_imports(PACKAGE) if unit_of(i.source) == "benchmark.api"]
    assert {unit_of(i.target) for i in api} <= {"benchmark.api"}


@pytest.mark.parametrize("folder", SUBMISSIONS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_submissions_import_only_the_public_interface(folder: Path) -> None:
    assert submission_violations(folder) == []


def test_the_submission_checker_objects_to_the_simulator(tmp_path: Path) -> None:
    folder = tmp_path / "submissions" / "sneaky"
    folder.mkdir(parents=True)
    (folder / "policy.py").write_text(
        "from benchmark.api import Action\nfrom benchmark.sim.world import World\n"
    )
    assert submission_violations(folder) == [
        f"{folder / 'policy.py'}:2 imports benchmark.sim.world"
    ]


def test_old_public_paths_still_work() -> None:
    import importlib

    import benchmark.api.planning as planning
    import benchmark.api.policy as policy

    for name in ("benchmark.planning", "benchmark.policy"):
        sys.modules.pop(name, None)
    with pytest.warns(DeprecationWarning, match="benchmark.policy is deprecated"):
        old_policy = importlib.import_module("benchmark.policy")
    with pytest.warns(DeprecationWarning, match="benchmark.planning is deprecated"):
        old_planning = importlib.import_module("benchmark.planning")

    assert old_policy.Action is policy.Action and old_policy.Observation is policy.Observation
    assert old_planning.nearest_frontier is planning.nearest_frontier
    from benchmark.api import Action, nearest_frontier

    assert Action is policy.Action and nearest_frontier is planning.nearest_frontier


def _long_functions(path: Path) -> list[str]:
    lines = path.read_text().split("\n")
    out = []
    for node in ast.walk(ast.parse("\n".join(lines))):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            length = (node.end_lineno or node.lineno) - node.lineno + 1
            if length <= MAX_FUNCTION_LINES:
                continue
            head = lines[node.lineno - 1 : node.body[min(1, len(node.body) - 1)].lineno + 1]
            if not any(line.strip().startswith(LONG_REASON) for line in head):
                out.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({length} lines)")
    return out


def test_modules_and_functions_stay_readable() -> None:
    too_long = []
    for p in sorted(PACKAGE.rglob("*.py")):
        n = len(p.read_text().splitlines())
        if n > MAX_MODULE_LINES:
            too_long.append(f"{p.relative_to(ROOT)} ({n} lines)")
    long_functions = [f for p in sorted(PACKAGE.rglob("*.py")) for f in _long_functions(p)]
    assert too_long == [] and long_functions == [], (too_long, long_functions)


def test_layers_are_listed_once() -> None:
    units = [u for layer in LAYERS for u in layer]
    assert len(units) == len(set(units))
