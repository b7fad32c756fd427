"""The package's shape (issue 28): no import circle, imports that run one way, no module over 600 lines.

Every import counts, also one inside a function (a "lazy" import hides a
circle from Python's import machinery, not from a reader) and one under
``if TYPE_CHECKING``. Test files and generated files are exempt.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("framework", "energies", "optimizers", "experiments")
#: The most lines a module may have; split a longer one by job.
MOST_LINES = 600
#: Which top-level package may import which: experiments -> optimizers/energies -> framework.
MAY_IMPORT = {
    "framework": {"framework"},
    "energies": {"energies", "framework"},
    "optimizers": {"optimizers", "framework"},
    "experiments": {"experiments", "optimizers", "energies", "framework"},
}


def package_modules() -> dict[str, Path]:
    """Dotted name (without the ``supportless.`` prefix) -> file, for every module of the package."""
    modules = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            modules[name] = path
    return modules


def _imported(name: str, path: Path, node: ast.AST, modules: dict[str, Path]) -> list[str]:
    """The package modules an import statement names (a ``from M import x`` names M.x when that is a module)."""
    targets = []
    if isinstance(node, ast.Import):
        targets = [a.name for a in node.names]
    elif isinstance(node, ast.ImportFrom):
        if node.level:
            base = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
            base = base[: len(base) - (node.level - 1)]
            module = ".".join(base + ([node.module] if node.module else []))
        else:
            module = node.module or ""
            if not module.startswith("supportless."):
                return []
            module = module[len("supportless."):]
        return [f"{module}.{a.name}" if f"{module}.{a.name}" in modules else module for a in node.names if module in modules or f"{module}.{a.name}" in modules]
    out = []
    for target in targets:
        if target.startswith("supportless."):
            target = target[len("supportless."):]
            while target and target not in modules:
                target = target.rpartition(".")[0]
            if target:
                out.append(target)
    return out


def import_graph() -> dict[str, set[str]]:
    modules = package_modules()
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                found.update(m for m in _imported(name, path, node, modules) if m in modules)
        # A package's __init__ that its own modules import is not a circle of theirs.
        found.discard(name)
        graph[name] = found
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                found.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _without_package_inits(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The graph without edges into a package's own ``__init__`` from inside it: importing
    ``supportless.optimizers`` from ``optimizers.pso`` runs the package's init, which
    imports pso back, but that is the package's public face, not a circle of modules."""
    packages = {name for name, path in package_modules().items() if path.name == "__init__.py"}
    return {
        v: {w for w in targets if not (w in packages and v.startswith(w + "."))}
        for v, targets in graph.items()
    }


def test_the_checker_finds_a_circle_and_a_one_way_graph_has_none():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert circles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_no_two_modules_import_each_other_even_lazily():
    found = circles(_without_package_inits(import_graph()))
    assert found == [], "import circles: " + "; ".join(" <-> ".join(group) for group in found) + (
        ". Move what the modules share into a third module that both import"
    )


def test_imports_run_one_way_experiments_to_optimizers_and_energies_to_framework():
    wrong = [
        f"{v} imports {w}"
        for v, targets in import_graph().items()
        for w in sorted(targets)
        if w.split(".")[0] not in MAY_IMPORT[v.split(".")[0]]
    ]
    assert wrong == []


#: framework's rooms, lowest first: a room imports only the rooms below it (and the
#: plugin API at framework's top, errors and registry, which import no room but plumbing).
FRAMEWORK_ROOMS = ("plumbing", "geometry", "meshes", "rigging", "problems")


def test_inside_framework_imports_run_from_the_problem_to_the_rig_to_mesh_input_and_plumbing():
    rank = {room: i for i, room in enumerate(FRAMEWORK_ROOMS)}
    top = {"framework.errors", "framework.registry"}

    def room(name: str) -> str | None:
        parts = name.split(".")
        return parts[1] if len(parts) > 2 and parts[1] in rank else None

    graph = import_graph()
    rooms_found = {room(v) for v in graph if v.startswith("framework.")} - {None}
    assert rooms_found == set(FRAMEWORK_ROOMS)
    backwards = [
        f"{v} imports {w}"
        for v, targets in graph.items() if room(v) is not None
        for w in sorted(targets) if room(w) is not None and rank[room(w)] > rank[room(v)]
    ]
    upwards = [f"{v} imports {w}" for v in top for w in sorted(graph[v]) if room(w) not in (None, "plumbing")]
    rooms = {f"framework.{r}" for r in FRAMEWORK_ROOMS}
    loose = sorted(v for v in graph if v.startswith("framework.") and room(v) is None and v not in top | rooms)
    assert backwards == [] and upwards == [] and loose == []


def test_no_private_name_is_imported_across_modules():
    modules = package_modules()
    crossing = []
    for name, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("supportless.")):
                crossing += [f"{name}: {a.name}" for a in node.names if a.name.startswith("_") and not a.name.startswith("__")]
    assert crossing == []


@pytest.mark.parametrize("package", PACKAGES)
def test_no_module_is_over_600_lines(package):
    long = {
        str(path.relative_to(ROOT)): n
        for path in sorted((ROOT / package).rglob("*.py"))
        if (n := len(path.read_text(encoding="utf-8").splitlines())) > MOST_LINES
    }
    assert long == {}, f"split these by job: {long}"
