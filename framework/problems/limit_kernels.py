"""The compiled kernels of the distortion limits: aligned deviation (Kabsch) and the element pass.

Each has a 3D kernel with the dimension written out (scalar accumulators the
compiler keeps in registers and vectorises; a loop over ``range(d)`` with d
known only at run time keeps them in memory) and the dimension-generic kernel
it replaced, which serves 2D and is the tests' reference
(tests/test_kernels.py). ``prange`` is the compiled loop over the batch.

The element pass of a tetrahedral mesh runs as :func:`tet_limits`: the edge
strain is read off each tetrahedron's six edges (every edge of the mesh is one
of them), so one gather of four corners serves the volume, the inversion and
the strain, and a block of ``LANES`` shapes is transposed into a (n, 3, LANES)
buffer first, so the arithmetic runs with the shapes in the vector lanes (the
per-shape loop gathers scalars and does not vectorise).
"""

from __future__ import annotations

import numpy as np
from numba import carray, njit, prange

from ..geometry.quaternion import horn_top_eigen
from ..plumbing.scratch import stack_doubles


def aligned_deviations(V, rest_centred):
    """(P,) largest corresponding-vertex distance after the best rigid alignment:
    V (P, n >= s, d) whose first s = len(rest_centred) rows are the points."""
    if V.shape[2] == 3:
        return _aligned_deviations_3d(V, rest_centred)
    return _aligned_deviations_any(V, rest_centred)


def element_limits(V, edges, inverse_squared_lengths, elements, inverse_volumes):
    """(strain, flattest volume ratio, total volume), each (P,): see :func:`_element_limits_any`."""
    if V.shape[2] == 3:
        return _element_limits_3d(V, edges, inverse_squared_lengths, elements, inverse_volumes)
    return _element_limits_any(V, edges, inverse_squared_lengths, elements, inverse_volumes)


#: Shapes per block of :func:`tet_limits`: one AVX-512 register of doubles (P = 200 is 25 full blocks).
LANES = 8

#: The corner pairs of a tetrahedron's edges, in the column order of ``tet_edges``.
TET_EDGES = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))


@njit(parallel=True, fastmath=True, cache=True)
def tet_limits(V, elements, inverse_volumes, tet_edges):
    """(strain, flattest volume ratio, total volume), each (P,), of tetrahedra (d = 3).

    The same values as :func:`element_limits` over the edge list ``edges``
    when ``tet_edges[t, k]`` is the inverse squared rest length of edge
    ``TET_EDGES[k]`` of element t and every edge of ``edges`` is an edge of some
    element (``ElementGauge`` checks both and uses the edge list otherwise).
    """
    P, n = V.shape[0], V.shape[1]
    strain = np.zeros(P)
    flattest = np.full(P, np.inf)
    volume = np.zeros(P)
    blocks = (P + LANES - 1) // LANES
    for block in prange(blocks):
        first = block * LANES
        count = min(LANES, P - first)
        W = np.empty((n, 3, LANES))
        _transpose_lanes(V, first, count, W)
        acc = np.empty((4, LANES))
        _tet_pass(W, elements, inverse_volumes, tet_edges, acc)
        for q in range(count):
            strain[first + q] = max(np.sqrt(acc[0, q]) - 1.0, 1.0 - np.sqrt(acc[1, q]))
            flattest[first + q] = acc[2, q]
            volume[first + q] = acc[3, q]
    return strain, flattest, volume


@njit(fastmath=True, cache=True)
def _transpose_lanes(V, first, count, W):
    """W[i, k, q] = V[first + q, i, k]; lanes past ``count`` repeat the first shape."""
    for q in range(LANES):
        src = first + (q if q < count else 0)
        for i in range(W.shape[0]):
            W[i, 0, q] = V[src, i, 0]
            W[i, 1, q] = V[src, i, 1]
            W[i, 2, q] = V[src, i, 2]


#: The accumulators of :func:`_tet_pass`, 4 x LANES doubles on its stack: in a
#: heap array LLVM checked them against the four corners once per element, which
#: cost as much as the arithmetic.
_lane_scratch = stack_doubles(4 * LANES)


