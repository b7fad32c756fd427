"""Constrained optimisers on the bunny within the default distortion limits, and what the limits cost.

``python -m benchmarks.bench_constrained --cost``: one batch of P = 200 on the
bunny proxy, the full weighted sum against the same with the limits (best of
20), and the limits alone on a batch whose energies are already computed.

``python -m benchmarks.bench_constrained [--seeds 5] [--budget 24000]``: the
shared bunny (11 automatic handles, default energy, default limits), each
optimiser with the same evaluation budget and seeds 0..n-1:

* ours: PSO with Deb's feasibility rules (``pso``);
* pymoo's PSO with its own constraint handling (``pip install pymoo``; it is
  not a dependency, the row is skipped without it);
* nlopt's constrained methods: COBYLA and ISRES natively, BOBYQA inside AUGLAG.

For each: the median objective of the feasible results, how many were
feasible, the limits measured on the written surface, and PrusaSlicer's
support filament of the median seed's result against the rest shape (the
judge: 50 mm, PrusaSlicer's defaults otherwise), when PrusaSlicer is installed.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from supportless.framework.problems.energy import Printer
from supportless.framework.problems.limits import Limits, measure_result, within
from supportless.framework.problems.pipeline import HandleSpec, build_problem, prepare
from supportless.optimizers import Termination, minimize

from .common import best_of, machine, require_bunny, table

METHODS = {
    "ours: PSO, feasibility rules": ("pso", {}),
    "nlopt LN_COBYLA (native)": ("nlopt", {"algorithm": "LN_COBYLA"}),
    "nlopt GN_ISRES (native)": ("nlopt", {"algorithm": "GN_ISRES"}),
    "nlopt LN_BOBYQA in AUGLAG": ("nlopt", {"algorithm": "LN_BOBYQA"}),
}


def run_pymoo(problem, budget: int, seed: int, swarm_size: int = 30):
    """pymoo's PSO on the same problem, its constraint violation from our constraint values."""
    from pymoo.algorithms.soo.nonconvex.pso import PSO
    from pymoo.core.problem import Problem as PymooProblem
    from pymoo.optimize import minimize as pymoo_minimize

    count = {"n": 0}

    class Wrapped(PymooProblem):
        def __init__(self):
            super().__init__(n_var=problem.num_parameters, n_obj=1, n_ieq_constr=len(problem.constraint_names), xl=problem.lower, xu=problem.upper)

        def _evaluate(self, X, out, *args, **kwargs):
            count["n"] += len(X)
            total, _, c = problem.evaluate_constrained(X)
            out["F"], out["G"] = total, c

    result = pymoo_minimize(Wrapped(), PSO(pop_size=swarm_size), ("n_gen", budget // swarm_size), seed=seed, verbose=False)
    assert count["n"] <= budget + swarm_size, count
    x = np.atleast_2d(result.X)[0] if result.X is not None else problem.rest_point()
    return x


def cost(problem, particles: int = 200, repeat: int = 20) -> str:
    """The limits' share of one evaluation at P = ``particles`` (module docstring)."""
    rng = np.random.default_rng(0)
    X = 0.3 * rng.uniform(problem.lower, problem.upper, (particles, problem.num_parameters))
    problem.evaluate_constrained(X)  # JIT warm-up

    full = best_of(lambda: problem.evaluate(X), repeat)
    both = best_of(lambda: problem.evaluate_constrained(X), repeat)

    def limits_alone():
        batch = problem.batch(X)
        problem.energy.evaluate_terms(batch)
        start = time.perf_counter()
        batch.volume_vertices  # the limits' own skinning of the interior vertices
        problem.limits(batch)
        return time.perf_counter() - start

    alone = min(limits_alone() for _ in range(repeat))
    return (
        f"P = {particles}: weighted sum {1e3 * full:.1f} ms per batch ({particles / full:,.0f} evaluations/s), "
        f"with the limits {1e3 * both:.1f} ms (+{both / full - 1:.1%}); the limits alone on a batch whose energies "
        f"are computed: {1e3 * alone:.1f} ms = {alone / full:.1%} of one evaluation"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--budget", type=int, default=24_000)
    parser.add_argument("--no-slicer", action="store_true")
    parser.add_argument("--cost", action="store_true", help="only measure what the limits cost per evaluation")
    args = parser.parse_args(argv)
    prepared = prepare(str(require_bunny()), handles=HandleSpec("auto", 11))
    problem = build_problem(prepared, printer=Printer((0.0, 1.0, 0.0)), limits=Limits())
    if args.cost:
        print(f"Machine: {machine()}\n")
        print(cost(problem))
        return 0
    methods = dict(METHODS)
    try:
        import pymoo  # noqa: F401

        methods["pymoo PSO (its constraint handling)"] = ("pymoo", {})
    except ImportError:
        print("pymoo is not installed: its row is skipped (pip install pymoo)")
    rows, picks = [], {}
    for label, (name, options) in methods.items():
        outcomes = []
        start = time.perf_counter()
        for seed in range(args.seeds):
            if name == "pymoo":
                x = run_pymoo(problem, args.budget, seed)
            else:
                x = minimize(problem, problem.lower, problem.upper, name, termination=Termination(max_evaluations=args.budget), seed=seed, **options).x
            total, _, c = problem.evaluate_constrained(x[None])
            feasible = bool(np.all(c <= 0))
            written = within(problem.limits, measure_result(problem, x))
            outcomes.append((float(total[0]), feasible, written, x))
        seconds = (time.perf_counter() - start) / args.seeds
        feasible = [o for o in outcomes if o[1]]
        values = sorted(o[0] for o in feasible)
        median = statistics.median(values) if values else float("nan")
        if feasible:
            picks[label] = min(feasible, key=lambda o: abs(o[0] - median))[3]
        rows.append([label, median, f"{len(feasible)}/{args.seeds}", f"{sum(o[2] for o in outcomes)}/{args.seeds}", seconds])
        print(f"{label}: median {median:.5f}, feasible {len(feasible)}/{args.seeds}", flush=True)
    print(f"\nMachine: {machine()}\n")
    print(f"Bunny proxy, 11 handles, default energy and limits ({', '.join(problem.constraint_names)}), {args.budget} evaluations, seeds 0-{args.seeds - 1}.\n")
    header = ["method", "median objective (feasible)", "feasible on the proxy", "within the limits on the written surface", "seconds per run"]
    slicer_rows = None
    if not args.no_slicer:
        from supportless.experiments.measure.slicer import SlicerSettings, slice_meshes, slicer_available

        if slicer_available():
            rest = problem.rest()
            meshes = [rest] + [problem.deform(x) for x in picks.values()]
            results = slice_meshes(meshes, problem.printer.up, 45.0, settings=SlicerSettings(size_mm=50.0))
            base = results[0].support_mm
            slicer_rows = {label: 1.0 - r.support_mm / base for label, r in zip(picks, results[1:])}
            header.append("slicer support change (median seed)")
    out_rows = []
    for row in rows:
        if slicer_rows is not None:
            change = slicer_rows.get(row[0])
            row = row + ["" if change is None else f"{-change:+.1%}"]
        out_rows.append(row)
    print(table(header, out_rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
