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
    ("benchmark.leaderboard", "benchmark.learning"),
    ("benchmark.dme_drl", "benchmark.mappo", "benchmark.perf"),
    ("benchmark.cli",),
    ("benchmark.__main__",),
)

# Old public paths, re-exporting benchmark.api for submissions written against 1.x; the package
# itself never imports them.
DEPRECATED_ALIASES = frozenset(
    {"benchmark.geometry", "benchmark.planning", "benchmark.policy", "benchmark.protocol"}
)

PUBLIC_INTERFACE = "benchmark.api"

# The learned methods' packages: side by side above what they share (benchmark.learning), never
# importing each other.
METHOD_PACKAGES = ("benchmark.dme_drl", "benchmark.mappo")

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
    names: tuple[str, ...] = ()  # what ``from target import ...`` takes (empty for ``import``)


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
                        module,
                        sub if unit_of(sub) != "benchmark" else target,
                        node.lineno,
                        (alias.name,),
                    )
            else:
                yield Import(module, target, node.lineno, tuple(a.name for a in node.names))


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


def module_graph(root: Path) -> dict[str, set[str]]:
    """Each module of ``root`` and the modules of ``root`` it imports, at any depth: ``from P
    import n`` is an edge to the module ``P.n`` where there is one, else to ``P``."""
    modules = {module_name(root, path) for path in root.rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for imp in package_imports(root):
        targets = {f"{imp.target}.{n}" for n in imp.names} & modules or {imp.target}
        graph[imp.source] |= (targets & modules) - {imp.source}
    return graph


def import_cycles(root: Path) -> list[list[str]]:
    """The groups of modules of ``root`` that import each other round a circle (the strongly
    connected components of :func:`module_graph` with more than one module), each sorted."""
    graph = module_graph(root)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(module: str) -> None:  # Tarjan's algorithm
        index[module] = low[module] = len(index)
        stack.append(module)
        for target in sorted(graph[module]):
            if target not in index:
                visit(target)
                low[module] = min(low[module], low[target])
            elif target in stack:
                low[module] = min(low[module], index[target])
        if low[module] == index[module]:
            group = []
            while not group or group[-1] != module:
                group.append(stack.pop())
            if len(group) > 1:
                cycles.append(sorted(group))

    for module in sorted(graph):
        if module not in index:
            visit(module)
    return sorted(cycles)


def method_crossings(root: Path) -> list[str]:
    """Imports of one learned method's package by another's, one line each."""
    return [
        f"{imp.source}:{imp.line} imports {imp.target}"
        for imp in package_imports(root)
        if unit_of(imp.source) in METHOD_PACKAGES
        and unit_of(imp.target) in METHOD_PACKAGES
        and unit_of(imp.source) != unit_of(imp.target)
    ]


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_imports(root: Path) -> list[str]:
    """Imports of an underscore name (or module) of another unit's module, one line each: what
    a unit shares has a public name."""
    problems = []
    for imp in package_imports(root):
        if unit_of(imp.source) == unit_of(imp.target):
            continue
        private = [n for n in imp.names if _private(n)]
        private += [p for p in imp.target.split(".") if _private(p)]
        if private:
            problems.append(f"{imp.source}:{imp.line} imports {', '.join(private)} of {imp.target}")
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
