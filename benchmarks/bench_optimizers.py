"""Optimizer benchmarks: PSO framework overhead, and final values at equal budgets.

Run ``python -m benchmarks.bench_optimizers`` (``--quick`` for a smoke run,
``--only overhead|compare``). It prints Markdown tables (the ones recorded in
docs/bench/optimizers.md).

1. Overhead: seconds per PSO iteration at P = 200, k = 66 (eleven 3D handles)
   with a trivial objective, minus the objective's own time, with and without
   the history and checkpoint callbacks. Goal: <= 1 ms.
2. Comparison: median over 5 seeds of the best value after an equal number of
   evaluations on shifted sphere, Rastrigin and Rosenbrock at k = 66, for our PSO,
   pyswarms' GlobalBestPSO, pymoo's PSO and the nlopt baselines. The functions
   are shifted (optimum away from x = 0) because our PSO puts one particle at
   the rest pose x = 0; unshifted sphere and Rastrigin would hand it the answer.
   The reference PSOs are optional: install them into the venv only for this
   benchmark (``pip install pyswarms pymoo``); they are not dependencies.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np

from supportless.optimizers import NLOPT_ALGORITHMS, CheckpointWriter, HistoryWriter, Termination, minimize
from supportless.optimizers.pso import ParticleSwarm

DIM = 66
SEEDS = (0, 1, 2, 3, 4)


# --------------------------------------------------------------------------- test functions


def sphere(Z: np.ndarray) -> np.ndarray:
    """(P, k) -> (P,) sum of squares, minimum 0 at 0."""
    return np.einsum("ij,ij->i", Z, Z)


def rastrigin(Z: np.ndarray) -> np.ndarray:
    """(P, k) -> (P,) 10 k + sum(z^2 - 10 cos 2 pi z), minimum 0 at 0."""
    return 10.0 * Z.shape[1] + np.sum(Z * Z - 10.0 * np.cos(2.0 * np.pi * Z), axis=1)


def rosenbrock(Z: np.ndarray) -> np.ndarray:
    """(P, k) -> (P,) sum 100 (z_{i+1} - z_i^2)^2 + (1 - z_i)^2, minimum 0 at z = 1."""
    return np.sum(100.0 * (Z[:, 1:] - Z[:, :-1] ** 2) ** 2 + (1.0 - Z[:, :-1]) ** 2, axis=1)


class Shifted:
    """``f(x - shift + origin)``: the optimum of ``base`` (at ``origin``) moved to ``shift``.

    Batched; counts its own evaluations (rows) so budgets of other libraries can be checked.
    """

    def __init__(self, base: Callable[[np.ndarray], np.ndarray], shift: np.ndarray, origin: float = 0.0):
        self.base = base
        self.offset = origin - shift
        self.shift = shift
        self.count = 0

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(X)
        self.count += X.shape[0]
        return self.base(X + self.offset)


def problems(dim: int = DIM) -> dict[str, tuple[Callable[[], Shifted], float]]:
    """name -> (factory of a fresh counted objective, half-width of the box [-h, h]^k)."""
    rng = np.random.default_rng(20240521)  # fixed: every method and seed sees the same shifts
    spec = {"sphere": (sphere, 5.12, 0.0), "rastrigin": (rastrigin, 5.12, 0.0), "rosenbrock": (rosenbrock, 2.048, 1.0)}
    out = {}
    for name, (base, half, origin) in spec.items():
        shift = rng.uniform(-0.5 * half, 0.5 * half, dim)
        out[name] = ((lambda b=base, s=shift, o=origin: Shifted(b, s, o)), half)
    return out


# --------------------------------------------------------------------------- runners


def run_ours(objective: Shifted, half: float, budget: int, seed: int, **options) -> float:
    lower, upper = -half * np.ones(DIM), half * np.ones(DIM)
    result = minimize(objective, lower, upper, "pso", termination=Termination(max_evaluations=budget), seed=seed, **options)
    assert result.nfev <= budget and objective.count == result.nfev
    return result.fun


def run_nlopt(objective: Shifted, half: float, budget: int, seed: int, algorithm: str) -> float:
    lower, upper = -half * np.ones(DIM), half * np.ones(DIM)
    result = minimize(
        objective, lower, upper, "nlopt", algorithm=algorithm, termination=Termination(max_evaluations=budget), seed=seed
    )
    assert result.nfev <= budget and objective.count == result.nfev
    return result.fun


def run_pyswarms(objective: Shifted, half: float, budget: int, seed: int, swarm_size: int) -> float:
    import pyswarms

    # pyswarms draws from numpy's global generator; standard Clerc coefficients
    # (its README's c1=0.5, c2=0.3, w=0.9 do far worse), its default bounds handling.
    np.random.seed(seed)
    optimizer = pyswarms.single.GlobalBestPSO(
        n_particles=swarm_size,
        dimensions=DIM,
        options={"c1": 1.49618, "c2": 1.49618, "w": 0.7298},
        bounds=(-half * np.ones(DIM), half * np.ones(DIM)),
    )
    best, _ = optimizer.optimize(objective, iters=budget // swarm_size, verbose=False)
    assert objective.count <= budget
    return float(best)


def run_pymoo(objective: Shifted, half: float, budget: int, seed: int, swarm_size: int) -> float:
    from pymoo.algorithms.soo.nonconvex.pso import PSO
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize as pymoo_minimize

    class Wrapped(Problem):
        def __init__(self):
            super().__init__(n_var=DIM, n_obj=1, xl=-half, xu=half)

        def _evaluate(self, X, out, *args, **kwargs):
            out["F"] = objective(X)

    # Whole generations only, so that pymoo never evaluates past the budget.
    generations = budget // swarm_size
    result = pymoo_minimize(Wrapped(), PSO(pop_size=swarm_size), ("n_gen", generations), seed=seed, verbose=False)
    assert objective.count <= budget, objective.count
    return float(np.min(result.F))


# --------------------------------------------------------------------------- overhead


def overhead(iterations: int = 2000, swarm_size: int = 200, dim: int = DIM) -> list[tuple[str, float]]:
    """Per-iteration framework time (ms) at P x k, minus the objective's own time."""

    def trivial(X):
        return X[:, 0].copy()

    X = np.zeros((swarm_size, dim))
    start = time.perf_counter()
    for _ in range(iterations):
        trivial(X)
    objective_ms = (time.perf_counter() - start) / iterations * 1e3
    lower, upper = -np.ones(dim), np.ones(dim)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        setups = {
            "no callbacks": lambda: [],
            "HistoryWriter": lambda: [HistoryWriter(Path(tmp) / "h.jsonl")],
            "HistoryWriter + CheckpointWriter(every=10)": lambda: [
                HistoryWriter(Path(tmp) / "h.jsonl"),
                CheckpointWriter(Path(tmp) / "c.pkl", every=10),
            ],
        }
        for label, callbacks in setups.items():
            for inertia in ("linear",):
                optimizer = ParticleSwarm(swarm_size=swarm_size, inertia=inertia)
                best = math.inf
                for _ in range(3):  # best of 3: the machine is shared
                    result = optimizer.minimize(
                        trivial, lower, upper, termination=Termination(max_iterations=iterations), seed=0, callbacks=callbacks()
                    )
                    best = min(best, result.seconds / result.nit * 1e3 - objective_ms)
                rows.append((label, best))
        for topology in ("ring",):
            optimizer = ParticleSwarm(swarm_size=swarm_size, topology=topology)
            result = optimizer.minimize(trivial, lower, upper, termination=Termination(max_iterations=iterations), seed=0)
            rows.append((f"no callbacks, topology={topology}", result.seconds / result.nit * 1e3 - objective_ms))
        for bounds in ("clip", "random"):
            optimizer = ParticleSwarm(swarm_size=swarm_size, bounds=bounds)
            result = optimizer.minimize(trivial, lower, upper, termination=Termination(max_iterations=iterations), seed=0)
            rows.append((f"no callbacks, bounds={bounds}", result.seconds / result.nit * 1e3 - objective_ms))
    return rows


