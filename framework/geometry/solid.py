"""The volume mesh every energy works on.

A :class:`Solid` is a tetrahedral mesh (3D) or a triangle mesh (2D) with its
boundary facets oriented outward (triangles in 3D, edges in 2D).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True, eq=False)
class Solid:
    """Volume mesh.

    Attributes
    ----------
    vertices : (n, d) float array
    elements : (e, d+1) int array, tetrahedra (3D) or triangles (2D), positively oriented
    boundary : (f, d) int array, boundary facets with outward normals
    """

    vertices: np.ndarray
    elements: np.ndarray
    boundary: np.ndarray

    @property
    def dim(self) -> int:
        return int(self.vertices.shape[1])

    @cached_property
    def diagonal(self) -> float:
        return float(np.linalg.norm(self.vertices.max(0) - self.vertices.min(0)))

    @cached_property
    def element_volumes(self) -> np.ndarray:
        """Signed volumes (areas in 2D) of the elements, (e,)."""
        return simplex_volumes(self.vertices, self.elements)

    @property
    def volume(self) -> float:
        return float(self.element_volumes.sum())


def simplex_volumes(vertices: np.ndarray, elements: np.ndarray) -> np.ndarray:
    """Signed volume of each simplex (area for triangles in 2D)."""
    corners = vertices[elements]  # (e, d+1, d)
    edges = corners[:, 1:] - corners[:, :1]
    dim = vertices.shape[1]
    factor = 6.0 if dim == 3 else 2.0
    return np.linalg.det(edges) / factor


def facet_signed_volumes(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(f,) signed volume of the tetrahedron each triangle spans with the vertices'
    centroid; summed over a closed piece, its enclosed volume (positive when
    wound outward), by the divergence theorem."""
    corners = np.asarray(vertices, dtype=float)[np.asarray(faces, dtype=np.int64)] - np.mean(vertices, axis=0)
    return np.einsum("ij,ij->i", corners[:, 0], np.cross(corners[:, 1], corners[:, 2])) / 6.0


def boundary_facets(elements: np.ndarray) -> np.ndarray:
    """Outward-oriented boundary facets of a positively oriented simplex mesh.

    Triangles in 3D (from tetrahedra), edges in 2D (from triangles), found by
    counting each sorted facet: a facet used by one element is on the boundary.
    """
    elements = np.asarray(elements, dtype=np.int64)
    k = elements.shape[1]
    if k == 4:
        # Faces opposite vertex 0..3, ordered so the normal points away from it.
        local = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
    elif k == 3:
        local = np.array([[1, 2], [2, 0], [0, 1]])
    else:
        raise ValueError(f"elements must have 3 or 4 corners, got {k}")
    facets = elements[:, local].reshape(-1, k - 1)
    key = np.sort(facets, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return facets[counts[inverse.ravel()] == 1]


def simplex_components(count: int, simplices: np.ndarray) -> tuple[np.ndarray, int]:
    """Connected components of ``count`` vertices joined by simplices (any size).

    Returns
    -------
    labels : (count,) int array, the component of each vertex (unused vertices get their own)
    components : int
    """
    import scipy.sparse
    import scipy.sparse.csgraph

    S = np.asarray(simplices, dtype=np.int64)
    rows = np.repeat(S[:, :1], S.shape[1] - 1, axis=1).ravel()
    graph = scipy.sparse.coo_matrix((np.ones(rows.size), (rows, S[:, 1:].ravel())), shape=(count, count))
    components, labels = scipy.sparse.csgraph.connected_components(graph, directed=False)
    return labels.astype(np.int64), int(components)
