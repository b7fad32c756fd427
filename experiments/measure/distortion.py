"""Distortion of a result against its rest shape: Hausdorff distance after the best rigid alignment, volumes,
inverted elements, and the area-weighted quantiles of the surface's edge strain."""

from __future__ import annotations

import numpy as np

from supportless.framework.geometry.solid import simplex_volumes

from .support import check_surface, facet_normals_and_areas

__all__ = [
    "enclosed_volume", "hausdorff_after_alignment", "inverted_elements", "kabsch", "point_surface_distances", "surface_strain_quantiles",
]

#: The quantiles of the surface strain every run records (result.json metrics.after.strain_p50 ...), and their keys.
STRAIN_QUANTILES = {"strain_p50": 0.5, "strain_p90": 0.9, "strain_p99": 0.99, "strain_max": 1.0}


# --------------------------------------------------------------------------- distortion
def kabsch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Best rigid motion (no scaling, no reflection) taking source onto target.

    Parameters
    ----------
    source, target : (n, d) arrays of corresponding points

    Returns
    -------
    R : (d, d) rotation, t : (d,) translation, so that ``source @ R.T + t ~ target``
    """
    source = np.asarray(source, dtype=float)
    target = np.asarray(target, dtype=float)
    cs, ct = source.mean(axis=0), target.mean(axis=0)
    H = (source - cs).T @ (target - ct)
    U, _, Vt = np.linalg.svd(H)
    D = np.eye(len(cs))
    D[-1, -1] = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ D @ U.T
    return R, ct - R @ cs


def _point_segment_distances(points: np.ndarray, vertices: np.ndarray, edges: np.ndarray, chunk: int = 4_000_000):
    """(k,) distance of each 2D point to the nearest of the segments (brute force, chunked)."""
    a = vertices[edges[:, 0]]
    d = vertices[edges[:, 1]] - a
    dd = np.maximum((d * d).sum(axis=1), 1e-300)
    out = np.empty(len(points))
    step = max(1, chunk // max(len(edges), 1))
    for start in range(0, len(points), step):
        p = points[start : start + step, None, :]
        t = np.clip(((p - a) * d).sum(axis=2) / dd, 0.0, 1.0)
        gap = p - (a + t[..., None] * d)
        out[start : start + step] = np.sqrt((gap * gap).sum(axis=2).min(axis=1))
    return out


def point_surface_distances(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Distance from each point to the nearest point of a surface.

    Parameters
    ----------
    points : (k, d) array
    vertices : (n, d) array, faces : (f, d) int array (triangles in 3D, edges in 2D)

    Returns
    -------
    distances : (k,) array
    """
    points = np.asarray(points, dtype=float)
    vertices, faces = check_surface(vertices, faces)
    if vertices.shape[1] == 2:
        return _point_segment_distances(points, vertices, faces)
    import igl

    result = igl.point_mesh_squared_distance(points, vertices, faces)
    return np.sqrt(np.maximum(np.asarray(result[0], dtype=float), 0.0))


