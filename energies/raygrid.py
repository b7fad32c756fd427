"""A grid of parallel rays along the print direction, cast at a closed surface.

The rays start under the shape, on a regular grid of the plane normal to the
print direction d_p, and go up along d_p. Instead of intersecting every ray
with a triangle tree, each facet is *rasterised*: its projection onto the grid
plane covers some grid points, and each covered point gets one hit at the
interpolated height. That is exact (up to round-off) for planar facets and far
cheaper than tracing, because a facet touches only the few rays under it.

Two sweeps over the sorted hits of each ray share the rasteriser:

* :meth:`RayGrid.overlap`: the length along each ray where the surface
  encloses the point at least twice (depth = entries - exits >= 2), times the
  cell area. That is the self-intersection volume of METHOD section 7 (an area
  in 2D).
* :meth:`RayGrid.support`: for each risky down-facing hit at height z, the
  distance z - z_below to the hit below it (or to the plate), times the cell
  area: the support volume by column casting of METHOD section 9.

:meth:`RayGrid.hits` returns the sorted hits of one shape for any other sweep.

Grid. Every shape of a batch gets its own grid of ``nu x nv`` rays (a row of
``nu`` rays in 2D) through the cell centres of its own projected bounding
box, so one shape's value never depends on the rest of the batch and the cell
area du * dv is exact for the grid used.

Twist. A lattice aligned with the shape's edges is the worst case of point
sampling: the count along an axis-aligned edge is off by up to a whole row of
cells, and axis-aligned faces are common in printed parts. The 3D grid is
therefore turned about d_p by an angle with an irrational tangent
(:data:`GRID_TWIST`), which spreads that error along the edges: for two
overlapping random boxes at 64 x 64 rays the worst error of the overlap volume
drops from 5.8 % (aligned grid) to 0.9 % (40 random pairs; median 1.6 % ->
0.3 %).

Rasterisation rule. A grid point exactly on an edge shared by two facets must
hit exactly one of them, or the depth count breaks (that happens all the time
with axis-aligned boxes and a regular grid). The rasteriser uses the top-left
fill rule of GPU rasterisers, with the coefficients of every edge function
computed in a canonical vertex order (lower vertex index first) and then
negated where needed, so both facets of a shared edge see bit-identical values
of opposite sign; grid coordinates are snapped to multiples of 2^-16, which
makes every edge function exact, so a ray through a shared vertex also hits
exactly one facet and a sliver's projected area is exactly 0 or large enough
for sane heights. Every point of a facet's bounding box gets the exact test
(facets are small: 6.7 box points and 2 hits each on the bunny proxy, where
pruning rows cost more than it saved). In 2D a facet (an edge) covers the
half-open interval [min u, max u).

The kernels are compiled with numba (``cache=True``, so the compilation is
paid once per machine). The batch kernels run ``prange`` over the shapes of the
batch: that is a compiled, multi-threaded loop, not a Python loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .overlap_cast import edge_table, overlap_batch_rows
from .ray_kernels import cast_one, overlap_batch, support_batch

__all__ = ["GRID_TWIST", "RayGrid", "RayHits", "print_frame"]


#: Default twist of the 3D grid about d_p: atan(1 / golden ratio), about 31.7 degrees.
GRID_TWIST = float(np.arctan(2.0 / (1.0 + np.sqrt(5.0))))


def print_frame(direction: np.ndarray, twist: float = 0.0) -> np.ndarray:
    """Right-handed orthonormal frame whose last row is the print direction.

    Parameters
    ----------
    direction : (d,) array, d = 2 or 3, non-zero
    twist : float
        3D only: rotation of (e_u, e_v) about d_p, radians.

    Returns
    -------
    frame : (d, d) array with rows (e_u, e_v, d_p) in 3D or (e_u, d_p) in 2D,
        ``det(frame) = +1``; for d_p = +z and no twist it is the identity
        (e_u = x, e_v = y).
    """
    up = np.asarray(direction, dtype=float)
    up = up / np.linalg.norm(up)
    if up.size == 2:
        return np.array([[up[1], -up[0]], up])
    # The world axis least aligned with d_p, made orthogonal to it.
    axis = np.eye(3)[int(np.argmin(np.abs(up)))]
    e_u = axis - (axis @ up) * up
    e_u /= np.linalg.norm(e_u)
    e_v = np.cross(up, e_u)
    c, s = np.cos(twist), np.sin(twist)
    return np.array([c * e_u + s * e_v, -s * e_u + c * e_v, up])


@dataclass(frozen=True)
class RayHits:
    """Sorted hits of every ray of one shape's grid.

    Attributes
    ----------
    offsets : (r + 1,) int array; the hits of ray i are ``offsets[i]:offsets[i+1]``
        (rays in row-major order, ``i = iv * nu + iu``)
    heights : (h,) float array, hit heights along d_p (the frame coordinate),
        ascending within each ray
    facets : (h,) int array, the facet hit
    entering : (h,) bool array, True where the facet faces down (n . d_p < 0)
    origins : (r, d - 1) float array, the rays' coordinates in the (e_u, e_v) plane
    cell_area : float, du * dv (du in 2D)
    """

    offsets: np.ndarray
    heights: np.ndarray
    facets: np.ndarray
    entering: np.ndarray
    origins: np.ndarray
    cell_area: float


# ---------------------------------------------------------------------------
# Python interface.


class RayGrid:
    """Parallel rays along d_p through the cell centres of a regular grid.

    Parameters
    ----------
    direction : (d,) print direction (d = 2 or 3)
    resolution : int or (int, int)
        Rays per side of each shape's projected bounding box: ``nu x nv`` in
        3D (an int means nu = nv), a row of ``nu`` rays in 2D.
    twist : float
        3D only: rotation of the grid about d_p, radians (see the module
        docstring); 0 aligns e_u with the world axis least aligned with d_p.
    """

    def __init__(self, direction, resolution, twist: float = GRID_TWIST):
        self.frame = print_frame(direction, twist)
        self.dim = self.frame.shape[0]
        asked = resolution
        if np.isscalar(resolution):
            resolution = (resolution,) * (self.dim - 1)
        given = np.asarray(resolution).ravel()
        counts = given.astype(np.int64) if given.dtype.kind in "iuf" else np.zeros(0, np.int64)
        if counts.size != self.dim - 1 or np.any(counts < 1) or np.any(counts != given) or given.dtype.kind == "b":
            from supportless.framework.errors import ConfigError

            raise ConfigError(
                f"ray grid resolution {asked!r} does not fit a {self.dim}D shape",
                f"give {self.dim - 1} positive whole ray count(s), e.g. {[64] * (self.dim - 1)}",
            )
        self.counts = counts

    @property
    def ray_count(self) -> int:
        return int(np.prod(self.counts))

    def _coordinates(self, vertices: np.ndarray, heights: np.ndarray | None):
        vertices = np.asarray(vertices, dtype=float)
        plane = np.ascontiguousarray(vertices @ self.frame[:-1].T)
        if heights is None:
            heights = vertices @ self.frame[-1]
            heights = heights - heights.min(axis=-1, keepdims=True)
        return plane, np.ascontiguousarray(heights, dtype=float)

    def overlap(self, vertices: np.ndarray, faces: np.ndarray, heights: np.ndarray | None = None, edges=None) -> np.ndarray:
        """Volume (area in 2D) enclosed at least twice by each surface.

        Parameters
        ----------
        vertices : (P, s, d) surface vertices of a batch of shapes, or a
            (P, n > s, d) array whose first s rows per shape are (the batch's
            ``surface_rows``; s is then the number of columns of ``heights``)
        faces : (f, d) outward facets (triangles in 3D, edges in 2D)
        heights : optional (P, s) heights along d_p (e.g. the batch's
            vertex_heights); any per-shape offset gives the same result
        edges : optional 3D :func:`energies.overlap_cast.edge_table` of ``faces``
            (built here when not given; a caller casting many batches builds it once)

        Returns
        -------
        (P,) array
        """
        V = np.ascontiguousarray(vertices, dtype=np.float64)
        faces = np.ascontiguousarray(faces, dtype=np.int64)
        if heights is None:
            return self.overlap_reference(V, faces)
        heights = np.ascontiguousarray(heights, dtype=np.float64)
        count = heights.shape[1]
        if V.ndim != 3 or heights.shape[0] != V.shape[0] or V.shape[1] < count:
            raise ValueError(f"vertices {V.shape} do not hold the {heights.shape} heights' surface rows")
        if edges is None and faces.shape[1] == 3:
            edges = edge_table(faces)
        return overlap_batch_rows(V, count, np.ascontiguousarray(self.frame[:-1]), heights, faces, self.counts, edges)

    def overlap_reference(self, vertices: np.ndarray, faces: np.ndarray, heights: np.ndarray | None = None) -> np.ndarray:
        """:meth:`overlap` with the grid-plane coordinates from NumPy (the formulation
        the compiled one replaced, for the tests)."""
        if heights is not None:
            vertices = np.asarray(vertices)[:, : np.shape(heights)[1]]
        plane, heights = self._coordinates(vertices, heights)
        faces = np.ascontiguousarray(faces, dtype=np.int64)
        return overlap_batch(plane, heights, faces, self.counts)

    def support(
        self,
        vertices: np.ndarray,
        faces: np.ndarray,
        risky: np.ndarray,
        heights: np.ndarray | None = None,
    ) -> np.ndarray:
        """Support volume (area in 2D) by column casting.

        Parameters
        ----------
        vertices : (P, s, d) surface vertices
        faces : (f, d) outward facets
        risky : (P, f) bool, the facets that need support (n . d_p < -tau and
            not on the plate)
        heights : optional (P, s) heights above the plate; by default measured
            from each shape's lowest vertex

        Returns
        -------
        (P,) array: for each risky hit at height z, z - z_below (the hit below,
        or the plate), times the cell area
        """
        plane, heights = self._coordinates(vertices, heights)
        faces = np.ascontiguousarray(faces, dtype=np.int64)
        risky = np.ascontiguousarray(risky, dtype=np.bool_)
        return support_batch(plane, heights, faces, self.counts, risky)

    def hits(self, vertices: np.ndarray, faces: np.ndarray, heights: np.ndarray | None = None) -> RayHits:
        """Sorted hits of every ray for one shape.

        Parameters
        ----------
        vertices : (s, d) surface vertices
        faces : (f, d) outward facets
        heights : optional (s,) heights along d_p

        Returns
        -------
        RayHits
        """
        plane, heights = self._coordinates(vertices, heights)
        faces = np.ascontiguousarray(faces, dtype=np.int64)
        offsets, hs, fs, entering, lo, step, cell_area = cast_one(plane, heights, faces, self.counts, 0)
        axes = [lo[a] + (np.arange(self.counts[a]) + 0.5) * step[a] for a in range(self.dim - 1)]
        origins = np.stack([c.ravel() for c in np.meshgrid(*axes, indexing="xy")], axis=-1)
        return RayHits(offsets, hs, fs, entering[fs], origins, float(cell_area))