@njit(fastmath=True, cache=True)
def _tet_pass(W, elements, inverse_volumes, tet_edges, out):
    """One pass over the elements for the LANES shapes of W: out (4, LANES) gets
    the largest and smallest squared length ratio, the flattest volume ratio and
    the total volume of each lane. The inner loop runs over the lanes and vectorises."""
    acc = carray(_lane_scratch(), (4, LANES))
    for q in range(LANES):
        acc[0, q] = 1.0
        acc[1, q] = 1.0
        acc[2, q] = np.inf
        acc[3, q] = 0.0
    for t in range(elements.shape[0]):
        A, B, C, D = W[elements[t, 0]], W[elements[t, 1]], W[elements[t, 2]], W[elements[t, 3]]
        iv = inverse_volumes[t]
        e0, e1, e2 = tet_edges[t, 0], tet_edges[t, 1], tet_edges[t, 2]
        e3, e4, e5 = tet_edges[t, 3], tet_edges[t, 4], tet_edges[t, 5]
        for q in range(LANES):
            ax, ay, az = A[0, q], A[1, q], A[2, q]
            bx, by, bz = B[0, q], B[1, q], B[2, q]
            cx, cy, cz = C[0, q], C[1, q], C[2, q]
            dx, dy, dz = D[0, q], D[1, q], D[2, q]
            ux, uy, uz = bx - ax, by - ay, bz - az
            vx, vy, vz = cx - ax, cy - ay, cz - az
            wx, wy, wz = dx - ax, dy - ay, dz - az
            vol = (ux * (vy * wz - vz * wy) - uy * (vx * wz - vz * wx) + uz * (vx * wy - vy * wx)) / 6.0
            r0 = (ux * ux + uy * uy + uz * uz) * e0
            r1 = (vx * vx + vy * vy + vz * vz) * e1
            r2 = (wx * wx + wy * wy + wz * wz) * e2
            gx, gy, gz = cx - bx, cy - by, cz - bz
            r3 = (gx * gx + gy * gy + gz * gz) * e3
            gx, gy, gz = dx - bx, dy - by, dz - bz
            r4 = (gx * gx + gy * gy + gz * gz) * e4
            gx, gy, gz = dx - cx, dy - cy, dz - cz
            r5 = (gx * gx + gy * gy + gz * gz) * e5
            acc[0, q] = max(acc[0, q], max(max(max(r0, r1), max(r2, r3)), max(r4, r5)))
            acc[1, q] = min(acc[1, q], min(min(min(r0, r1), min(r2, r3)), min(r4, r5)))
            acc[2, q] = min(acc[2, q], vol * iv)
            acc[3, q] += vol
    for k in range(4):
        for q in range(LANES):
            out[k, q] = acc[k, q]


@njit(cache=True)
def _optimal_rotation(H):
    """The proper rotation R that maximises trace(R H), H = sum_i r_i w_i^T (3 x 3):
    R r_i best matches w_i. Horn's unit quaternion (1987), the eigenvector of the
    largest eigenvalue of a symmetric 4 x 4 matrix, by cyclic Jacobi sweeps.

    The same rotation as the SVD with the reflection fix (Kabsch; agrees to 1e-13
    on random and reflected point sets) at a third of LAPACK's 3 x 3 SVD cost,
    and never a reflection, so no determinant test.
    """
    _, q = horn_top_eigen(H)
    w, x, y, z = q[0], q[1], q[2], q[3]
    norm = w * w + x * x + y * y + z * z
    R = np.empty((3, 3))
    R[0, 0] = (w * w + x * x - y * y - z * z) / norm
    R[0, 1] = 2.0 * (x * y - w * z) / norm
    R[0, 2] = 2.0 * (x * z + w * y) / norm
    R[1, 0] = 2.0 * (x * y + w * z) / norm
    R[1, 1] = (w * w - x * x + y * y - z * z) / norm
    R[1, 2] = 2.0 * (y * z - w * x) / norm
    R[2, 0] = 2.0 * (x * z - w * y) / norm
    R[2, 1] = 2.0 * (y * z + w * x) / norm
    R[2, 2] = (w * w - x * x - y * y + z * z) / norm
    return R


