"""Each compiled kernel of one evaluation against this machine's measured peak (a roofline).

``python -m benchmarks.bench_roofline [--repeat 15]``

1. The peak, measured here: a numba multiply-add loop over an L1-resident
   array (``fastmath``, so it vectorises; bounded by one store per cycle, the
   practical peak of a loop that writes) on one core and on every core
   (``prange``), the same multiply-adds summed in registers (no stores: the
   bound of a kernel that accumulates, such as the skinning), and a streaming triad
   ``a = b + s c`` over arrays far larger than the caches (bytes counted as
   STREAM does: 24 per element, the write-allocate read not counted).
2. Per kernel of ``Problem.evaluate_constrained`` at P = 200 on the bunny
   proxy (default energy and limits): its flops and its compulsory bytes per
   evaluation, counted from the kernel's loops (the ``count_*`` functions
   below say what each loop does per item; a square root or division counts
   as one flop, a comparison as none), the median wall time of one batch
   alone, and the achieved flop/s and bytes/s as fractions of the peaks.
   Compulsory bytes: each input array a shape reads and each output it
   writes, once per evaluation (the per-shape data fit in L2, so that is what
   crosses the memory interface when the batch does not fit in cache);
   constant arrays shared by the batch (the LBS matrix, faces, edges) are
   counted once per batch, divided by P. Each kernel is timed alone on the
   batch's arrays, warm in cache: a kernel above 100 % of the triad's bytes/s
   reads from cache, not memory.

The ray grid's counts depend on the shapes (the silhouette, which facets lie
over rays entered twice, how many grid points their boxes hold): they are
measured on the batch itself (8 shapes).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import get_num_threads, njit, prange

from .common import best_of, machine, table

LANES = 512  # doubles per thread: 4 KiB, L1-resident


@njit(fastmath=True, cache=True)
def _fma_loop(x, reps):
    """reps x len(x) multiply-adds x = a x + b on an L1-resident array: the loop
    vectorises (independent elements), so it runs at the core's vector FMA rate
    bounded by one store per cycle; no kernel of an evaluation does better."""
    a, b = 0.9999999, 1e-9
    for _ in range(reps):
        for i in range(x.shape[0]):
            x[i] = x[i] * a + b
    return x


@njit(parallel=True, fastmath=True, cache=True)
def _fma_parallel(x, reps):
    for t in prange(x.shape[0]):
        _fma_loop(x[t], reps)
    return x


@njit(fastmath=True, cache=True)
def _fma_reduction(x, reps):
    """reps x len(x) multiply-adds into accumulators, no stores: a kernel that
    keeps its sums in registers (the skinning kernel) is bounded by this rate,
    not by the store-bound loop's."""
    total = 0.0
    a = 0.9999999
    for _ in range(reps):
        for i in range(x.shape[0]):
            total += x[i] * a
    return total


@njit(parallel=True, fastmath=True, cache=True)
def _triad(a, b, c, s):
    for i in prange(a.shape[0]):
        a[i] = b[i] + s * c[i]


def _best(fn, repeat):
    """Best of ``repeat`` timed calls after one untimed (compiling, warming) call."""
    fn()
    return best_of(fn, repeat)


def peaks(repeat: int = 5) -> dict[str, float]:
    """flop/s on one core and on all (best of 8 ``repeat`` short runs: on a shared
    machine the best run is the one that had its cores), and triad bytes/s (best of ``repeat``)."""
    reps = 20_000
    one = np.random.default_rng(0).uniform(0.5, 1.0, LANES)
    flops = 2.0 * LANES * reps
    single = flops / _best(lambda: _fma_loop(one, reps), 8 * repeat)
    registers = flops / _best(lambda: _fma_reduction(one, reps), 8 * repeat)
    threads = get_num_threads()
    many = np.random.default_rng(0).uniform(0.5, 1.0, (threads, LANES))
    parallel = threads * flops / _best(lambda: _fma_parallel(many, reps), 8 * repeat)
    n = 1 << 25  # 3 x 256 MiB
    a, b, c = np.empty(n), np.ones(n), np.ones(n)
    triad = 24.0 * n / _best(lambda: _triad(a, b, c, 3.0), repeat)
    return {"flop/s, one core": single, "flop/s, one core, in registers": registers,
            f"flop/s, {threads} threads": parallel, "triad bytes/s": triad, "threads": threads}