# --------------------------------------------------------------------------- comparison


NLOPT_BASELINES = ("LN_BOBYQA", "LN_COBYLA", "LN_NELDERMEAD", "LN_SBPLX", "GN_DIRECT_L", "GN_CRS2_LM", "GN_ISRES", "G_MLSL_LDS")


DETERMINISTIC = {f"nlopt {a}" for a in NLOPT_BASELINES if NLOPT_ALGORITHMS[a].deterministic}
"""Methods whose result does not depend on the seed: run once (seed 0), not once per seed."""


def methods(quick: bool) -> dict[str, Callable[[Shifted, float, int, int], float]]:
    table: dict[str, Callable] = {
        "ours: pso (defaults)": lambda f, h, b, s: run_ours(f, h, b, s),
        "ours: pso swarm_size=200": lambda f, h, b, s: run_ours(f, h, b, s, swarm_size=200),
    }
    try:
        import pyswarms  # noqa: F401

        table["pyswarms GlobalBestPSO P=50"] = lambda f, h, b, s: run_pyswarms(f, h, b, s, 50)
        table["pyswarms GlobalBestPSO P=200"] = lambda f, h, b, s: run_pyswarms(f, h, b, s, 200)
    except Exception as exc:  # record why, keep going
        print(f"pyswarms unavailable: {type(exc).__name__}: {exc}", file=sys.stderr)
    try:
        import pymoo  # noqa: F401

        # Only its default swarm: at P = 200 pymoo takes ~14 s per 24k-evaluation run
        # here and did worse than at P = 25 (docs/bench/optimizers.md).
        table["pymoo PSO P=25 (its default)"] = lambda f, h, b, s: run_pymoo(f, h, b, s, 25)
    except Exception as exc:
        print(f"pymoo unavailable: {type(exc).__name__}: {exc}", file=sys.stderr)
    for algorithm in NLOPT_BASELINES if not quick else ("LN_BOBYQA",):
        table[f"nlopt {algorithm}"] = lambda f, h, b, s, a=algorithm: run_nlopt(f, h, b, s, a)
    return table