@njit(parallel=True, fastmath=True, cache=True)
def _aligned_deviations_3d(V, rest):
    """:func:`_aligned_deviations_any` for d = 3, written out.

    Each shape's rows are read as one flat array (3 i + k): with the stride a
    compile-time 3 the two passes over the points vectorise. The rotation is
    :func:`_optimal_rotation` (Horn's quaternion), not a LAPACK SVD.
    """
    P, n = V.shape[0], V.shape[1]
    s = rest.shape[0]
    flat = V.reshape(P, n * 3)
    r = rest.reshape(s * 3)
    deviation = np.empty(P)
    for p in prange(P):
        W = flat[p]
        cx = cy = cz = 0.0
        h00 = h01 = h02 = h10 = h11 = h12 = h20 = h21 = h22 = 0.0
        for i in range(s):
            x, y, z = W[3 * i], W[3 * i + 1], W[3 * i + 2]
            rx, ry, rz = r[3 * i], r[3 * i + 1], r[3 * i + 2]
            cx += x
            cy += y
            cz += z
            h00 += rx * x
            h01 += rx * y
            h02 += rx * z
            h10 += ry * x
            h11 += ry * y
            h12 += ry * z
            h20 += rz * x
            h21 += rz * y
            h22 += rz * z
        cx /= s
        cy /= s
        cz /= s
        # sum_i r_i (w_i - c)^T = sum_i r_i w_i^T, the rest points being centred.
        H = np.empty((3, 3))
        H[0, 0], H[0, 1], H[0, 2] = h00, h01, h02
        H[1, 0], H[1, 1], H[1, 2] = h10, h11, h12
        H[2, 0], H[2, 1], H[2, 2] = h20, h21, h22
        R = _optimal_rotation(H)
        r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
        r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
        r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
        worst = 0.0
        for i in range(s):
            rx, ry, rz = r[3 * i], r[3 * i + 1], r[3 * i + 2]
            gx = W[3 * i] - cx - (r00 * rx + r01 * ry + r02 * rz)
            gy = W[3 * i + 1] - cy - (r10 * rx + r11 * ry + r12 * rz)
            gz = W[3 * i + 2] - cz - (r20 * rx + r21 * ry + r22 * rz)
            worst = max(worst, gx * gx + gy * gy + gz * gz)
        deviation[p] = np.sqrt(worst)
    return deviation


@njit(parallel=True, fastmath=True, cache=True)
def _element_limits_3d(V, edges, inverse_squared_lengths, elements, inverse_volumes):
    """:func:`_element_limits_any` for tetrahedra, written out."""
    P = V.shape[0]
    strain = np.zeros(P)
    flattest = np.full(P, np.inf)
    volume = np.zeros(P)
    for p in prange(P):
        high = 1.0
        low = 1.0
        for e in range(edges.shape[0]):
            i, j = edges[e, 0], edges[e, 1]
            gx = V[p, i, 0] - V[p, j, 0]
            gy = V[p, i, 1] - V[p, j, 1]
            gz = V[p, i, 2] - V[p, j, 2]
            ratio = (gx * gx + gy * gy + gz * gz) * inverse_squared_lengths[e]
            high = max(high, ratio)
            low = min(low, ratio)
        strain[p] = max(np.sqrt(high) - 1.0, 1.0 - np.sqrt(low))
        least = np.inf
        total = 0.0
        for t in range(elements.shape[0]):
            a, b, c, q = elements[t, 0], elements[t, 1], elements[t, 2], elements[t, 3]
            ux, uy, uz = V[p, b, 0] - V[p, a, 0], V[p, b, 1] - V[p, a, 1], V[p, b, 2] - V[p, a, 2]
            vx, vy, vz = V[p, c, 0] - V[p, a, 0], V[p, c, 1] - V[p, a, 1], V[p, c, 2] - V[p, a, 2]
            wx, wy, wz = V[p, q, 0] - V[p, a, 0], V[p, q, 1] - V[p, a, 1], V[p, q, 2] - V[p, a, 2]
            vol = (ux * (vy * wz - vz * wy) - uy * (vx * wz - vz * wx) + uz * (vx * wy - vy * wx)) / 6.0
            least = min(least, vol * inverse_volumes[t])
            total += vol
        flattest[p] = least
        volume[p] = total
    return strain, flattest, volume