# ---------------------------------------------------------------- counts per evaluation (flops, bytes)


def count_lbs(n, cols, P):
    """V' = M T: n x cols x 3 multiply-adds; reads T, writes V', M once per batch."""
    return 2.0 * n * cols * 3, 8.0 * (cols * 3 + n * 3) + 8.0 * n * cols / P


def count_geometry(s, f, P):
    """Per vertex: height 5, min 1, shift 1. Per facet: 6 differences, cross 9,
    squared norm 5, sqrt 1, area 1, reciprocal 1, unit normal . d_p 8, centroid
    height 3. Reads the s vertices, writes areas, n . d_p, facet and vertex heights."""
    return 7.0 * s + 35.0 * f, 8.0 * (3 * s + s + 3 * f) + 24.0 * f / P


def count_overhang_from_rows(s, f, P):
    """The geometry pass's facet arithmetic (:func:`count_geometry` less the
    vertex heights) plus per facet the hinge 2, its weight 3 and the sum 1:
    reads the s vertices and their heights, writes one value."""
    flops, _ = count_geometry(s, f, P)
    return flops - 7.0 * s + 6.0 * f, 8.0 * (3 * s + s) + 8.0


def count_heights(s, P):
    """Per vertex: height 5, min 1, shift 1. Reads the s vertices, writes s heights."""
    return 7.0 * s, 8.0 * (3 * s + s)


def count_arap(k, cols, P):
    """S = A T (k 3 x cols x 3 multiply-adds), T^T L T (cols^2 3 + cols 3 multiply-adds),
    per block the quartic's coefficients (~110) and ~5 Newton steps (~12 each).
    Reads T, writes S; A and L once per batch."""
    flops = 2.0 * (3 * k) * cols * 3 + 2.0 * (cols * cols * 3 + cols * 3) + k * (110 + 5 * 12)
    return flops, 8.0 * (cols * 3 + 9 * k) + 8.0 * (3 * k * cols + cols * cols) / P


def count_kabsch(s, P):
    """Per point: centre 3, covariance 18; deviation: rotate 15, difference 3,
    squared norm 5, max 0; plus the 3 x 3 rotation (~1,000: an SVD; Horn's
    quaternion is of that order too). Reads the s points and the rest points."""
    return 44.0 * s + 1000.0, 8.0 * 3 * s + 8.0 * 3 * s / P


def count_elements(n, edges, tets, P):
    """Per edge: 3 differences, squared length 5, ratio 1. Per tet: 9 differences,
    determinant 14, /6 1, ratio 1, sum 1. Reads the n vertices; edges, tets and
    their rest measures once per batch. (The useful work: the compiled pass reads
    each edge off every tet that has it, ~3.6 times per edge on the bunny proxy.)"""
    return 9.0 * edges + 26.0 * tets, 8.0 * 3 * n + (24.0 * edges + 40.0 * tets) / P


def count_overlap(s, f, silhouette_rows, kept, tested, hits, P):
    """Per vertex: plane 10, snapping 8. The entering count: per facet its
    projected area 5, per row a silhouette edge crosses 8 (its offset, the
    guess and the exact test; the edge nets and prefix sums are integer work).
    Per facet: its box 8; per facet kept (its box holds a ray entered twice):
    projected area 5, three edge functions 21, its height plane 18, the
    reciprocal 1; per point tested: the three stepped edge functions 3; per
    hit kept: its height 4, the depth sweep 2 (sorting: comparisons only).
    Reads the s vertices and heights, writes the hits (ray, facet: 8 bytes
    each) and reads them back."""
    flops = 18.0 * s + 5.0 * f + 8.0 * silhouette_rows + 8.0 * f + 45.0 * kept + 3.0 * tested + 6.0 * hits
    return flops, 8.0 * 4 * s + 16.0 * hits + 24.0 * f / P


