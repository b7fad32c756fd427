"""The Hausdorff limit is kept at every setting: a sweep of limits.hausdorff on the bunny.

``python -m benchmarks.bench_limits_sweep [--limits 0.01 0.02 0.05 0.1 0.2] [--budget 6000]``:
the shared bunny (11 automatic handles, default energy, the other limits at
their defaults), PSO at seed 0 with the given budget, the result stepped back
into the limits on the written surface (as the app does), then measured by the
independent outcome metric: the point-to-surface Hausdorff distance after the
best rigid alignment (experiments.measure.metrics.hausdorff_after_alignment).
Each row's measured value must be at or below its limit.
"""

from __future__ import annotations

import argparse
import time

from supportless.experiments.measure.metrics import hausdorff_after_alignment
from supportless.framework.problems.energy import Printer
from supportless.framework.problems.limits import Limits, step_back
from supportless.framework.problems.pipeline import HandleSpec, build_problem, prepare
from supportless.optimizers import Termination, minimize

from .common import machine, require_bunny, table


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--limits", type=float, nargs="+", default=[0.01, 0.02, 0.05, 0.1, 0.2])
    parser.add_argument("--budget", type=int, default=6000)
    args = parser.parse_args(argv)
    prepared = prepare(str(require_bunny()), handles=HandleSpec("auto", 11))
    rows = []
    for limit in args.limits:
        problem = build_problem(prepared, printer=Printer((0.0, 1.0, 0.0)), limits=Limits(hausdorff=limit))
        start = time.perf_counter()
        result = minimize(problem, problem.lower, problem.upper, "pso", termination=Termination(max_evaluations=args.budget), seed=0)
        kept = step_back(problem, result.x)
        rest_V, faces = problem.rest()
        _, measured = hausdorff_after_alignment(rest_V, problem.deform(kept.x)[0], faces)
        values = kept.measured
        binding = max(problem.limits.names, key=lambda n: problem.limits.normalise({k: [v] for k, v in values.items()})[0][problem.limits.names.index(n)])
        rows.append([
            f"{limit:g}", f"{100 * measured:.2f} %", "yes" if measured <= limit else "**no**", f"{100 * values['hausdorff']:.2f} %",
            f"{100 * values['volume']:.2f} %", f"{100 * values['stretch']:.1f} %", binding, f"{kept.t:.3f}", f"{time.perf_counter() - start:.1f}",
        ])
        print(rows[-1], flush=True)
    print(f"\nMachine: {machine()}\n")
    print(table(["limits.hausdorff", "measured Hausdorff (point to surface, aligned)", "within", "the limit's bound",
                 "volume change", "stretch", "binding limit", "step-back t", "seconds"], rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
