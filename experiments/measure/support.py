"""Support of a surface: its facet normals, the risky facets and the support volume by column casting.

:func:`support_volume` casts rays with its own exact rasteriser (no ray
library, no BVH): every grid column is intersected with every facet whose
projection covers it, with a consistent tie-break so that a column through a
shared edge or vertex hits a watertight surface exactly once per layer.
:func:`risky_facets` are those with n.d_p < -sin(alpha_max), not counting
facets that lie on the build plate. 2D outlines get the 2D analogues (a row
of rays, areas instead of volumes).
"""

from __future__ import annotations

import numpy as np

from supportless.framework.geometry.frames import plane_basis

__all__ = ["PLATE_TOLERANCE", "column_origins", "facet_normals_and_areas", "risky_facets", "support_volume"]


# --------------------------------------------------------------------------- basics
def unit_vector(direction: np.ndarray) -> np.ndarray:
    direction = np.asarray(direction, dtype=float)
    norm = np.linalg.norm(direction)
    if direction.ndim != 1 or not np.isfinite(norm) or norm < 1e-12:
        from supportless.framework.errors import ConfigError

        raise ConfigError(f"print direction {direction.tolist()} is not a non-zero vector", "give e.g. [0, 0, 1]")
    return direction / norm


def check_surface(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] not in (2, 3):
        raise ValueError(f"vertices must be (n, 2) or (n, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != vertices.shape[1]:
        raise ValueError(
            f"faces must be (f, {vertices.shape[1]}) for {vertices.shape[1]}D vertices, got {faces.shape}"
        )
    return vertices, faces


def facet_normals_and_areas(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit outward normals and areas of surface facets.

    Parameters
    ----------
    vertices : (n, d) array, d = 3 (triangles) or 2 (edges, counter-clockwise boundary)
    faces : (f, d) int array

    Returns
    -------
    normals : (f, d) array (zero rows for degenerate facets)
    areas : (f,) array, triangle areas (3D) or edge lengths (2D)
    """
    vertices, faces = check_surface(vertices, faces)
    if vertices.shape[1] == 3:
        a, b, c = (vertices[faces[:, k]] for k in range(3))
        scaled = 0.5 * np.cross(b - a, c - a)
    else:
        edge = vertices[faces[:, 1]] - vertices[faces[:, 0]]
        # Counter-clockwise boundary: the outward normal is the edge turned right.
        scaled = np.stack([edge[:, 1], -edge[:, 0]], axis=1)
    areas = np.linalg.norm(scaled, axis=1)
    normals = scaled / np.where(areas > 0, areas, 1.0)[:, None]
    return normals, areas


PLATE_TOLERANCE = 1e-6
"""Facets whose corners all lie within this fraction of the surface's bounding-box
diagonal of the plate lie on it (the overhang energy's default tolerance, with a
stricter test: it looks at the facet's centroid, on the rest solid's diagonal)."""


def _on_plate(vertices: np.ndarray, faces: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(f,) bool: facets whose corners all lie on the plate (supported by it)."""
    heights = vertices @ up
    plate = heights.min()
    used = vertices[np.unique(faces)]
    tolerance = PLATE_TOLERANCE * float(np.linalg.norm(np.ptp(used, axis=0)))
    return np.all(heights[faces] - plate <= tolerance, axis=1)


def risky_facets(
    vertices: np.ndarray, faces: np.ndarray, up: np.ndarray, alpha_max: float = 45.0
) -> np.ndarray:
    """Which facets need support: n.d_p < -sin(alpha_max) and not on the plate.

    Parameters
    ----------
    vertices : (n, d) array
    faces : (f, d) int array
    up : (d,) print direction d_p
    alpha_max : degrees, the largest self-supported angle to d_p (METHOD 6)

    Returns
    -------
    risky : (f,) bool array
    """
    vertices, faces = check_surface(vertices, faces)
    up = unit_vector(up)
    normals, areas = facet_normals_and_areas(vertices, faces)
    tau = np.sin(np.radians(alpha_max))
    return (normals @ up < -tau) & (areas > 0) & ~_on_plate(vertices, faces, up)


# --------------------------------------------------------------------------- column casting
def _column_grid(coords: np.ndarray, resolution: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Origin (k,), counts (k,) and cell size of a square grid of columns that
    covers the projected bounding box, ``resolution`` cells along its longer side."""
    low, high = coords.min(axis=0), coords.max(axis=0)
    extent = float((high - low).max())
    if extent <= 0:
        return low, np.ones(len(low), dtype=np.int64), 1.0
    cell = extent / resolution
    counts = np.maximum(np.ceil((high - low) / cell - 1e-9).astype(np.int64), 1)
    # Centre the grid on the box so the columns sample it symmetrically.
    origin = 0.5 * (low + high) - 0.5 * counts * cell
    return origin, counts, cell


def column_origins(
    vertices: np.ndarray, up: np.ndarray, resolution: int = 256
) -> tuple[np.ndarray, np.ndarray, float]:
    """The columns :func:`support_volume` casts, as explicit rays (for
    cross-checks with a ray-casting library and for plots).

    Parameters
    ----------
    vertices : (n, d) array; up : (d,); resolution : as in :func:`support_volume`

    Returns
    -------
    origins : (k, d) ray origins one unit below the plate, in column order
    direction : (d,) the unit ray direction (up)
    cell_measure : area of one column's cell (its width in 2D)
    """
    vertices = np.asarray(vertices, dtype=float)
    up = unit_vector(up)
    basis = plane_basis(up)
    origin, counts, cell = _column_grid(vertices @ basis.T, resolution)
    axes = [origin[a] + (np.arange(counts[a]) + 0.5) * cell for a in range(len(counts))]
    planar = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(counts))
    below = (vertices @ up).min() - 1.0
    return planar @ basis + below * up, up, cell ** len(counts)


def _tie_break(du: np.ndarray, dv: np.ndarray) -> np.ndarray:
    """Sign of cross(d, delta) for the fixed infinitesimal offset delta = (eps, eps^2).

    A column exactly on an edge is treated as moved by delta, the same delta for
    every facet, so it lands in exactly one of the facets sharing that edge or
    vertex (simulation of simplicity).
    """
    return np.where(dv != 0, -np.sign(dv), np.sign(du))


def _column_hits_3d(
    planar: np.ndarray, heights: np.ndarray, faces: np.ndarray, origin, counts, cell, chunk: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (column, facet) crossing of a triangle surface.

    Returns ray ids (k,), hit heights (k,) and facet ids (k,).
    """
    ray_ids, hit_heights, facet_ids = [], [], []
    corners = planar[faces]  # (f, 3, 2)
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    du_area = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    # Vertical facets are missed by vertical rays in the limit; skip them.
    candidates = np.flatnonzero(np.abs(du_area) > 1e-14 * cell * cell)
    # Every column whose centre is in the facet's closed box: one exactly on the
    # box's edge may still be the facet's by the tie-break below.
    low = np.ceil((corners[candidates].min(axis=1) - origin) / cell - 0.5).astype(np.int64)
    high = np.floor((corners[candidates].max(axis=1) - origin) / cell - 0.5).astype(np.int64)
    low = np.maximum(low, 0)
    high = np.minimum(high, counts - 1)
    span = np.maximum(high - low + 1, 0)  # (c, 2)
    sizes = span[:, 0] * span[:, 1]
    keep = sizes > 0
    candidates, low, span, sizes = candidates[keep], low[keep], span[keep], sizes[keep]
    # Edge k runs from corner k to corner k+1; the opposite corner is k+2.
    starts = np.cumsum(sizes) - sizes
    begin = 0
    while begin < len(candidates):
        # Chunks of facets whose column candidates fit in `chunk` entries.
        end = int(np.searchsorted(starts, starts[begin] + chunk, side="left"))
        end = max(end, begin + 1)
        sel = slice(begin, end)
        begin = end
        facet = np.repeat(candidates[sel], sizes[sel])
        local = np.arange(sizes[sel].sum()) - np.repeat(starts[sel] - starts[sel][0], sizes[sel])
        width = np.repeat(span[sel, 1], sizes[sel])
        i = np.repeat(low[sel, 0], sizes[sel]) + local // width
        j = np.repeat(low[sel, 1], sizes[sel]) + local % width
        pu = origin[0] + (i + 0.5) * cell
        pv = origin[1] + (j + 0.5) * cell
        tri = corners[facet]  # (q, 3, 2)
        inside = np.ones(len(facet), dtype=bool)
        for k in range(3):
            a, b, opposite = tri[:, k], tri[:, (k + 1) % 3], tri[:, (k + 2) % 3]
            # Canonical edge direction (lexicographic), so both facets sharing
            # the edge compute bit-identical values.
            swap = (a[:, 0] > b[:, 0]) | ((a[:, 0] == b[:, 0]) & (a[:, 1] > b[:, 1]))
            lo = np.where(swap[:, None], b, a)
            hi = np.where(swap[:, None], a, b)
            du, dv = hi[:, 0] - lo[:, 0], hi[:, 1] - lo[:, 1]
            value = du * (pv - lo[:, 1]) - dv * (pu - lo[:, 0])
            side = np.sign(du * (opposite[:, 1] - lo[:, 1]) - dv * (opposite[:, 0] - lo[:, 0]))
            value = np.where(value != 0, np.sign(value), _tie_break(du, dv))
            inside &= value * side > 0
        facet, i, j, pu, pv = facet[inside], i[inside], j[inside], pu[inside], pv[inside]
        tri = corners[facet]
        e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        ru, rv = pu - tri[:, 0, 0], pv - tri[:, 0, 1]
        beta = (ru * e2[:, 1] - rv * e2[:, 0]) / det
        gamma = (e1[:, 0] * rv - e1[:, 1] * ru) / det
        h = heights[faces[facet]]
        ray_ids.append(i * counts[1] + j)
        # Clipping guards steep, nearly vertical facets against round-off in beta, gamma.
        z = h[:, 0] + beta * (h[:, 1] - h[:, 0]) + gamma * (h[:, 2] - h[:, 0])
        hit_heights.append(np.clip(z, h.min(axis=1), h.max(axis=1)))
        facet_ids.append(facet)
    if not ray_ids:
        empty = np.zeros(0)
        return empty.astype(np.int64), empty, empty.astype(np.int64)
    return np.concatenate(ray_ids), np.concatenate(hit_heights), np.concatenate(facet_ids)


def _column_hits_2d(
    planar: np.ndarray, heights: np.ndarray, faces: np.ndarray, origin, counts, cell
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (ray, edge) crossing of a 2D boundary: rays on a row along the plate."""
    u = planar[:, 0][faces]  # (f, 2)
    lo, hi = u.min(axis=1), u.max(axis=1)
    candidates = np.flatnonzero(hi - lo > 1e-14 * cell)
    # Half-open [lo, hi): a ray through a shared vertex of a monotone chain
    # crosses exactly one of its two edges (the ray is moved by +eps).
    first = np.maximum(np.ceil((lo[candidates] - origin[0]) / cell - 0.5).astype(np.int64), 0)
    last = np.minimum(np.ceil((hi[candidates] - origin[0]) / cell - 0.5).astype(np.int64) - 1, counts[0] - 1)
    sizes = np.maximum(last - first + 1, 0)
    edge = np.repeat(candidates, sizes)
    i = np.repeat(first, sizes) + np.arange(sizes.sum()) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    pu = origin[0] + (i + 0.5) * cell
    a, b = faces[edge, 0], faces[edge, 1]
    ua, ub = planar[a, 0], planar[b, 0]
    t = (pu - ua) / (ub - ua)
    # A ray exactly at an edge's upper end belongs to the next edge: drop it here.
    valid = (pu >= lo[edge]) & (pu < hi[edge])
    h = heights[a] + t * (heights[b] - heights[a])
    return i[valid], h[valid], edge[valid]


def support_volume(
    vertices: np.ndarray,
    faces: np.ndarray,
    up: np.ndarray,
    alpha_max: float = 45.0,
    resolution: int = 256,
    *,
    chunk: int = 2_000_000,
) -> float:
    """Support volume by column ray casting (METHOD section 9).

    A square grid of columns along ``up`` (a row of rays in 2D) covers the
    shape's shadow on the plate, ``resolution`` cells along its longer side.
    Along each column, every hit with a risky facet (n.up < -sin(alpha_max))
    at height z adds ``z - z_below``, where z_below is the next surface hit
    below it, or the plate through the lowest vertex; the sum times the cell
    area (cell width in 2D) is the support volume (an area in 2D).

    Parameters
    ----------
    vertices : (n, 3) array with faces (f, 3) triangles, outward oriented; or
        (n, 2) array with faces (f, 2) counter-clockwise boundary edges
    up : (d,) print direction
    alpha_max : degrees
    resolution : columns along the longer side of the shadow
    chunk : largest number of (column, facet) candidates processed at once

    Returns
    -------
    volume : float, in the mesh's length unit cubed (squared in 2D)
    """
    vertices, faces = check_surface(vertices, faces)
    up = unit_vector(up)
    if len(up) != vertices.shape[1]:
        raise ValueError(f"up has {len(up)} components, vertices are {vertices.shape[1]}D")
    if resolution < 1:
        raise ValueError("resolution must be >= 1")
    if len(faces) == 0:
        return 0.0
    risky = risky_facets(vertices, faces, up, alpha_max)
    if not risky.any():
        return 0.0
    heights = vertices @ up
    plate = float(heights.min())
    planar = vertices @ plane_basis(up).T  # (n, d-1)
    origin, counts, cell = _column_grid(planar, resolution)
    if vertices.shape[1] == 3:
        rays, z, facet = _column_hits_3d(planar, heights, faces, origin, counts, cell, chunk)
        cell_measure = cell * cell
    else:
        rays, z, facet = _column_hits_2d(planar, heights, faces, origin, counts, cell)
        cell_measure = cell
    if len(z) == 0:  # no column hits the surface (a coarse grid on a thin shape)
        return 0.0
    order = np.lexsort((z, rays))
    rays, z, facet = rays[order], z[order], facet[order]
    below = np.empty_like(z)
    below[0] = plate
    below[1:] = np.where(rays[1:] == rays[:-1], z[:-1], plate)
    gaps = np.maximum(z - below, 0.0)
    return float(gaps[risky[facet]].sum() * cell_measure)