def grid_counts(grid, V, heights, faces, shapes: int = 8):
    """Mean (rows crossed by silhouette edges, facets kept, their box points,
    hits on the rays entered twice) per shape of the restricted cast, counted here."""
    from supportless.energies.overlap_cast import _entering_counts, _plane_coordinates, edge_table
    from supportless.energies.ray_kernels import candidate_boxes, grid_setup

    nu, nv = int(grid.counts[0]), int(grid.counts[1])
    table_ = edge_table(faces)
    edges, _, _, offsets, incident, forward = table_
    totals = np.zeros(4)
    for p in range(shapes):
        plane = _plane_coordinates(np.ascontiguousarray(V[p]), len(V[p]), np.ascontiguousarray(grid.frame[:-1]))
        g = grid_setup(plane, grid.counts)[0]
        boxes, _, down = candidate_boxes(g, faces, nu, nv)
        net = np.add.reduceat(np.where(down[incident], np.where(forward, 1, -1), 0), offsets[:-1])
        ys = g[edges[net != 0], 1]
        low, high = np.floor(ys.min(axis=1)) + 1, np.minimum(np.floor(ys.max(axis=1)), nv - 1)
        crossed = np.maximum(high - np.maximum(low, 0) + 1, 0).sum()
        flagged = _entering_counts(g, down, table_, nu, nv)[:, :nu] >= 2
        summed = np.zeros((nv + 1, nu + 1), int)
        summed[1:, 1:] = flagged.cumsum(0).cumsum(1)
        x0, x1, y0, y1 = boxes.T
        boxed = (x1 >= x0) & (y1 >= y0)
        x0, x1, y0, y1 = (np.where(boxed, v, 0) for v in (x0, x1, y0, y1))
        kept = boxed & (summed[y1 + 1, x1 + 1] - summed[y0, x1 + 1] - summed[y1 + 1, x0] + summed[y0, x0] > 0)
        hits = grid.hits(V[p], faces, heights[p])
        ray_of_hit = np.repeat(np.arange(nu * nv), np.diff(hits.offsets))
        totals += [crossed, kept.sum(), ((x1 - x0 + 1) * (y1 - y0 + 1))[kept].sum(), flagged.ravel()[ray_of_hit].sum()]
    return totals / shapes


