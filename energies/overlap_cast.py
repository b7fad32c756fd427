"""The self-intersection volume of a batch straight from the skinned vertices, compiled.

Each shape's grid-plane coordinates are computed in the compiled loop from its
vertices while they are in cache (NumPy's product builds a (P, s, d-1) array
first), the rasteriser of :mod:`energies.raygrid` casts its rays, and only the
rays with 4 or more hits, the only ones that can reach depth 2, are sorted and
swept. ``prange`` is the compiled loop over the batch, not a Python loop.

Measured and not kept: a two-pass cast (count the down-facing facets per ray
first, then rasterise only the facets over rays with two or more). On the
bunny proxy half the facets lie over such rays (the ears over the body), and
the counting pass costs as much as it saves.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .raygrid import _grid_setup, _rasterise, sort_ray


@njit(cache=True)
def _plane_coordinates(W, count, axes):
    """(count, d-1) grid-plane coordinates of the first ``count`` rows of W
    (s', d): ``W[:count] @ axes.T``, written out per row."""
    k, d = axes.shape
    plane = np.empty((count, k))
    for i in range(count):
        for a in range(k):
            total = 0.0
            for b in range(d):
                total += W[i, b] * axes[a, b]
            plane[i, a] = total
    return plane


@njit(cache=True)
def _overlap_of_hits(rays, heights, facets, n, ray_count, entering):
    """:func:`_sort_by_ray` then :func:`_overlap_sweep`, for the rays with at least
    4 hits only (the others cannot reach depth 2): most rays of a shape cross
    its surface twice, and their hits are neither moved nor sorted. The kept
    rays get the same hits in the same order, so the sum is the same, bit for bit."""
    per_ray = np.zeros(ray_count, np.int64)
    for k in range(n):
        per_ray[rays[k]] += 1
    cursor = np.empty(ray_count, np.int64)
    kept = 0
    for r in range(ray_count):
        cursor[r] = kept
        if per_ray[r] >= 4:
            kept += per_ray[r]
    sorted_heights = np.empty(kept)
    sorted_facets = np.empty(kept, np.int32)
    for k in range(n):
        r = rays[k]
        if per_ray[r] >= 4:
            j = cursor[r]
            sorted_heights[j] = heights[k]
            sorted_facets[j] = facets[k]
            cursor[r] = j + 1
    total = 0.0
    start = 0
    for r in range(ray_count):
        if per_ray[r] < 4:
            continue
        stop = start + per_ray[r]
        sort_ray(sorted_heights, sorted_facets, start, stop)
        depth = 0
        previous = 0.0
        for k in range(start, stop):
            if depth >= 2:
                total += sorted_heights[k] - previous
            depth += 1 if entering[sorted_facets[k]] else -1
            previous = sorted_heights[k]
        start = stop
    return total


@njit(parallel=True, cache=True)
def _overlap_batch_rows(V, count, axes, heights, faces, counts):
    """The overlap of each shape straight from its vertices: V (P, n >= count, d),
    of which the first ``count`` rows are the surface; each shape's grid-plane
    coordinates are computed in the compiled loop while its vertices are in
    cache (NumPy's product builds a (P, s, d-1) array first)."""
    P = V.shape[0]
    out = np.zeros(P)
    for p in prange(P):
        plane = _plane_coordinates(V[p], count, axes)
        g, lo, step, cell_area = _grid_setup(plane, counts)
        if cell_area > 0.0:
            nu = counts[0]
            nv = counts[1] if counts.size > 1 else 1
            rays, hs, fs, n, entering = _rasterise(g, heights[p], faces, nu, nv)
            out[p] = cell_area * _overlap_of_hits(rays, hs, fs, n, nu * nv, entering)
    return out



def overlap_batch_rows(V, count, axes, heights, faces, counts):
    """(P,) doubly covered volume (area in 2D) of each shape: V (P, n >= count, d)
    whose first ``count`` rows are the surface, ``axes`` the grid plane's (d-1, d)
    frame rows, ``heights`` (P, count), ``faces`` (f, d) int64, ``counts`` the rays per side."""
    return _overlap_batch_rows(V, count, axes, heights, faces, counts)
