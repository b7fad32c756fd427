"""The one solve path: modes, the budget split, and the orientation search as a counted optimizer."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from supportless.experiments.solve import Budget, ProblemSpec, orient, plan, solve
from supportless.framework.problems.energy import Printer
from supportless.framework.errors import ConfigError
from supportless.framework.problems.pipeline import DEFAULT_TERMS, TermSpec, prepare
from supportless.framework.registry import ENERGIES, OPTIMIZERS
from supportless.optimizers import Status, Termination
from supportless.optimizers.orientation import search_orientation

ROOT = Path(__file__).resolve().parents[1]
AREA = TermSpec("overhang", 1.0, {"variant": "area"})
SMALL_SEARCH = {"samples": 16, "hull_candidates": 8, "refine": 1, "refine_evaluations": 10}


class Recording:
    """The registered area overhang term, recording every value it returns (rows in order)."""

    def __init__(self):
        self.values: list[float] = []

    def __call__(self, context):
        term = ENERGIES.create("overhang", context, variant="area")

        def evaluate(batch):
            values = np.asarray(term(batch), dtype=float)
            self.values.extend(values.tolist())
            return values

        return evaluate


def square_with_a_shelf():
    """A 2D outline with an overhanging shelf (CCW)."""
    points = np.array([[0, 0], [10, 0], [10, 10], [20, 10], [20, 14], [0, 14]], float)
    edges = np.stack([np.arange(6), (np.arange(6) + 1) % 6], axis=1)
    return points, edges


def test_the_orientation_search_counts_every_evaluation_and_keeps_the_best():
    points, edges = square_with_a_shelf()
    recorder = Recording()
    found, search = search_orientation(points, edges, Printer((0, 1), 30.0), energy_factory=recorder, seed=3, **SMALL_SEARCH)
    # Every row the term evaluated is counted, none twice, none outside the counter.
    assert search.nfev == found.evaluations == len(recorder.values)
    assert found.energy_before == recorder.values[0]  # candidate 0 is the shape as given
    assert found.energy_after == min(recorder.values) == search.fun
    assert search.status == Status.CONVERGED


def test_the_orientation_search_stops_at_its_termination():
    points, edges = square_with_a_shelf()
    recorder = Recording()
    found, search = search_orientation(
        points, edges, Printer((0, 1), 30.0), energy_factory=recorder, termination=Termination(max_evaluations=7), **SMALL_SEARCH
    )
    assert search.nfev == len(recorder.values) == 7
    assert search.status == Status.MAX_EVALUATIONS
    assert found.energy_after == min(recorder.values)


def test_the_orientation_search_needs_a_term_from_the_caller():
    points, edges = square_with_a_shelf()
    with pytest.raises(ConfigError, match="needs one energy term"):
        search_orientation(points, edges, Printer((0, 1), 30.0))


@pytest.fixture(scope="module")
def mushroom2d():
    prepared = prepare("builtin:mushroom2d")
    spec = ProblemSpec(Printer.default(2, 45.0), DEFAULT_TERMS, 15.0, 0.05)
    return prepared, spec


def _pso():
    return OPTIMIZERS.create("pso", swarm_size=10)


def test_deform_is_the_optimizer_on_the_shape_as_given(mushroom2d):
    prepared, spec = mushroom2d
    solution = solve(prepared, spec, "deform", Budget(Termination(max_evaluations=60)), _pso(), seed=4)
    problem = spec.build(prepared)
    direct = _pso().minimize(problem, problem.lower, problem.upper, termination=Termination(max_evaluations=60), seed=4)
    np.testing.assert_array_equal(solution.result.x, direct.x)
    assert solution.evaluations == direct.nfev == 60 and solution.oriented is None


def test_a_shared_budget_counts_the_orientation_search(mushroom2d):
    prepared, spec = mushroom2d
    oriented = orient(prepared, spec.printer, AREA, seed=0, options=SMALL_SEARCH)
    budget = oriented.evaluations + 40
    shared = solve(prepared, spec, "orient_deform", Budget(Termination(max_evaluations=budget)), _pso(), seed=0,
                   orientation_term=AREA, orientation_options=SMALL_SEARCH)
    assert shared.oriented.evaluations == oriented.evaluations  # the same search, searched again
    assert shared.result.nfev == 40 and shared.evaluations == budget
    assert shared.seconds == pytest.approx(shared.oriented.seconds + shared.result.seconds)
    # Not shared (the benchmarks' PSO budget): the deformation gets it all.
    alone = solve(prepared, spec, "orient_deform", Budget(Termination(max_evaluations=budget), shared=False), _pso(), seed=0,
                  orientation_term=AREA, oriented=oriented)
    assert alone.result.nfev == budget and alone.evaluations == budget + oriented.evaluations
    # A budget the search spends alone is refused in one line.
    with pytest.raises(ConfigError, match="spent by the orientation search alone"):
        plan(prepared, spec, "orient_deform", Budget(Termination(max_evaluations=1)), seed=0,
             orientation_term=AREA, orientation_options=SMALL_SEARCH)


def test_orient_is_the_turned_shape_at_rest(mushroom2d):
    prepared, spec = mushroom2d
    solution = solve(prepared, spec, "orient", Budget(Termination(max_evaluations=6000)), None, seed=0,
                     orientation_term=AREA, orientation_options=SMALL_SEARCH)
    assert not solution.result.x.any() and solution.evaluations == solution.oriented.evaluations
    turned = solution.oriented.orientation
    # The turned problem's rest surface is the given one turned by the reported rotation.
    V, _ = solution.problem.deform(solution.result.x)
    rest, _ = spec.build(prepared).rest()
    expected = turned.apply(prepared.output.vertices)
    shift = expected.min(axis=0) - V.min(axis=0)
    np.testing.assert_allclose(V + shift, expected, atol=1e-9 * np.ptp(rest, axis=0).max())
    with pytest.raises(ConfigError, match="no energy term"):
        plan(prepared, spec, "orient", Budget(Termination(max_evaluations=10)), seed=0)
    # A budget smaller than the search is its limit too, and the shape says so.
    cut = plan(prepared, spec, "orient", Budget(Termination(max_evaluations=10)), seed=0,
               orientation_term=AREA, orientation_options=SMALL_SEARCH)
    assert cut.oriented.evaluations == 10
    assert any("cut short" in n for n in cut.oriented.prepared.notices)
    assert cut.oriented.prepared.notices[-1].startswith("oriented: overhang")


def test_framework_errors_get_the_config_key_at_the_app():
    from supportless.experiments.config_errors import in_config_terms
    from supportless.framework.rigging.volume import VolumeOptions

    with pytest.raises(ConfigError) as raised:
        VolumeOptions(edge_length=2.0)
    assert "VolumeOptions.edge_length = 2" in str(raised.value)  # the framework's own terms
    translated = in_config_terms(raised.value)
    assert type(translated) is ConfigError
    assert "volume.edge_length = 2" in str(translated) and "VolumeOptions" not in str(translated)


def test_the_outcome_measurement_does_not_import_the_app():
    code = (
        "import sys; import supportless.experiments.measure.outcome, supportless.experiments.measure.slicer; "
        "import benchmarks.bench_outcome; "
        "assert not any(m in sys.modules for m in ('supportless.experiments.run', 'supportless.experiments.cli')), "
        "sorted(m for m in sys.modules if m.startswith('supportless.experiments'))"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def _runtime_nodes(tree: ast.AST):
    """Every node of ``tree`` except those under ``if TYPE_CHECKING:`` (imported for annotations only)."""
    for node in ast.iter_child_nodes(tree):
        test = getattr(node, "test", None) if isinstance(node, ast.If) else None
        if test is not None and (getattr(test, "id", None) == "TYPE_CHECKING" or getattr(test, "attr", None) == "TYPE_CHECKING"):
            continue
        yield node
        yield from _runtime_nodes(node)


def _imports(path: Path, package: str) -> set[str]:
    """Every supportless module ``path`` imports at run time, at module level or inside functions."""
    found = set()
    for node in _runtime_nodes(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                module = f"{base}.{node.module}" if node.module else base
            else:
                module = node.module or ""
            found.add(module)
            found.update(f"{module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
    return {m for m in found if m.startswith("supportless.")}


@pytest.mark.parametrize("folder", ["experiments", "optimizers"])
def test_no_import_circles(folder):
    """No module of the folder reaches itself through imports, lazy ones included."""
    modules = {}
    for path in (ROOT / folder).rglob("*.py"):
        parts = path.relative_to(ROOT / folder).with_suffix("").parts
        name = ".".join(("supportless", folder) + (parts[:-1] if parts[-1] == "__init__" else parts))
        package = name if parts[-1] == "__init__" else name.rsplit(".", 1)[0]
        modules[name] = _imports(path, package)
    graph = {m: {d for d in deps if d in modules and d != m} for m, deps in modules.items()}
    # Depth-first search for a back edge.
    state: dict[str, int] = {}
    cycles = []

    def visit(node, trail):
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append(trail[trail.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, trail + [nxt])
        state[node] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    assert not cycles, cycles