def run(repeat: int = 15) -> str:
    from supportless.energies.arap import _max_rotation_trace_3d, _quadratic_and_covariances
    from supportless.energies.overhang import VARIANTS, _overhang_from_rows
    from supportless.energies.overlap_cast import overlap_batch_rows
    from supportless.framework.rigging import skinning
    from supportless.framework.geometry.facets import surface_heights_3d
    from supportless.framework.problems.limits import aligned_deviations

    from .bench_reference import PARTICLES, reference_problem

    peak = peaks()
    _, problem, _ = reference_problem()
    rig, P = problem.rig, PARTICLES
    X = 0.3 * np.random.default_rng(0).uniform(problem.lower, problem.upper, (P, problem.num_parameters))
    batch = problem.batch(X)
    T = batch.transforms
    W = batch.surface_first_vertices
    s, f = len(rig.surface_vertex_ids), len(rig.surface_faces)
    n, cols = rig.lbs.shape
    F = np.ascontiguousarray(rig.surface_faces, dtype=np.int64)
    up = np.ascontiguousarray(problem.printer.up, dtype=np.float64)
    vertex_heights = surface_heights_3d(W, s, up)
    overhang = problem.energy.terms["overhang"]
    arap = problem.energy.terms["arap"]
    S = np.ascontiguousarray((arap.covariance @ T).reshape(-1, 3, 3))
    limits = problem.limits
    gauge = limits._surface_first_gauge
    grid = problem.energy.terms["intersection"].grid
    axes = np.ascontiguousarray(grid.frame[:-1])
    crossed, kept, tested, hits = grid_counts(grid, batch.surface_vertices, vertex_heights, F)
    edges = problem.energy.terms["intersection"].edges

    Tc = np.ascontiguousarray(T)

    kernels = [
        ("LBS V' = M T (skinning._deform_3d, surface and volume at once)", lambda: skinning.deform(rig.surface_first_lbs, T), count_lbs(n, cols, P)),
        (f"overhang, {overhang.variant} variant, from the rows (overhang._overhang_from_rows)",
         lambda: _overhang_from_rows(W, vertex_heights, F, up, overhang.tau, overhang.plate_tolerance, VARIANTS.index(overhang.variant)),
         count_overhang_from_rows(s, f, P)),
        ("vertex heights for the intersection (facets.surface_heights_3d)", lambda: surface_heights_3d(W, s, up), count_heights(s, P)),
        ("ARAP products A T, T^T L T (arap._quadratic_and_covariances)", lambda: _quadratic_and_covariances(arap.laplacian, arap.covariance, Tc), (count_arap(arap.num_clusters, cols, P)[0] - arap.num_clusters * 170.0, count_arap(arap.num_clusters, cols, P)[1])),
        ("ARAP max tr(R S), 64 blocks (arap._max_rotation_trace_3d)", lambda: _max_rotation_trace_3d(S), (arap.num_clusters * 170.0, 8.0 * 9 * arap.num_clusters)),
        ("self-intersection ray grid (overlap_cast.overlap_batch_rows)", lambda: overlap_batch_rows(W, s, axes, vertex_heights, F, grid.counts, edges), count_overlap(s, f, crossed, kept, tested, hits, P)),
        ("limit: Kabsch deviation (limits.aligned_deviations)", lambda: aligned_deviations(W, limits._rest_centred), count_kabsch(s, P)),
        ("limits: strain, inversion, volume (limits.tet_limits)", lambda: gauge.measure(W), count_elements(n, len(gauge.edges), len(gauge.elements), P)),
    ]
    # On a shared machine the all-threads loop may get less than one core's worth;
    # the peak is never taken below one core's. A kernel that keeps its sums in
    # registers is bounded by the multiply-add rate, not by one store per cycle:
    # that rate times the threads is the peak when it is higher.
    all_threads = peak[f"flop/s, {peak['threads']} threads"]
    in_registers = peak["flop/s, one core, in registers"] * peak["threads"]
    flop_peak = max(all_threads, peak["flop/s, one core"], in_registers)
    out_rows = []
    total_seconds = 0.0
    for label, fn, (flops, bytes_) in kernels:
        seconds = float(np.median([_time(fn) for _ in range(repeat)]))
        total_seconds += seconds
        flop_rate, byte_rate = flops * P / seconds, bytes_ * P / seconds
        out_rows.append([label, f"{flops:,.0f}", f"{bytes_:,.0f}", f"{flops / bytes_:.2f}", f"{1e3 * seconds:.2f}",
                         f"{flop_rate / 1e9:.2f}", f"{flop_rate / flop_peak:.1%}", f"{byte_rate / 1e9:.2f}", f"{byte_rate / peak['triad bytes/s']:.1%}"])
    full = float(np.median([_time(lambda: problem.evaluate_constrained(X)) for _ in range(repeat)]))
    head = (
        f"Machine: {machine()}\n\n"
        f"Measured peak: {peak['flop/s, one core'] / 1e9:.1f} Gflop/s on one core, "
        f"{all_threads / 1e9:.1f} Gflop/s on {peak['threads']} threads (numba multiply-add "
        f"loop storing each result), {peak['flop/s, one core, in registers'] / 1e9:.1f} Gflop/s on one core "
        f"with the sums in registers (x {peak['threads']} threads = {in_registers / 1e9:.1f}; the fractions below "
        f"are of {flop_peak / 1e9:.1f}), {peak['triad bytes/s'] / 1e9:.1f} GB/s streaming triad "
        f"(machine balance {flop_peak / peak['triad bytes/s']:.1f} flop/byte).\n\n"
        f"Bunny proxy: {n} vertices ({s} on the surface), {f} facets, {len(gauge.edges)} edges, {len(gauge.elements)} tets, "
        f"{cols} LBS columns, {arap.num_clusters} ARAP clusters, {int(grid.counts[0])} x {int(grid.counts[1])} rays; "
        f"per shape {crossed:,.0f} rows crossed by the down-facing silhouette, {kept:,.0f} facets over rays entered twice, "
        f"{tested:,.0f} box points, {hits:,.0f} hits on those rays.\n\n"
        f"P = {P}: one evaluate_constrained batch {1e3 * full:.1f} ms ({P / full:,.0f} evaluations/s); the kernels alone "
        f"{1e3 * total_seconds:.1f} ms (the rest: transforms, NumPy glue, the limits' normalisation).\n\n"
    )
    header = ["kernel", "flops / evaluation", "bytes / evaluation", "flop/byte", "ms per batch of 200",
              "Gflop/s", "of peak flop/s", "GB/s", "of triad bytes/s"]
    return head + table(header, out_rows)


def _time(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15)
    args = parser.parse_args(argv)
    print(run(args.repeat))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