def compare(budget: int, seeds=SEEDS, quick: bool = False, only: set[str] | None = None) -> dict[str, dict[str, float]]:
    """method -> function -> median best value over ``seeds``."""
    table = {}
    for method, run in methods(quick).items():
        if only and not any(o in method for o in only):
            continue
        row = {}
        start = time.perf_counter()
        for name, (make, half) in problems().items():
            used = seeds[:1] if method in DETERMINISTIC else seeds
            values = [run(make(), half, budget, seed) for seed in used]
            row[name] = statistics.median(values)
        row["seconds"] = (time.perf_counter() - start) / (len(used) * 3)
        table[method] = row
        print(f"  {method}: " + ", ".join(f"{k}={v:.4g}" for k, v in row.items()), file=sys.stderr, flush=True)
    return table


def markdown(table: dict[str, dict[str, float]], budget: int, seeds=SEEDS) -> str:
    lines = [
        f"Budget {budget} evaluations, k = {DIM}, median over seeds {list(seeds)} (lower is better;"
        " deterministic nlopt methods ran once, marked *).",
        "",
        "| method | sphere | Rastrigin | Rosenbrock | s/run |",
        "|---|---:|---:|---:|---:|",
    ]
    for method, row in table.items():
        mark = " *" if method in DETERMINISTIC else ""
        lines.append(
            f"| {method}{mark} | {row['sphere']:.3g} | {row['rastrigin']:.4g} | {row['rosenbrock']:.4g} | {row['seconds']:.2f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small budget, fewer methods (smoke run)")
    parser.add_argument("--only", choices=("overhead", "compare"), default=None)
    parser.add_argument("--budgets", type=int, nargs="*", default=None, help="evaluation budgets (default 6000 24000)")
    parser.add_argument("--methods", nargs="*", default=None, help="substrings of method names to run")
    parser.add_argument("--seeds", type=int, nargs="*", default=None, help="seeds (default 0 1 2 3 4)")
    args = parser.parse_args(argv)
    if args.only in (None, "overhead"):
        rows = overhead(iterations=200 if args.quick else 2000)
        print("\n| PSO, P = 200, k = 66, trivial objective | framework ms / iteration |\n|---|---:|")
        for label, ms in rows:
            print(f"| {label} | {ms:.3f} |")
    if args.only in (None, "compare"):
        budgets = args.budgets or ([2000] if args.quick else [6000, 24000])
        for budget in budgets:
            seeds = tuple(args.seeds) if args.seeds else (SEEDS[:2] if args.quick else SEEDS)
            table = compare(budget, seeds=seeds, quick=args.quick, only=set(args.methods or ()))
            print()
            print(markdown(table, budget, seeds))


if __name__ == "__main__":
    main()
