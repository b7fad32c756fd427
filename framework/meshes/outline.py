"""2D outlines (closed polylines) triangulated into a planar solid.

Uses Shewchuk's Triangle (the ``triangle`` package): a constrained, quality
Delaunay triangulation with interior vertices, which the bounded biharmonic
weights need (a fan of slivers from the outline alone would have none).
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import MeshError

_OBJ_VERTEX = re.compile(r"^[ \t]*v[ \t]+(\S+)[ \t]+(\S+)(?:[ \t]+(\S+))?", re.MULTILINE)
_OBJ_LINE = re.compile(r"^[ \t]*l[ \t]+(.+)$", re.MULTILINE)
_OBJ_FACE = re.compile(r"^[ \t]*f[ \t]", re.MULTILINE)


def is_obj_outline(text: str) -> bool:
    """An OBJ with polyline (``l``) elements and no facets."""
    return _OBJ_LINE.search(text) is not None and _OBJ_FACE.search(text) is None


def read_obj_outline(text: str, label: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) and segments (s, 2) of an OBJ made of ``l`` polylines."""
    points: list[list[float]] = []
    segments = []
    try:
        # One pass in file order: a negative index counts back from the vertices defined so far.
        for match in re.finditer(f"{_OBJ_VERTEX.pattern}|{_OBJ_LINE.pattern}", text, re.MULTILINE):
            x, y, z, line = match.groups()
            if line is None:
                points.append([float(x), float(y), float(z or 0.0)])
                continue
            ids = [int(tok.split("/")[0]) for tok in line.split()]
            ids = [i - 1 if i > 0 else len(points) + i for i in ids]
            segments += list(zip(ids[:-1], ids[1:]))
    except ValueError:
        raise MeshError(f"{label} has an outline line that is not numbers", "write 'v x y 0' and 'l i j k ...' lines") from None
    vertices = np.array(points, dtype=float).reshape(-1, 3)
    segments = np.array(segments, dtype=np.int64).reshape(-1, 2)
    if len(vertices) < 3 or len(segments) < 3:
        raise MeshError(f"{label} outline has fewer than 3 segments", "give a closed polyline around the shape")
    if segments.min() < 0 or segments.max() >= len(vertices):
        raise MeshError(f"{label} outline refers to a vertex that does not exist", "check the 'l' line indices")
    return vertices, segments


def triangulate_outline(points: np.ndarray, segments: np.ndarray, *, max_area_fraction: float = 2e-3) -> tuple[np.ndarray, np.ndarray]:
    """Quality triangulation of the region bounded by closed polylines.

    Parameters
    ----------
    points : (n, 2) array
    segments : (s, 2) int array, the outline edges (every vertex used twice: closed)
    max_area_fraction : float
        Largest triangle area as a fraction of the outline's bounding-box area.

    Returns
    -------
    vertices : (q, 2), triangles : (t, 3) counter-clockwise
    """
    import triangle

    points = np.asarray(points, dtype=float)[:, :2]
    degree = np.bincount(segments.ravel(), minlength=len(points))
    if (degree[np.unique(segments)] != 2).any():
        raise MeshError("the 2D outline is not closed (a vertex is not used by exactly two segments)", "close every polyline loop")
    extent = points.max(0) - points.min(0)
    if extent.min() <= 0:
        raise MeshError("the 2D outline has no area", "give a closed polyline that encloses a region")
    max_area = max_area_fraction * float(extent[0] * extent[1])
    result = triangle.triangulate({"vertices": points, "segments": segments}, f"pq30a{max_area:.12g}")
    V, F = np.asarray(result["vertices"], dtype=float), np.asarray(result["triangles"], dtype=np.int64)
    # Triangle fills every loop; the shape is what the loops enclose an odd
    # number of times (even-odd rule), so an inner loop is a hole.
    if len(F):
        inside = _enclosed_odd_times(V[F].mean(axis=1), points[segments])
        F = F[inside]
        used = np.unique(F)
        remap = np.full(len(V), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        V, F = V[used], remap[F]
    if len(F) == 0:
        raise MeshError("the 2D outline encloses no area", "give a closed polyline that encloses a region")
    corners = V[F]
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    signed = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    F[signed < 0] = F[signed < 0][:, ::-1]
    return V, F


def _enclosed_odd_times(points: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Whether each point (p, 2) is inside an odd number of the loops made of ``edges`` (s, 2, 2).

    Counts the edges a ray from the point towards +x crosses (half-open in y,
    so a ray through a vertex counts it once).
    """
    inside = np.zeros(len(points), dtype=bool)
    a, b = edges[:, 0], edges[:, 1]
    block = max(1, 2_000_000 // max(len(edges), 1))
    for start in range(0, len(points), block):
        x, y = points[start:start + block, :1], points[start:start + block, 1:]
        straddles = (a[:, 1] > y) != (b[:, 1] > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            crossing_x = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
        inside[start:start + block] = (straddles & (x < crossing_x)).sum(axis=1) % 2 == 1
    return inside