@njit(parallel=True, fastmath=True, cache=True)
def _aligned_deviations_any(V, rest_centred):
    """Per shape: the largest corresponding-vertex distance after Kabsch, compiled.

    V is (P, n >= s, d); its first s = len(rest_centred) rows per shape are the
    points (the batch's surface-first skinning carries the interior behind them).

    numpy needs several (P, s, d) temporaries and a batched SVD for the same
    thing, five times slower at P = 200 on the bunny proxy.
    """
    P, d = V.shape[0], V.shape[2]
    s = rest_centred.shape[0]
    deviation = np.empty(P)
    for p in prange(P):
        W = V[p]
        centre = np.zeros(d)
        for i in range(s):
            for k in range(d):
                centre[k] += W[i, k]
        centre /= s
        H = np.zeros((d, d))
        for i in range(s):
            for a in range(d):
                ra = rest_centred[i, a]
                for b in range(d):
                    H[a, b] += ra * W[i, b]
        # sum_i r_i (w_i - c)^T = sum_i r_i w_i^T, the rest points being centred.
        U, _, Vt = np.linalg.svd(H)
        R = Vt.T @ U.T
        if np.linalg.det(R) < 0.0:
            for a in range(d):
                Vt[d - 1, a] = -Vt[d - 1, a]
            R = Vt.T @ U.T
        worst = 0.0
        for i in range(s):
            gap = 0.0
            for a in range(d):
                rotated = 0.0
                for b in range(d):
                    rotated += R[a, b] * rest_centred[i, b]
                g = W[i, a] - centre[a] - rotated
                gap += g * g
            worst = max(worst, gap)
        deviation[p] = np.sqrt(worst)
    return deviation



@njit(parallel=True, fastmath=True, cache=True)
def _element_limits_any(V, edges, inverse_squared_lengths, elements, inverse_volumes):
    """Largest |l'/l - 1| over edges, smallest vol'/vol over elements and the
    total volume (the enclosed volume of the boundary, for a tet mesh), per shape.

    One compiled pass per shape (numpy needs (P, e, d) temporaries for each);
    ``prange`` is the loop over the batch. The strain takes the extreme squared
    length ratios and one square root each, not one per edge; ``fastmath`` lets
    the min/max reductions vectorise (values agree with the strict order to 1e-15).
    """
    P, d = V.shape[0], V.shape[2]
    strain = np.zeros(P)
    flattest = np.full(P, np.inf)
    volume = np.zeros(P)
    for p in prange(P):
        W = V[p]
        high = 1.0
        low = 1.0
        for e in range(edges.shape[0]):
            i, j = edges[e, 0], edges[e, 1]
            s = 0.0
            for k in range(d):
                g = W[i, k] - W[j, k]
                s += g * g
            ratio = s * inverse_squared_lengths[e]
            high = max(high, ratio)
            low = min(low, ratio)
        strain[p] = max(np.sqrt(high) - 1.0, 1.0 - np.sqrt(low))
        least = np.inf
        total = 0.0
        if d == 3:
            for t in range(elements.shape[0]):
                a, b, c, q = elements[t, 0], elements[t, 1], elements[t, 2], elements[t, 3]
                ux, uy, uz = W[b, 0] - W[a, 0], W[b, 1] - W[a, 1], W[b, 2] - W[a, 2]
                vx, vy, vz = W[c, 0] - W[a, 0], W[c, 1] - W[a, 1], W[c, 2] - W[a, 2]
                wx, wy, wz = W[q, 0] - W[a, 0], W[q, 1] - W[a, 1], W[q, 2] - W[a, 2]
                vol = (ux * (vy * wz - vz * wy) - uy * (vx * wz - vz * wx) + uz * (vx * wy - vy * wx)) / 6.0
                least = min(least, vol * inverse_volumes[t])
                total += vol
        else:
            for t in range(elements.shape[0]):
                a, b, c = elements[t, 0], elements[t, 1], elements[t, 2]
                ux, uy = W[b, 0] - W[a, 0], W[b, 1] - W[a, 1]
                vx, vy = W[c, 0] - W[a, 0], W[c, 1] - W[a, 1]
                vol = (ux * vy - uy * vx) / 2.0
                least = min(least, vol * inverse_volumes[t])
                total += vol
        flattest[p] = least
        volume[p] = total
    return strain, flattest, volume


# --------------------------------------------------------------------------- surface strain quantile


#: Bins of the strain histogram that narrows the selection of :func:`batch_strain_quantiles`.
STRAIN_BINS = 256


