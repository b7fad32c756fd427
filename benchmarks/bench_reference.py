"""The reference workload of the published prototype, end to end.

Shared bunny, default proxy, 11 automatic handles, the default energy and (by
default) the default distortion limits (``framework.problems.limits.Limits()``), PSO
with 200 particles x 120 iterations (24,000 evaluations), result written at
full resolution. ``python -m benchmarks.bench_reference`` prints the split of
the optimisation time across LBS, each energy (with the shared quantities it
asks for first), the limits and the optimizer itself, and the final objective
(so a speed-up is never bought with a different answer).

``--no-limits`` runs the unconstrained workload of the earlier docs (the
weighted sum alone). ``--throughput`` only measures one batch of P = 200
through ``Problem.evaluate_constrained`` (the weighted sum plus the limits):
evaluations per second, wall and CPU milliseconds, median of ``--repeat``.

The benchmark reads nothing but the public batch quantities, so the same
module measures an older checkout too: run it from this worktree with that
checkout's interpreter (``/path/to/old/.venv/bin/python -m
benchmarks.bench_reference``) to get the "before" of a before/after ratio.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from supportless.framework.plumbing.cache import Cache
from supportless.framework.problems.energy import Printer
from supportless.framework.problems.limits import Limits
from supportless.framework.meshes.mesh_formats import save_mesh
from supportless.framework.problems.pipeline import HandleSpec, build_problem, prepare
from supportless.optimizers import Termination, minimize

from .common import machine, require_bunny, table

PARTICLES = 200
ITERATIONS = 120


class TimedObjective:
    """The problem's objective (and its limits, when it has them), with wall time booked per stage."""

    def __init__(self, problem):
        self.problem = problem
        self.seconds: dict[str, float] = defaultdict(float)
        if problem.limits is not None:
            # The optimizer takes the constraints only from an objective that offers them.
            self.evaluate_constrained = self._evaluate_constrained

    def _clock(self, label: str, start: float) -> float:
        now = time.perf_counter()
        self.seconds[label] += now - start
        return now

    def _terms(self, X):
        start = time.perf_counter()
        batch = self.problem.batch(X)
        batch.surface_vertices
        start = self._clock("LBS (V' = M T)", start)
        # A shared quantity is booked to the first term that asks for it (the
        # default terms read no facet geometry: the overhang sums it from the
        # vertices, the intersection reads only the vertex heights).
        energy = self.problem.energy
        values = {}
        for name, term in energy.terms.items():
            values[name] = term(batch)
            start = self._clock(f"energy: {name}", start)
        total = np.zeros(len(batch))
        for name, value in values.items():
            if energy.weights[name] != 0.0:
                total += energy.weights[name] * value
        return batch, total, values

    def evaluate_terms(self, X):
        return self._terms(X)[1:]

    def _evaluate_constrained(self, X):
        batch, total, values = self._terms(X)
        start = time.perf_counter()
        # What the limits read: the volume mesh in the mesh's order, or (a batch
        # that skins surface and volume at once) the surface-first array, done already.
        if getattr(batch, "volume_skinned", False):
            batch.surface_first_vertices
        else:
            batch.volume_vertices
        start = self._clock("limits: LBS of the volume mesh", start)
        constraints = self.problem.limits(batch)
        self._clock("limits: constraint values", start)
        return total, values, constraints

    def __call__(self, X):
        return self.evaluate_terms(X)[0]


def reference_problem(cache_dir: str | None = None, limits: bool = True):
    """(prepared, problem, preprocessing seconds) of the reference workload."""
    bunny = str(require_bunny())
    cache = Cache(cache_dir) if cache_dir else Cache()
    start = time.perf_counter()
    prepared = prepare(bunny, handles=HandleSpec("auto", 11), cache=cache)
    preprocessing = time.perf_counter() - start
    # The bunny scan uses +y as up.
    problem = build_problem(prepared, printer=Printer((0.0, 1.0, 0.0)), limits=Limits() if limits else None)
    return prepared, problem, preprocessing