def _surface_samples(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Vertices plus facet centroids (and edge midpoints in 3D): where a
    one-sided point-to-surface distance is sampled."""
    centroids = vertices[faces].mean(axis=1)
    if vertices.shape[1] == 2:
        return np.vstack([vertices[np.unique(faces)], centroids])
    edges = np.unique(np.sort(np.stack([faces, np.roll(faces, -1, axis=1)], axis=2).reshape(-1, 2), axis=1), axis=0)
    midpoints = 0.5 * (vertices[edges[:, 0]] + vertices[edges[:, 1]])
    return np.vstack([vertices[np.unique(faces)], centroids, midpoints])


def hausdorff_after_alignment(
    rest_vertices: np.ndarray, deformed_vertices: np.ndarray, faces: np.ndarray
) -> tuple[float, float]:
    """Hausdorff distance between the rest and deformed surfaces after the best
    rigid alignment (a reorientation is not a distortion; METHOD 9).

    The deformed surface is aligned onto the rest one by Kabsch on the shared
    vertices, then the distance is sampled both ways from vertices, facet
    centroids and edge midpoints to the other *surface* (point-to-triangle,
    not vertex-to-vertex).

    Parameters
    ----------
    rest_vertices, deformed_vertices : (n, d) arrays, same connectivity
    faces : (f, d) int array

    Returns
    -------
    distance : float, in the mesh's unit
    relative : float, distance / rest bounding-box diagonal
    """
    rest, faces = check_surface(rest_vertices, faces)
    deformed = np.asarray(deformed_vertices, dtype=float)
    if deformed.shape != rest.shape:
        raise ValueError(f"deformed vertices {deformed.shape} do not match rest {rest.shape}")
    used = np.unique(faces)
    R, t = kabsch(deformed[used], rest[used])
    aligned = deformed @ R.T + t
    forward = point_surface_distances(_surface_samples(aligned, faces), rest, faces).max()
    backward = point_surface_distances(_surface_samples(rest, faces), aligned, faces).max()
    distance = float(max(forward, backward))
    diagonal = float(np.linalg.norm(np.ptp(rest[used], axis=0)))
    return distance, distance / diagonal if diagonal > 0 else float("nan")


def enclosed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed volume enclosed by a closed outward surface (area in 2D),
    by the divergence theorem.

    Parameters
    ----------
    vertices : (n, d) array; faces : (f, d) outward triangles or CCW edges
    """
    vertices, faces = check_surface(vertices, faces)
    corners = vertices[faces]
    if vertices.shape[1] == 3:
        return float(np.einsum("fi,fi->f", corners[:, 0], np.cross(corners[:, 1], corners[:, 2])).sum() / 6.0)
    return float((corners[:, 0, 0] * corners[:, 1, 1] - corners[:, 1, 0] * corners[:, 0, 1]).sum() / 2.0)


def inverted_elements(deformed_volume_vertices: np.ndarray, elements: np.ndarray) -> int:
    """Number of elements (tetrahedra / triangles, positively oriented at rest)
    whose deformed signed volume is <= 0.

    Parameters
    ----------
    deformed_volume_vertices : (n, d) array
    elements : (e, d+1) int array
    """
    volumes = simplex_volumes(np.asarray(deformed_volume_vertices, dtype=float), np.asarray(elements))
    return int(np.count_nonzero(volumes <= 0.0))


def surface_strain_quantiles(rest: np.ndarray, deformed: np.ndarray, faces: np.ndarray, quantiles) -> np.ndarray:
    """Area-weighted quantiles of the surface's edge strain |l'/l - 1|.

    The same definition as the ``strain`` limit (framework/problems/limits.py), computed
    here by a sort, independently of its compiled selection: each edge of the
    surface weighs a third of the rest area of each triangle it borders (a 2D
    boundary segment weighs its length); the q-quantile is the smallest strain
    s whose edges with strain <= s weigh at least q of the total (to 1e-12 of
    the total: on a grid the cumulative weight can meet q exactly). q = 1 is
    the largest strain.

    Parameters
    ----------
    rest, deformed : (n, d) vertices sharing ``faces``; faces : (f, d) triangles (3D) or edges (2D)
    quantiles : sequence of q in (0, 1]

    Returns
    -------
    (len(quantiles),) array (NaN without edges)
    """
    rest, faces = check_surface(rest, faces)
    deformed = np.asarray(deformed, dtype=float)
    k = faces.shape[1]
    per_facet = k * (k - 1) // 2
    pairs = np.concatenate([faces[:, [i, j]] for i in range(k) for j in range(i + 1, k)])
    _, areas = facet_normals_and_areas(rest, faces)
    edges, which = np.unique(np.sort(pairs, axis=1), axis=0, return_inverse=True)
    weights = np.bincount(which.ravel(), weights=np.tile(areas / per_facet, per_facet), minlength=len(edges))
    length = np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1)
    keep = (length > 1e-12 * length.max(initial=0.0)) & (weights > 0)
    if not keep.any():
        return np.full(len(quantiles), np.nan)
    edges, weights, length = edges[keep], weights[keep], length[keep]
    strain = np.abs(np.linalg.norm(deformed[edges[:, 0]] - deformed[edges[:, 1]], axis=1) / length - 1.0)
    order = np.argsort(strain, kind="stable")
    cumulative = np.cumsum(weights[order])
    total = cumulative[-1]
    at = np.searchsorted(cumulative, (np.asarray(quantiles, dtype=float) - 1e-12) * total, side="left")
    return strain[order][np.minimum(at, len(order) - 1)]
