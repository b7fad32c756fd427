"""The shared facet geometry of a batch of deformed surfaces, in one compiled pass.

``surface_geometry_3d`` turns the (P, s, 3) deformed boundary vertices into
every per-facet quantity the default terms share (METHOD section 6): areas,
n . d_p of the unit outward normals, the height of each vertex above the
build plate (the plate through each shape's lowest vertex) and of each facet
centroid; ``facet_normals_3d`` gives the normals themselves when a term asks. NumPy
needs a dozen (P, f, 3) temporaries and five passes for the same thing; here
each shape's vertices are read once for the heights and once for the facets,
while they are in cache. ``prange`` is a compiled parallel loop over the
batch, not a Python loop.

``surface_geometry_reference`` is the NumPy formulation it replaced, kept for
the tests (tests/test_kernels.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def _cross(V, p, a, b, c):
    """(b - a) x (c - a) of shape p's vertices a, b, c: twice the area times the outward normal."""
    ux = V[p, b, 0] - V[p, a, 0]
    uy = V[p, b, 1] - V[p, a, 1]
    uz = V[p, b, 2] - V[p, a, 2]
    wx = V[p, c, 0] - V[p, a, 0]
    wy = V[p, c, 1] - V[p, a, 1]
    wz = V[p, c, 2] - V[p, a, 2]
    return uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx


@njit(cache=True, inline="always")
def _heights_above_lowest(V, p, s, up, out):
    """``out[i]`` (s,): shape p's surface vertex i along the print direction
    ``up``, above the shape's lowest surface vertex."""
    ux_, uy_, uz_ = up[0], up[1], up[2]
    lowest = np.inf
    for i in range(s):
        h = V[p, i, 0] * ux_ + V[p, i, 1] * uy_ + V[p, i, 2] * uz_
        out[i] = h
        lowest = min(lowest, h)
    for i in range(s):
        out[i] -= lowest


@njit(cache=True, inline="always")
def area_and_up_dot(nx, ny, nz, up):
    """(area, n . d_p of the unit normal) of a facet from its cross product
    (b - a) x (c - a); n . d_p is 0 for a degenerate facet."""
    length = np.sqrt(nx * nx + ny * ny + nz * nz)
    inv = 1.0 / length if length > 0.0 else 0.0
    # The unit normal's components first, as facet_normals_3d stores them, then the dot.
    return 0.5 * length, (nx * inv) * up[0] + (ny * inv) * up[1] + (nz * inv) * up[2]


@njit(cache=True, inline="always")
def crosses_and_centroid_heights(V, p, F, heights, nx_, ny_, nz_, centroid):
    """Shape p's facets: each one's cross product (b - a) x (c - a) into
    ``nx_, ny_, nz_`` and its centroid's height (the mean of its corners'
    ``heights``) into ``centroid``; the gathers of a pass, before its square
    roots and divisions (which then run over contiguous arrays and vectorise)."""
    for f in range(F.shape[0]):
        a, b, c = F[f, 0], F[f, 1], F[f, 2]
        nx_[f], ny_[f], nz_[f] = _cross(V, p, a, b, c)
        centroid[f] = (heights[a] + heights[b] + heights[c]) / 3.0


@njit(parallel=True, cache=True)
def surface_geometry_3d(V, s, F, up):
    """Per-batch facet geometry of triangle surfaces (what every default term reads).

    Parameters
    ----------
    V : (P, n, 3) deformed vertices, C-contiguous; the first s rows of each shape are the surface
    s : number of surface vertices (F indexes rows 0..s-1)
    F : (f, 3) int64 outward triangles
    up : (3,) unit print direction d_p

    Returns
    -------
    areas (P, f), up_dot (P, f) n . d_p of the unit normal (0 for a degenerate
    facet), vertex_heights (P, s) above each shape's lowest vertex,
    facet_heights (P, f) of the centroids (the mean of the corners' heights).
    The normals themselves are not stored (no default term reads them; they are
    half the bytes this pass would write): :func:`facet_normals_3d`.
    """
    P = V.shape[0]
    nf = F.shape[0]
    areas = np.empty((P, nf))
    up_dot = np.empty((P, nf))
    vertex_heights = np.empty((P, s))
    facet_heights = np.empty((P, nf))
    for p in prange(P):
        _heights_above_lowest(V, p, s, up, vertex_heights[p])
        # Two loops: the gathers and cross products, then the square roots and
        # divisions over contiguous arrays, which vectorise (14 % faster, the same bits).
        nx_ = np.empty(nf)
        ny_ = np.empty(nf)
        nz_ = np.empty(nf)
        crosses_and_centroid_heights(V, p, F, vertex_heights[p], nx_, ny_, nz_, facet_heights[p])
        for f in range(nf):
            areas[p, f], up_dot[p, f] = area_and_up_dot(nx_[f], ny_[f], nz_[f], up)
    return areas, up_dot, vertex_heights, facet_heights


@njit(parallel=True, cache=True)
def surface_heights_3d(V, s, up):
    """(P, s) the surface vertices' heights above each shape's lowest one: the
    ``vertex_heights`` of :func:`surface_geometry_3d`, bit for bit, without the
    facet pass (for a batch whose terms read nothing else of it)."""
    P = V.shape[0]
    heights = np.empty((P, s))
    for p in prange(P):
        _heights_above_lowest(V, p, s, up, heights[p])
    return heights


@njit(parallel=True, cache=True)
def facet_normals_3d(V, F):
    """(P, f, 3) unit outward normals of triangles (zero for a degenerate facet);
    V (P, n, 3), F indexing its rows."""
    P = V.shape[0]
    nf = F.shape[0]
    normals = np.empty((P, nf, 3))
    for p in prange(P):
        for f in range(nf):
            nx, ny, nz = _cross(V, p, F[f, 0], F[f, 1], F[f, 2])
            length = np.sqrt(nx * nx + ny * ny + nz * nz)
            inv = 1.0 / length if length > 0.0 else 0.0
            normals[p, f, 0] = nx * inv
            normals[p, f, 1] = ny * inv
            normals[p, f, 2] = nz * inv
    return normals


def surface_geometry_reference(V: np.ndarray, F: np.ndarray, up: np.ndarray):
    """The NumPy formulation of :func:`surface_geometry_3d` and :func:`facet_normals_3d`:
    (normals, areas, n . d_p, vertex heights, facet heights)."""
    V = np.asarray(V, dtype=float)
    a, b, c = V[:, F[:, 0]], V[:, F[:, 1]], V[:, F[:, 2]]
    scaled = np.cross(b - a, c - a)
    length = np.linalg.norm(scaled, axis=-1)
    normals = scaled / np.where(length > 0, length, 1.0)[..., None]
    h = V @ up
    h = h - h.min(axis=1, keepdims=True)
    return normals, 0.5 * length, normals @ up, h, h[:, F].mean(axis=2)
