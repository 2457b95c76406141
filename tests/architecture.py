"""The package's layers, as ``docs/architecture.md`` draws them, and a reader of its imports.

Kept apart from the tests so that the tests can also feed the checker a made-up tree and see it
object.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

# Lowest first. A module may import its own unit and any unit of a lower layer, nothing else;
# units that share a layer do not import each other.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("benchmark", "benchmark.validation"),
    ("benchmark.api",),
    ("benchmark.sim",),
    ("benchmark.render", "benchmark.dataset"),
    ("benchmark.envs", "benchmark.harness"),
    ("benchmark.scoring",),
    ("benchmark.leaderboard",),
    ("benchmark.dme_drl",),
    ("benchmark.mappo",),
    ("benchmark.perf",),
    ("benchmark.cli",),
    ("benchmark.__main__",),
)

# Old public paths, re-exporting benchmark.api for submissions written against 1.x; the package
# itself never imports them.
DEPRECATED_ALIASES = frozenset(
    {"benchmark.geometry", "benchmark.planning", "benchmark.policy", "benchmark.protocol"}
)

PUBLIC_INTERFACE = "benchmark.api"

# A bundled learned method may also import its own training package (its policy.py is a thin
# shell over the code that trains it); contributed submissions may not.
OWN_METHOD_PACKAGE = {"dme_drl": "benchmark.dme_drl", "mappo": "benchmark.mappo"}


def unit_of(module: str) -> str:
    """The layer unit a dotted module name belongs to: its top subpackage, or a root module."""
    parts = module.split(".")
    if len(parts) == 1:
        return "benchmark"
    name = ".".join(parts[:2])
    return name if name in LAYER_OF else "benchmark"


LAYER_OF: dict[str, int] = {unit: i for i, units in enumerate(LAYERS) for unit in units}
for _alias in DEPRECATED_ALIASES:
    LAYER_OF[_alias] = LAYER_OF[PUBLIC_INTERFACE]


@dataclass(frozen=True)
class Import:
    source: str  # dotted name of the importing module
    target: str  # dotted name of the imported module (or package)
    line: int


def module_name(root: Path, path: Path) -> str:
    rel = path.relative_to(root.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(source: str, module: str, is_package: bool, path: Path) -> Iterator[Import]:
    """Every ``benchmark`` import of a module, at any depth (inside functions too)."""
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(source, filename=str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "benchmark":
                    yield Import(module, alias.name, node.lineno)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module or ""
            if target.split(".")[0] != "benchmark":
                continue
            if target == "benchmark":
                # ``from benchmark import sim`` names a subpackage; ``PACKAGE_ROOT`` is the root's.
                for alias in node.names:
                    sub = f"benchmark.{alias.name}"
                    yield Import(
                        module, sub if unit_of(sub) != "benchmark" else target, node.lineno
                    )
            else:
                yield Import(module, target, node.lineno)


def package_imports(root: Path) -> Iterator[Import]:
    for path in sorted(root.rglob("*.py")):
        name = module_name(root, path)
        yield from imports_of(path.read_text(), name, path.name == "__init__.py", path)


def layering_violations(root: Path) -> list[str]:
    """Imports of ``root`` (the ``benchmark`` folder) that break the layers, one line each."""
    problems = []
    for imp in package_imports(root):
        src, dst = unit_of(imp.source), unit_of(imp.target)
        if imp.source in DEPRECATED_ALIASES:
            src = imp.source
        if imp.target in DEPRECATED_ALIASES and imp.source not in DEPRECATED_ALIASES:
            problems.append(f"{imp.source}:{imp.line} imports the deprecated alias {imp.target}")
            continue
        if src == dst or imp.source in DEPRECATED_ALIASES:
            continue
        if LAYER_OF[dst] >= LAYER_OF[src]:
            problems.append(
                f"{imp.source}:{imp.line} imports {imp.target} "
                f"(layer {LAYER_OF[dst]} {dst}) from layer {LAYER_OF[src]} {src}"
            )
    return problems


def submission_violations(folder: Path) -> list[str]:
    """``benchmark`` imports of a submission folder's code outside the public interface."""
    allowed = [PUBLIC_INTERFACE, *DEPRECATED_ALIASES]
    if folder.parent.name == "baselines" and folder.name in OWN_METHOD_PACKAGE:
        allowed.append(OWN_METHOD_PACKAGE[folder.name])
    problems = []
    for path in sorted(folder.rglob("*.py")):
        for imp in imports_of(path.read_text(), path.stem, False, path):
            if not any(imp.target == a or imp.target.startswith(a + ".") for a in allowed):
                problems.append(f"{path}:{imp.line} imports {imp.target}")
    return problems
