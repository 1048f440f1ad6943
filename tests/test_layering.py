"""The package's layering, read from its own imports: arrows only point down, and no circles.

Floors, bottom up: `seeding`; `envs` and `encoders`; `model`; `agent`; `run`; `viz`, `bench`,
`examples`, `sweep` and `report`; the entry points (`train`, `evaluate`, `plot`, the package
`__init__`'s `load`). A module may import its own package and any floor below its own, never a
floor above or a sibling package on its floor. Imports under `if TYPE_CHECKING:` are annotations
only and are skipped; imports inside functions count.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pixel_fans

PACKAGE = Path(pixel_fans.__file__).parent
FLOORS = {
    "seeding": 0,
    "envs": 1, "encoders": 1,
    "model": 2,
    "agent": 3,
    "run": 4,
    "viz": 5, "bench": 5, "examples": 5, "sweep": 5, "report": 5,
    "train": 6, "evaluate": 6, "plot": 6, "__init__": 6,
}
MAX_ROOT_MODULES = 4
"""Modules in the package root besides `__init__` and `__main__` (issue 23)."""


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path) -> set[str]:
    """The `pixel_fans` modules `path` imports at run time (anywhere in the file)."""
    tree = ast.parse(path.read_text())
    skipped: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skipped.update(id(child) for stmt in node.body for child in ast.walk(stmt))
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
    return {name for name in found if name.split(".")[0] == "pixel_fans"}


def modules() -> dict[str, Path]:
    return {module_name(path): path for path in PACKAGE.rglob("*.py")}


def resolve(name: str, known: dict[str, Path]) -> str | None:
    """The module an imported name lives in (`pixel_fans.model.FNVAE` → `pixel_fans.model`)."""
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


def unit(name: str) -> str:
    """The floor-bearing unit of a module: its subpackage, or its root module's name."""
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def import_graph() -> dict[str, set[str]]:
    known = modules()
    graph: dict[str, set[str]] = {}
    for name, path in known.items():
        targets = {resolve(target, known) for target in imported_modules(path)}
        graph[name] = {target for target in targets if target is not None and target != name}
    return graph


def test_every_unit_has_a_floor() -> None:
    units = {unit(name) for name in modules()} - {"__main__"}
    assert units <= set(FLOORS), f"give these a floor in FLOORS: {sorted(units - set(FLOORS))}"


def test_imports_only_point_down() -> None:
    upward = []
    for source, targets in import_graph().items():
        if unit(source) == "__main__":
            continue
        for target in targets:
            here, there = unit(source), unit(target)
            if here == there or target == "pixel_fans":  # own package; the namespace itself
                continue
            if FLOORS[there] >= FLOORS[here]:
                upward.append(f"{source} -> {target}")
    assert not upward, "imports against the layering:\n" + "\n".join(sorted(upward))


def test_no_import_circles() -> None:
    graph = import_graph()
    circles: list[list[str]] = []
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()

    def visit(node: str) -> None:  # Tarjan's strongly connected components
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for child in graph.get(node, ()):
            if child == "pixel_fans":
                continue
            if child not in index:
                visit(child)
                low[node] = min(low[node], low[child])
            elif child in on_stack:
                low[node] = min(low[node], index[child])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for name in graph:
        if name not in index:
            visit(name)
    assert not circles, f"import circles: {circles}"


def test_the_package_root_holds_few_modules() -> None:
    root = sorted(path.stem for path in PACKAGE.glob("*.py")
                  if path.stem not in ("__init__", "__main__"))
    assert len(root) <= MAX_ROOT_MODULES, root