def throughput(problem, particles: int = PARTICLES, repeat: int = 20) -> tuple[float, float, float]:
    """(evaluations/s, median wall ms, median CPU ms) of one ``evaluate_constrained``
    batch of ``particles`` random points (30 % of the box, seed 0), after a warm-up."""
    rng = np.random.default_rng(0)
    X = 0.3 * rng.uniform(problem.lower, problem.upper, (particles, problem.num_parameters))
    problem.evaluate_constrained(X)  # JIT warm-up
    walls, cpus = [], []
    for _ in range(repeat):
        wall, cpu = time.perf_counter(), time.process_time()
        problem.evaluate_constrained(X)
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    wall, cpu = float(np.median(walls)), float(np.median(cpus))
    return particles / wall, 1e3 * wall, 1e3 * cpu


def run(cache_dir: str | None = None, seed: int = 0, limits: bool = True) -> str:
    prepared, problem, preprocessing = reference_problem(cache_dir, limits)
    objective = TimedObjective(problem)
    problem.evaluate_constrained(np.zeros((PARTICLES, problem.num_parameters)))  # JIT warm-up, not timed
    start, cpu = time.perf_counter(), time.process_time()
    result = minimize(
        objective,
        problem.lower,
        problem.upper,
        "pso",
        swarm_size=PARTICLES,
        termination=Termination(max_evaluations=PARTICLES * ITERATIONS),
        seed=seed,
    )
    optimisation, cpu = time.perf_counter() - start, time.process_time() - cpu
    start = time.perf_counter()
    V, F = problem.deform(result.x)
    with tempfile.TemporaryDirectory() as tmp:
        save_mesh(Path(tmp) / "deformed.stl", V, F)
    writing = time.perf_counter() - start
    rows = [[label, s, 100.0 * s / optimisation] for label, s in objective.seconds.items()]
    rows.append(["optimizer (PSO update, bookkeeping)", optimisation - sum(objective.seconds.values()),
                 100.0 * (optimisation - sum(objective.seconds.values())) / optimisation])
    limited = (
        f"with the default limits ({', '.join(problem.constraint_names)}); final total violation "
        f"{getattr(result, 'violation', float('nan')):.3g}"
        if limits
        else "without limits (--no-limits)"
    )
    head = (
        f"Machine: {machine()}\n\n"
        f"Proxy: {len(prepared.rig.solid.vertices)} vertices, {len(prepared.rig.solid.elements)} tetrahedra, "
        f"{len(prepared.rig.solid.boundary)} boundary facets; output {len(F)} facets; "
        f"{len(prepared.rig.handles)} handles, {problem.num_parameters} parameters; {limited}.\n\n"
        f"Preprocessing (this cache state): {preprocessing:.1f} s. "
        f"Optimisation: {result.nfev} evaluations in {optimisation:.2f} s wall, {cpu:.2f} s CPU "
        f"({result.nfev / optimisation:,.0f} evaluations/s). Deform + write at full resolution: {writing:.2f} s.\n\n"
        f"Final objective {result.fun:.6g} (seed {seed}); terms at the best: "
        + ", ".join(f"{k} {v:.4g}" for k, v in result.terms.items())
        + "\n\n"
    )
    return head + table(["stage", "seconds", "% of optimisation"], rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache-dir", default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-limits", action="store_true", help="the unconstrained workload (weighted sum alone)")
    parser.add_argument("--throughput", action="store_true", help="only one P = 200 evaluate_constrained batch, timed")
    parser.add_argument("--repeat", type=int, default=20)
    args = parser.parse_args(argv)
    if args.throughput:
        _, problem, _ = reference_problem(args.cache_dir, not args.no_limits)
        rate, wall, cpu = throughput(problem, repeat=args.repeat)
        print(
            f"Machine: {machine()}\n\nevaluate_constrained at P = {PARTICLES} on the bunny proxy "
            f"({'default limits' if problem.limits is not None else 'no limits'}): {rate:,.0f} evaluations/s "
            f"({wall:.1f} ms wall, {cpu:.1f} ms CPU per batch, median of {args.repeat})"
        )
        return 0
    print(run(args.cache_dir, args.seed, not args.no_limits))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
