"""Evaluations per second of the energy terms on a bunny-scale rig.

Run: ``python -m benchmarks.bench_energies [--quick]``.

Setup (issue 3): the shared Stanford bunny, the pipeline's default volume proxy
(fTetWild, cached), 11 automatic handles (farthest-point sampling on interior
vertices), BBW weights, the default printer (+z, 45 degrees), default grid;
batch P = 200 random parameter vectors inside the default bounds (angles within
30 degrees, translations within 0.1 x diagonal).

Reported, as evaluations per second (P / wall seconds of one batch call, the
median of several calls) and CPU milliseconds per batch:

1. the shared per-batch quantities (deformed surface, facet normals, areas,
   heights), computed once per batch for all terms;
2. each term alone, given those quantities;
3. the full weighted sum from the parameters (what an optimizer pays);
4. scaling with the surface size (three proxies, inverse-distance weights:
   the cost of a term does not depend on the weights' quality);
5. scaling of the intersection term with the grid resolution;
6. the ray-grid rasteriser against Embree (trimesh + embreex), the
   well-kept ray engine, on the same rays;
7. ARAP against its cluster count;
8. the accuracy of the ray grid's overlap volume against the resolution, with
   and without the grid twist, on 40 random pairs of overlapping boxes;
9. what a fused compiled kernel for the shared facet quantities gives
   (measured here as first proposed; issue 11 adopted it: framework/geometry/facets.py).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
from numba import njit, prange

from supportless.framework.problems.energy import DeformationBatch, EnergyContext, Printer
from supportless.energies.raygrid import RayGrid
from supportless.framework.registry import ENERGIES
from supportless.framework.rigging.rig import Rig

BUNNY = Path(__file__).resolve().parents[2] / "shared" / "meshes" / "stanford-bunny.obj"
TERMS = ("arap", "overhang", "intersection")
WEIGHTS = {"arap": 1.0, "overhang": 1.0, "intersection": 10.0}


def timed(fn, repeats: int) -> tuple[float, float]:
    """(median wall seconds, median CPU seconds) of ``fn()`` after one warm-up."""
    fn()
    walls, cpus = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return float(np.median(walls)), float(np.median(cpus))


def row(label: str, P: int, wall: float, cpu: float) -> str:
    return f"| {label} | {P / wall:,.0f} | {1e3 * wall:.1f} | {1e3 * cpu:.1f} |"


def bunny_problem():
    from supportless.framework.problems.pipeline import HandleSpec, build_problem, prepare

    prepared = prepare(str(BUNNY), handles=HandleSpec("auto", 11))
    return build_problem(prepared)


def proxy_context(edge_length: float, max_input_facets: int, handles: int = 11) -> EnergyContext:
    """A bunny proxy (tet edge length, input decimated to ``max_input_facets``)
    with inverse-distance weights."""
    from supportless.framework.plumbing.cache import Cache
    from supportless.framework.meshes.mesh import load_mesh
    from supportless.framework.problems.pipeline import HandleSpec, build_solid, choose_handles
    from supportless.framework.rigging.volume import VolumeOptions

    solid, _ = build_solid(load_mesh(str(BUNNY)), VolumeOptions(edge_length=edge_length, max_input_facets=max_input_facets), Cache())
    chosen = choose_handles(HandleSpec("auto", handles), solid, None)
    d2 = ((solid.vertices[:, None, :] - chosen.centroids[None]) ** 2).sum(-1)
    w = 1.0 / (d2 + (1e-2 * solid.diagonal) ** 2)
    return EnergyContext(Rig(solid, chosen, w / w.sum(axis=1, keepdims=True)), Printer.default(3))


def random_parameters(context: EnergyContext, P: int, seed: int = 0) -> np.ndarray:
    from supportless.framework.rigging.skinning import parameter_bounds

    lower, upper = parameter_bounds(
        len(context.rig.handles), 3, max_angle=np.radians(30), max_translation=0.1, diagonal=context.rig.solid.diagonal
    )
    return np.random.default_rng(seed).uniform(lower, upper, size=(P, len(lower)))


def shared(context, X):
    batch = DeformationBatch(context, X)
    batch.surface_vertices, batch.up_dot_normals, batch.facet_areas, batch.facet_heights, batch.vertex_heights
    return batch


def term_rows(context, X, repeats, terms=None, label=""):
    P = len(X)
    terms = terms or {name: ENERGIES.create(name, context) for name in TERMS}
    batch = shared(context, X)
    lines = [row(f"{label}shared batch quantities", P, *timed(lambda: shared(context, X), repeats))]
    for name, term in terms.items():
        lines.append(row(f"{label}{name} (given the shared quantities)", P, *timed(lambda: term(batch), repeats)))

    def full():
        b = DeformationBatch(context, X)
        return sum(WEIGHTS[name] * term(b) for name, term in terms.items())

    lines.append(row(f"{label}**full weighted sum from x**", P, *timed(full, repeats)))
    return lines


@njit(parallel=True, cache=True)
def _fused_facets(V, F, up):
    """Proposal: areas, unit normals, n . d_p and centroid heights in one pass."""
    P, s, _ = V.shape
    f = F.shape[0]
    areas = np.empty((P, f))
    normals = np.empty((P, f, 3))
    updot = np.empty((P, f))
    heights = np.empty((P, f))
    for p in prange(P):
        low = np.inf
        for i in range(s):
            z = V[p, i, 0] * up[0] + V[p, i, 1] * up[1] + V[p, i, 2] * up[2]
            low = min(low, z)
        for k in range(f):
            a, b, c = F[k, 0], F[k, 1], F[k, 2]
            ux, uy, uz = V[p, b, 0] - V[p, a, 0], V[p, b, 1] - V[p, a, 1], V[p, b, 2] - V[p, a, 2]
            wx, wy, wz = V[p, c, 0] - V[p, a, 0], V[p, c, 1] - V[p, a, 1], V[p, c, 2] - V[p, a, 2]
            nx, ny, nz = 0.5 * (uy * wz - uz * wy), 0.5 * (uz * wx - ux * wz), 0.5 * (ux * wy - uy * wx)
            area = np.sqrt(nx * nx + ny * ny + nz * nz)
            inv = 1.0 / area if area > 0 else 1.0
            areas[p, k] = area
            normals[p, k, 0], normals[p, k, 1], normals[p, k, 2] = nx * inv, ny * inv, nz * inv
            updot[p, k] = (nx * up[0] + ny * up[1] + nz * up[2]) * inv
            zc = 0.0
            for j in (a, b, c):
                zc += V[p, j, 0] * up[0] + V[p, j, 1] * up[1] + V[p, j, 2] * up[2]
            heights[p, k] = zc / 3.0 - low
    return areas, normals, updot, heights


def embree_comparison(context, X, resolution: int, particles: int) -> list[str]:
    """Same rays, all hits per ray: Embree (scene rebuilt per deformed shape,
    as every particle is a new shape) against the rasteriser."""
    try:
        import trimesh
        from trimesh.ray.ray_pyembree import RayMeshIntersector
    except Exception as err:  # pragma: no cover - optional backend
        return [f"| Embree unavailable ({err}) | | | |"]
    batch = DeformationBatch(context, X[:particles])
    V = batch.surface_vertices
    faces = context.rig.surface_faces
    grid = RayGrid(context.printer.up, resolution)

    rays = []
    for p in range(particles):  # ray origins and directions, outside the timing
        plane = grid.hits(V[p], faces).origins @ grid.frame[:-1]
        low = (V[p] @ grid.frame[-1]).min() - 1.0
        rays.append((plane + low * grid.frame[-1], np.tile(grid.frame[-1], (len(plane), 1))))

    def embree():
        total = 0
        for p in range(particles):
            mesh = trimesh.Trimesh(V[p], faces, process=False)
            origins, directions = rays[p]
            locations, _, _ = RayMeshIntersector(mesh).intersects_location(origins, directions, multiple_hits=True)
            total += len(locations)
        return total

    scenes = [RayMeshIntersector(trimesh.Trimesh(V[p], faces, process=False)) for p in range(particles)]

    def embree_trace_only():
        return sum(
            len(scenes[p].intersects_location(*rays[p], multiple_hits=True)[0]) for p in range(particles)
        )

    def rasteriser():
        return sum(len(grid.hits(V[p], faces).heights) for p in range(particles))

    def batched():
        return grid.overlap(V, faces)

    counts = (embree(), rasteriser())
    lines = [
        row(f"Embree all-hits, {resolution}^2 rays, Python loop over {particles} shapes", particles, *timed(embree, 2)),
        row(f"Embree all-hits, scenes built outside the timing, {particles} shapes", particles, *timed(embree_trace_only, 2)),
        row(f"rasteriser hits, same rays, Python loop over {particles} shapes", particles, *timed(rasteriser, 3)),
        row(f"rasteriser + sweep, batched (overlap), {particles} shapes", particles, *timed(batched, 3)),
        f"| hits found: Embree {counts[0]}, rasteriser {counts[1]} | | | |",
    ]
    return lines


_BOX_TRIANGLES = np.array(
    # Corner b of the box has bit a set where it sits at hi along axis a.
    [[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
     [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]]
)


def _box_surface(lo, hi):
    corners = np.array([[hi[a] if (b >> a) & 1 else lo[a] for a in range(3)] for b in range(8)])
    return corners, _BOX_TRIANGLES


def overlap_accuracy(pairs: int = 40, seed: int = 0) -> list[str]:
    """Relative error of the two-box overlap volume (max and median over
    random pairs), aligned grid (twist 0) against the default twist."""
    from supportless.energies.raygrid import GRID_TWIST

    rng = np.random.default_rng(seed)
    shapes = []
    for _ in range(pairs):
        hi1 = rng.uniform(0.8, 1.5, 3)
        lo2 = rng.uniform(0.2, 0.6, 3) * hi1
        hi2 = lo2 + rng.uniform(0.8, 1.5, 3)
        overlap = np.prod(np.minimum(hi1, hi2) - lo2)
        v1, f1 = _box_surface(np.zeros(3), hi1)
        v2, f2 = _box_surface(lo2, hi2)
        shapes.append((np.vstack([v1, v2]), np.vstack([f1, f2 + 8]), overlap))
    lines = []
    for resolution in (32, 48, 64, 96, 128):
        cells = []
        for twist in (0.0, GRID_TWIST):
            grid = RayGrid((0, 0, 1), resolution, twist=twist)
            errors = np.array([abs(grid.overlap(V[None], F)[0] / ov - 1) for V, F, ov in shapes])
            cells.append(f"{100 * errors.max():.2f} % / {100 * np.median(errors):.2f} %")
        lines.append(f"| {resolution} x {resolution} | " + " | ".join(cells) + " |")
    return lines


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, skip the largest proxy")
    parser.add_argument("-P", type=int, default=200)
    args = parser.parse_args(argv)
    repeats = 3 if args.quick else 7
    P = args.P
    header = "| what | evaluations/s | wall ms per batch | CPU ms per batch |\n| --- | ---: | ---: | ---: |"
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at start; P = {P}")

    problem = bunny_problem()
    context = problem.context
    rig = context.rig
    print(
        f"\n## bunny, default proxy: {len(rig.solid.vertices)} vertices, {len(rig.solid.elements)} tets, "
        f"{len(rig.surface_faces)} surface facets, {len(rig.handles)} handles\n"
    )
    X = np.random.default_rng(0).uniform(problem.lower, problem.upper, size=(P, len(problem.lower)))
    print(header)
    for line in term_rows(context, X, repeats):
        print(line)
    print(row("problem.evaluate (pipeline's WeightedSum)", P, *timed(lambda: problem.evaluate(X), repeats)))

    up = np.asarray(context.printer.up)
    faces = np.ascontiguousarray(rig.surface_faces, dtype=np.int64)
    Vs = DeformationBatch(context, X).surface_vertices

    def today_given_vertices():
        # Like for like: the same deformed vertices given, only the facet quantities computed.
        batch = DeformationBatch(context, X)
        batch.surface_vertices = Vs  # a cached_property: setting it skips the skinning
        batch.up_dot_normals, batch.facet_areas, batch.facet_heights, batch.vertex_heights
        return batch

    print(row("proposal: fused facet kernel (areas, normals, n.d, heights), given V", P, *timed(lambda: _fused_facets(Vs, faces, up), repeats)))
    print(row("today: the same quantities, given V (DeformationBatch)", P, *timed(today_given_vertices, repeats)))

    print("\n## scaling with the surface size (inverse-distance weights)\n")
    print("| proxy (edge length, input facets) | tets | facets | " + " | ".join(f"{t} evals/s" for t in TERMS) + " | shared evals/s | full evals/s |")
    print("| --- | ---: | ---: |" + " ---: |" * (len(TERMS) + 2))
    sizes = ((0.1, 1000), (0.06, 3000), (0.04, 10000), (0.03, 20000))
    for edge, facets in sizes[:2] if args.quick else sizes:
        ctx = proxy_context(edge, facets)
        Xs = random_parameters(ctx, P)
        terms = {name: ENERGIES.create(name, ctx) for name in TERMS}
        batch = shared(ctx, Xs)
        rates = [P / timed(lambda: term(batch), repeats)[0] for term in terms.values()]
        shared_rate = P / timed(lambda: shared(ctx, Xs), repeats)[0]

        def full():
            b = DeformationBatch(ctx, Xs)
            return sum(WEIGHTS[n] * t(b) for n, t in terms.items())

        full_rate = P / timed(full, repeats)[0]
        print(
            f"| {edge}, {facets} | {len(ctx.rig.solid.elements)} | {len(ctx.rig.surface_faces)} | "
            + " | ".join(f"{r:,.0f}" for r in rates)
            + f" | {shared_rate:,.0f} | {full_rate:,.0f} |"
        )

    print("\n## intersection term against the grid resolution (default proxy)\n")
    print(header)
    batch = shared(context, X)
    for resolution in (32, 64, 128, 256):
        term = ENERGIES.create("intersection", context, resolution=resolution)
        print(row(f"intersection, {resolution} x {resolution} rays", P, *timed(lambda: term(batch), repeats)))

    print("\n## rasteriser against Embree (default proxy)\n")
    print(header)
    for line in embree_comparison(context, X, 64, 10):
        print(line)

    print("\n## overlap volume error, 40 random box pairs (max / median)\n")
    print("| rays | aligned grid | twisted grid (default) |\n| --- | ---: | ---: |")
    for line in overlap_accuracy():
        print(line)

    print("\n## ARAP against the cluster count (default proxy)\n")
    print(header)
    for clusters in (16, 64, 256, "elements"):
        term = ENERGIES.create("arap", context, clusters=clusters)
        print(row(f"arap, clusters = {clusters} ({term.num_clusters})", P, *timed(lambda: term(batch), repeats)))


if __name__ == "__main__":
    main()
