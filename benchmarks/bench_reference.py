"""The reference workload of the published prototype, end to end.

Shared bunny, default proxy, 11 automatic handles, all three energies, PSO
with 200 particles x 120 iterations (24,000 evaluations), result written at
full resolution. ``python -m benchmarks.bench_reference`` prints the split of
the optimisation time across LBS, the shared facet geometry, each energy and
the optimizer itself, and the final objective (so a speed-up is never bought
with a different answer).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from supportless.framework.cache import Cache
from supportless.framework.energy import Printer
from supportless.framework.mesh_formats import save_mesh
from supportless.framework.pipeline import HandleSpec, build_problem, prepare
from supportless.optimizers import Termination, minimize

from .common import machine, require_bunny, table

PARTICLES = 200
ITERATIONS = 120


class TimedObjective:
    """The problem's objective, with wall time booked per stage."""

    def __init__(self, problem):
        self.problem = problem
        self.seconds: dict[str, float] = defaultdict(float)

    def _clock(self, label: str, start: float) -> float:
        now = time.perf_counter()
        self.seconds[label] += now - start
        return now

    def evaluate_terms(self, X):
        start = time.perf_counter()
        batch = self.problem.batch(X)
        batch.surface_vertices
        start = self._clock("LBS (V' = M T)", start)
        batch.facet_normals, batch.facet_heights
        start = self._clock("shared facet geometry", start)
        energy = self.problem.energy
        values = {}
        for name, term in energy.terms.items():
            values[name] = term(batch)
            start = self._clock(f"energy: {name}", start)
        total = sum(energy.weights[k] * v for k, v in values.items())
        return total, values

    def __call__(self, X):
        return self.evaluate_terms(X)[0]


def run(cache_dir: str | None = None, seed: int = 0) -> str:
    bunny = str(require_bunny())
    cache = Cache(cache_dir) if cache_dir else Cache()
    start = time.perf_counter()
    prepared = prepare(bunny, handles=HandleSpec("auto", 11), cache=cache)
    preprocessing = time.perf_counter() - start
    # The bunny scan uses +y as up.
    problem = build_problem(prepared, printer=Printer((0.0, 1.0, 0.0)))
    objective = TimedObjective(problem)
    problem.evaluate(np.zeros((PARTICLES, problem.num_parameters)))  # JIT warm-up, not timed
    start = time.perf_counter()
    result = minimize(
        objective,
        problem.lower,
        problem.upper,
        "pso",
        swarm_size=PARTICLES,
        termination=Termination(max_evaluations=PARTICLES * ITERATIONS),
        seed=seed,
    )
    optimisation = time.perf_counter() - start
    start = time.perf_counter()
    V, F = problem.deform(result.x)
    with tempfile.TemporaryDirectory() as tmp:
        save_mesh(Path(tmp) / "deformed.stl", V, F)
    writing = time.perf_counter() - start
    rows = [[label, s, 100.0 * s / optimisation] for label, s in objective.seconds.items()]
    rows.append(["optimizer (PSO update, bookkeeping)", optimisation - sum(objective.seconds.values()),
                 100.0 * (optimisation - sum(objective.seconds.values())) / optimisation])
    head = (
        f"Machine: {machine()}\n\n"
        f"Proxy: {len(prepared.rig.solid.vertices)} vertices, {len(prepared.rig.solid.elements)} tetrahedra, "
        f"{len(prepared.rig.solid.boundary)} boundary facets; output {len(F)} facets; "
        f"{len(prepared.rig.handles)} handles, {problem.num_parameters} parameters.\n\n"
        f"Preprocessing (this cache state): {preprocessing:.1f} s. "
        f"Optimisation: {result.nfev} evaluations in {optimisation:.1f} s "
        f"({result.nfev / optimisation:,.0f} evaluations/s). Deform + write at full resolution: {writing:.2f} s.\n\n"
        f"Final objective {result.fun:.6g} (seed {seed}); terms at the best: "
        + ", ".join(f"{k} {v:.4g}" for k, v in result.terms.items())
        + "\n\n"
    )
    return head + table(["stage", "seconds", "% of optimisation"], rows)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cache-dir", default=None)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(run(args.cache_dir, args.seed))
