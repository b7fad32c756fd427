"""Speed-up from one to two cores.

``python -m benchmarks.bench_cores``

1. Batch evaluation (P = 200, bunny proxy, all three terms) with numba and
   BLAS limited to one thread, then two, each in a fresh interpreter (thread
   counts are fixed at import).
2. Independent runs: four short jobs of the Hydra app on a built-in shape,
   one after another (joblib launcher, ``n_jobs=1``) against two at a time
   (``n_jobs=2``), with the cache warm so only the optimisation runs.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

from .common import ROOT, machine, require_bunny, table

EVAL_SNIPPET = r"""
import time, numpy as np
from supportless.framework.problems.energy import Printer
from supportless.framework.problems.pipeline import HandleSpec, build_problem, prepare
problem = build_problem(prepare({bunny!r}, handles=HandleSpec("auto", 11)), printer=Printer((0.0, 1.0, 0.0)))
X = np.random.default_rng(0).uniform(problem.lower, problem.upper, size=(200, problem.num_parameters))
problem.evaluate(X)
samples = []
for _ in range(15):
    start = time.perf_counter(); problem.evaluate(X); samples.append(time.perf_counter() - start)
print(200 / float(np.median(samples)))
"""


def _env(threads: int) -> dict[str, str]:
    env = dict(os.environ)
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env[var] = str(threads)
    return env


def evaluation_rows() -> list[list]:
    code = EVAL_SNIPPET.format(bunny=str(require_bunny()))
    rates = {}
    for threads in (1, 2):
        out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=_env(threads), capture_output=True, text=True, check=True)
        rates[threads] = float(out.stdout.strip().splitlines()[-1])
    return [
        ["batch evaluation, 1 thread", f"{rates[1]:,.0f} evaluations/s", ""],
        ["batch evaluation, 2 threads", f"{rates[2]:,.0f} evaluations/s", f"{rates[2] / rates[1]:.2f}x"],
    ]


def launcher_rows() -> list[list]:
    supportless = os.path.join(os.path.dirname(sys.executable), "supportless")
    seconds = {}
    with tempfile.TemporaryDirectory() as tmp:
        args = [supportless, "run", "-m", "mesh=figure", "budget=3000", "seed=0,1,2,3", "hydra/launcher=joblib", "output.renders=false", "output.slicer=false"]
        # Warm the cache (volume mesh, weights) and numba's compile cache first.
        subprocess.run(args[:4] + ["budget=50", "seed=0", f"hydra.sweep.dir={tmp}/warm"], cwd=tmp, capture_output=True, check=False)
        for jobs in (1, 2):
            start = time.perf_counter()
            proc = subprocess.run(
                args + [f"hydra.launcher.n_jobs={jobs}", f"hydra.sweep.dir={tmp}/jobs{jobs}"],
                cwd=tmp, env=_env(1), capture_output=True, text=True,
            )
            seconds[jobs] = time.perf_counter() - start
            if proc.returncode != 0:
                return [["joblib launcher", f"failed: {proc.stderr.strip().splitlines()[-1:]}", ""]]
    return [
        ["4 runs, joblib n_jobs=1 (1 thread each)", f"{seconds[1]:.1f} s", ""],
        ["4 runs, joblib n_jobs=2 (1 thread each)", f"{seconds[2]:.1f} s", f"{seconds[1] / seconds[2]:.2f}x"],
    ]


def run() -> str:
    rows = evaluation_rows() + launcher_rows()
    return f"Machine: {machine()}\n\n" + table(["what", "measured", "speed-up"], rows)


if __name__ == "__main__":
    print(run())
