"""Throughput of the layer-based support energy (energies.support) on the bunny proxy.

P particles at random points of the default box bounds, the bunny printed
+y up with 11 automatic handles (the issue's setting); the energy is timed on
its own (the batch's shared quantities computed beforehand, as another term
would have) and with the deformation itself. Best of ``--repeat`` calls, in
wall time, and in CPU time (all threads), which the other engineers' load
on the shared machine does not inflate: 2 / CPU time is what two free cores
give.

    python -m benchmarks.bench_support
    python -m benchmarks.bench_support --resolutions 32 48 64 --particles 200

Machine: whatever runs it; on the 2 shared cores of the development machine
the figures vary 2-3x with the other engineers' load.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks.common import machine, require_bunny, table


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_support", description=__doc__.split("\n\n")[0])
    parser.add_argument("--particles", type=int, default=200)
    parser.add_argument("--resolutions", type=int, nargs="+", default=[32, 48, 64])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    from supportless.energies.support import SupportEnergy
    from supportless.framework.problems.energy import Printer
    from supportless.framework.problems.pipeline import HandleSpec, build_problem, prepare

    prepared = prepare(str(require_bunny()), handles=HandleSpec("auto", 11))
    problem = build_problem(prepared, printer=Printer((0.0, 1.0, 0.0)))
    rng = np.random.default_rng(0)
    X = problem.lower + rng.random((args.particles, problem.lower.size)) * (problem.upper - problem.lower)
    rows = []
    for resolution in args.resolutions:
        for bridges in (True, False):
            energy = SupportEnergy(problem.context, resolution=resolution, bridges=bridges)
            energy(problem.batch(X[:2]))  # compile (or load the cache)
            alone, whole, cpu = np.inf, np.inf, np.inf
            for _ in range(args.repeat):
                batch = problem.batch(X)
                _ = batch.up_dot_normals, batch.vertex_heights, batch.surface_vertices
                started, started_cpu = time.perf_counter(), time.process_time()
                energy(batch)
                alone = min(alone, time.perf_counter() - started)
                cpu = min(cpu, time.process_time() - started_cpu)
                started = time.perf_counter()
                energy(problem.batch(X))
                whole = min(whole, time.perf_counter() - started)
            rows.append([
                resolution, "on" if bridges else "off", args.particles / alone, args.particles / whole,
                1e3 * cpu / args.particles, 2 * args.particles / cpu,
            ])
    print(f"Machine: {machine()}; bunny proxy, {len(problem.rig.surface_faces)} facets, P = {args.particles}.")
    print(table(
        ["resolution", "bridges", "evaluations/s (energy)", "evaluations/s (with deformation)",
         "CPU ms per evaluation (energy)", "evaluations/s on 2 free cores (energy)"],
        rows,
    ))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