@njit(parallel=True, cache=True)
def batch_strain_quantiles(V, edges, inverse_lengths, weights, target):
    """(P,) the weighted quantile of the edge strains |l'/l - 1| of each shape.

    V is (P, n >= s, d) (the edges index its first rows); ``inverse_lengths``
    (e,) are 1 / rest length; ``target`` is q times the total weight. The
    quantile is the smallest strain s with weight(strain <= s) >= target.

    Per shape: one pass for the strains and their maximum; one pass that bins
    the weights in STRAIN_BINS equal bins over [0, max] (the bin of a strain
    grows with it, so every strain of a lower bin is smaller than every one of
    a higher bin); the bin where the cumulative weight reaches ``target`` holds
    the answer, which :func:`_weighted_select` finds among that bin's strains
    alone. No sort; the selection sees a few edges, not all of them (on the
    figure's surface at P = 200 this is twice as fast as selecting among all).
    Not ``fastmath``: the comparisons must be exact so that the value returned
    is one of the strains.
    """
    P, d = V.shape[0], V.shape[2]
    E = edges.shape[0]
    out = np.empty(P)
    for p in prange(P):
        strain = np.empty(E)
        W = V[p]
        largest = 0.0
        if d == 3:
            for e in range(E):
                i, j = edges[e, 0], edges[e, 1]
                gx, gy, gz = W[i, 0] - W[j, 0], W[i, 1] - W[j, 1], W[i, 2] - W[j, 2]
                s = abs(np.sqrt(gx * gx + gy * gy + gz * gz) * inverse_lengths[e] - 1.0)
                strain[e] = s
                largest = max(largest, s)
        else:
            for e in range(E):
                i, j = edges[e, 0], edges[e, 1]
                s = 0.0
                for k in range(d):
                    g = W[i, k] - W[j, k]
                    s += g * g
                s = abs(np.sqrt(s) * inverse_lengths[e] - 1.0)
                strain[e] = s
                largest = max(largest, s)
        if not largest > 0.0:  # all zero (the rest pose), or NaN
            out[p] = largest
            continue
        scale = STRAIN_BINS / largest
        mass = np.zeros(STRAIN_BINS)
        count = np.zeros(STRAIN_BINS, dtype=np.int64)
        for e in range(E):
            b = min(int(strain[e] * scale), STRAIN_BINS - 1)
            mass[b] += weights[e]
            count[b] += 1
        below = 0.0
        chosen = STRAIN_BINS - 1  # where rounding leaves the total short of target (q = 1): the top bin
        for b in range(STRAIN_BINS):
            if below + mass[b] >= target:
                chosen = b
                break
            below += mass[b]
        if chosen == STRAIN_BINS - 1 and below + mass[chosen] < target:
            below = 0.0
            for b in range(STRAIN_BINS - 1):
                below += mass[b]
        values = np.empty(count[chosen])
        share = np.empty(count[chosen])
        k = 0
        for e in range(E):
            if min(int(strain[e] * scale), STRAIN_BINS - 1) == chosen:
                values[k] = strain[e]
                share[k] = weights[e]
                k += 1
        out[p] = _weighted_select(values, share, target - below)
    return out


@njit(cache=True)
def _weighted_select(values, weights, target):
    """The smallest v of ``values`` with sum(weights[values <= v]) >= target (0 < target
    <= sum(weights), weights > 0): quickselect with a three-way partition
    (median-of-three pivot), reordering both arrays in place.

    Invariant: the answer lies in values[lo:hi+1], and ``below`` (the weight of
    everything left of lo, all smaller) is < target.
    """
    lo, hi = 0, len(values) - 1
    below = 0.0
    pivot = values[0] if len(values) else np.nan
    while lo < hi:
        a, b, c = values[lo], values[(lo + hi) >> 1], values[hi]
        pivot = max(min(a, b), min(max(a, b), c))
        lt, i, gt = lo, lo, hi
        less = 0.0
        equal = 0.0
        while i <= gt:
            v = values[i]
            if v < pivot:
                values[i], values[lt] = values[lt], v
                weights[i], weights[lt] = weights[lt], weights[i]
                less += weights[lt]
                lt += 1
                i += 1
            elif v > pivot:
                values[i], values[gt] = values[gt], v
                weights[i], weights[gt] = weights[gt], weights[i]
                gt -= 1
            else:
                equal += weights[i]
                i += 1
        # values[lo:lt] < pivot, values[lt:gt+1] == pivot, values[gt+1:hi+1] > pivot
        if below + less >= target:
            hi = lt - 1
        elif below + less + equal >= target:
            return pivot
        else:
            below += less + equal
            lo = gt + 1
    if lo == hi:
        return values[lo]
    return pivot  # rounding left nothing above the last pivot: it is the largest value
