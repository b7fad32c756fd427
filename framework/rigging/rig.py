"""A rig ties a solid, its handles and their weights into a skinning subspace."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from . import skinning
from .handles import Handles
from ..geometry.solid import Solid


@dataclass(frozen=True, eq=False)
class Rig:
    """Solid + handles + weights W (n, m), and the LBS matrices built from them.

    Attributes
    ----------
    solid : Solid
    handles : Handles
    weights : (n, m) array, rows sum to 1
    """

    solid: Solid
    handles: Handles
    weights: np.ndarray

    def __post_init__(self):
        n, m = self.weights.shape
        if n != len(self.solid.vertices) or m != len(self.handles):
            raise ValueError(
                f"weights are {self.weights.shape}, expected ({len(self.solid.vertices)}, {len(self.handles)})"
            )

    @property
    def dim(self) -> int:
        return self.solid.dim

    @property
    def num_parameters(self) -> int:
        return len(self.handles) * skinning.dofs_per_handle(self.dim)

    @cached_property
    def lbs(self) -> np.ndarray:
        """M, (n, (d+1) m)."""
        return skinning.lbs_matrix(self.solid.vertices, self.weights)

    @cached_property
    def _surface_index(self) -> tuple[np.ndarray, np.ndarray]:
        ids, local = np.unique(self.solid.boundary, return_inverse=True)
        return ids, local.reshape(self.solid.boundary.shape)

    @property
    def surface_vertex_ids(self) -> np.ndarray:
        """(s,) volume-mesh indices of the boundary vertices."""
        return self._surface_index[0]

    @property
    def surface_faces(self) -> np.ndarray:
        """(f, d) boundary facets indexing into :attr:`surface_vertex_ids`."""
        return self._surface_index[1]

    @cached_property
    def surface_lbs(self) -> np.ndarray:
        """Rows of M for the boundary vertices, (s, (d+1) m)."""
        return self.lbs[self.surface_vertex_ids]

    @cached_property
    def rest_surface(self) -> np.ndarray:
        """(s, d) rest positions of the boundary vertices."""
        return self.solid.vertices[self.surface_vertex_ids]

    @cached_property
    def surface_first(self) -> tuple[np.ndarray, np.ndarray]:
        """(order (n,), position (n,)): the volume-mesh vertices with the boundary
        vertices first (``order[:s] = surface_vertex_ids``), and where each vertex
        went (``order[position[i]] = i``). One skinning of M[order] gives the
        surface and the volume alike, so no vertex is skinned twice."""
        n = len(self.solid.vertices)
        surface = self.surface_vertex_ids
        interior = np.setdiff1d(np.arange(n), surface, assume_unique=True)
        order = np.concatenate([surface, interior])
        position = np.empty(n, dtype=np.int64)
        position[order] = np.arange(n)
        return order, position

    @cached_property
    def surface_first_lbs(self) -> np.ndarray:
        """M[order], (n, (d+1) m): the LBS matrix with the boundary rows first (:attr:`surface_first`)."""
        return np.ascontiguousarray(self.lbs[self.surface_first[0]])
