"""How the cost of one evaluation scales, as a PNG plot and a table.

``python -m benchmarks.bench_scaling [--out docs/bench/scaling.png]``

Four sweeps on the shared bunny, each timing one batch of P = 200 per term and
for the weighted sum (median of several calls, divided by P):

* tetrahedra: finer and coarser tets (edge length 0.10 ... 0.035 of the
  diagonal) under the same decimated surface: nothing may grow, the reduced
  ARAP least of all;
* surface facets: denser proxy surfaces (1,000 ... 20,000 input facets kept):
  the surface terms grow linearly, ARAP stays flat;
* handles: 4 ... 24 automatic handles on the default proxy;
* grid resolution: 32^2 ... 160^2 rays for the self-intersection term.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from supportless.framework.plumbing.cache import Cache
from supportless.framework.problems.energy import DeformationBatch, Printer
from supportless.framework.problems.pipeline import DEFAULT_TERMS, HandleSpec, TermSpec, build_problem, prepare
from supportless.framework.rigging.volume import VolumeOptions

from .common import ROOT, machine, require_bunny, table

P = 200
TERMS = ("arap", "overhang", "intersection")


def per_evaluation(problem, X, repeats: int = 5) -> dict[str, float]:
    """Microseconds per evaluation: each term alone on a fresh batch (so the
    shared deformed surface and facet quantities are included in each: a
    term's cost is what it costs on its own) and the weighted sum."""
    out = {}
    for name, term in problem.energy.terms.items():
        samples = []
        for _ in range(repeats):
            start = time.perf_counter()
            term(DeformationBatch(problem.context, X))
            samples.append(time.perf_counter() - start)
        out[name] = 1e6 * float(np.median(samples)) / len(X)
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        problem.evaluate(X)
        samples.append(time.perf_counter() - start)
    out["weighted sum"] = 1e6 * float(np.median(samples)) / len(X)
    return out


def parameters(problem, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(problem.lower, problem.upper, size=(P, problem.num_parameters))


def run(out: Path) -> str:
    bunny = str(require_bunny())
    cache = Cache()
    printer = Printer((0.0, 1.0, 0.0))
    sweeps: dict[str, list[tuple[float, dict[str, float]]]] = {"tetrahedra": [], "surface facets": [], "handles": [], "grid rays": []}
    rows = []

    # Tetrahedra: finer tets under the same (decimated) surface, so the
    # boundary barely changes and only the tet count grows.
    for edge in (0.10, 0.08, 0.06, 0.045, 0.035):
        prepared = prepare(bunny, handles=HandleSpec("auto", 11), volume=VolumeOptions(edge_length=edge), cache=cache)
        problem = build_problem(prepared, printer=printer)
        problem.evaluate(parameters(problem)[:2])  # compile / warm
        cost = per_evaluation(problem, parameters(problem))
        solid = prepared.rig.solid
        sweeps["tetrahedra"].append((len(solid.elements), cost))
        rows.append([f"edge {edge}", len(solid.elements), len(solid.boundary), 11, "default"] + [cost[k] for k in (*TERMS, "weighted sum")])

    # Surface facets: a denser proxy surface (more input facets kept, finer tets).
    for edge, facets in ((0.1, 1000), (0.06, 3000), (0.04, 10000), (0.03, 20000)):
        volume = VolumeOptions(edge_length=edge, max_input_facets=facets)
        prepared = prepare(bunny, handles=HandleSpec("auto", 11), volume=volume, cache=cache)
        problem = build_problem(prepared, printer=printer)
        problem.evaluate(parameters(problem)[:2])
        cost = per_evaluation(problem, parameters(problem))
        solid = prepared.rig.solid
        sweeps["surface facets"].append((len(solid.boundary), cost))
        rows.append([f"edge {edge}, {facets} input facets", len(solid.elements), len(solid.boundary), 11, "default"] + [cost[k] for k in (*TERMS, "weighted sum")])

    for count in (4, 8, 11, 16, 24):
        prepared = prepare(bunny, handles=HandleSpec("auto", count), cache=cache)
        problem = build_problem(prepared, printer=printer)
        problem.evaluate(parameters(problem)[:2])
        cost = per_evaluation(problem, parameters(problem))
        sweeps["handles"].append((count, cost))
        solid = prepared.rig.solid
        rows.append([f"{count} handles", len(solid.elements), len(solid.boundary), count, "default"] + [cost[k] for k in (*TERMS, "weighted sum")])

    prepared = prepare(bunny, handles=HandleSpec("auto", 11), cache=cache)
    for resolution in (32, 64, 96, 128, 160):
        terms = [t if t.name != "intersection" else TermSpec("intersection", t.weight, {"resolution": resolution}) for t in DEFAULT_TERMS]
        problem = build_problem(prepared, printer=printer, terms=terms)
        problem.evaluate(parameters(problem)[:2])
        cost = per_evaluation(problem, parameters(problem))
        sweeps["grid rays"].append((resolution * resolution, cost))
        solid = prepared.rig.solid
        rows.append([f"grid {resolution}^2", len(solid.elements), len(solid.boundary), 11, f"{resolution}^2"] + [cost[k] for k in (*TERMS, "weighted sum")])

    plot(sweeps, out)
    header = ["setup", "tetrahedra", "boundary facets", "handles", "grid", *[f"{t} (us/eval)" for t in TERMS], "weighted sum (us/eval)"]
    return f"Machine: {machine()}; P = {P}; plot: {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}\n\n" + table(header, rows)


def plot(sweeps, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(17, 4.2))
    for ax, (label, points) in zip(axes, sweeps.items()):
        xs = [x for x, _ in points]
        for key in (*TERMS, "weighted sum"):
            ax.plot(xs, [c[key] for _, c in points], marker="o", label=key, lw=2 if key == "weighted sum" else 1.2)
        ax.set_xlabel(label)
        ax.set_ylabel("microseconds per evaluation")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Cost per evaluation on the bunny (batch of {P}); reduced ARAP is flat in the tetrahedra")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "bench" / "scaling.png")
    args = parser.parse_args()
    print(run(args.out.resolve()))
