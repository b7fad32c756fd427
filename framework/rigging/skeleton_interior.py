"""What the automatic skeleton (framework/rigging/skeleton.py) is checked against: a solid's interior.

The skeleton's simplification asks the same few questions of the shape
whatever it is made from: which points are inside, the nearest inside point,
which bones keep samples of their own, and which connected parts there are.
Two interiors answer them:

* :class:`SolidInterior`: a volume mesh (point location in its elements, its
  vertices, its connected parts). The built-in shapes' grid volume meshes are
  the same on every run, so their skeleton is too.
* :class:`SurfaceInterior`: an input surface, open or closed, through its
  generalized winding number (Jacobson et al., "Robust inside-outside
  segmentation using generalized winding numbers", SIGGRAPH 2013; evaluated
  by ``igl.fast_winding_number``, Barill et al., "Fast winding numbers for
  soups and clouds", SIGGRAPH 2018), a deterministic function of the surface
  alone. fTetWild's volume mesh differs from call to call; this interior does not.

A :class:`SurfaceInterior` is the surface (decimated as the volume mesh's input
is, to :data:`MAX_FACETS`) with a regular grid of spacing :data:`GRID_FRACTION`
times the volume mesh's target edge around it:

* inside: winding number above 0.5 (what fTetWild keeps of an open surface);
* the grid nodes inside, cut into connected parts (26-neighbours); parts
  smaller than one target edge across (and than a quarter of the largest)
  are dropped, as framework/rigging/small_parts.py drops the volume mesh's;
* nearest inside: the nearest kept node;
* a bone's "vertices of its own": the kept nodes of a coarser lattice (every
  :data:`OWN_STRIDE`-th node, half a target edge apart), split between bones by
  the rule framework/rigging/weights.py applies to volume-mesh vertices; a bone needs
  :data:`MIN_OWN_NODES` of them (a margin for fTetWild's irregular elements);
* how deep a point is: its distance to the closed surface below, which also
  caps a scan's holes (leaf joints are kept :data:`LEAF_DEPTH` inside);
* the closed surface the curve skeleton is made of: marching cubes of the
  winding number at 0.5 on the grid (``igl.marching_cubes``), decimated to
  :data:`SKELETON_FACETS` facets.

docs/bench/skeleton.md measures these choices (issue 27).
"""

from __future__ import annotations

import numpy as np

from ..errors import HandleError
from .handles import Handles
from ..geometry.solid import Solid

#: The grid's spacing as a fraction of the volume mesh's target edge (docs/bench/skeleton.md).
GRID_FRACTION = 0.25
#: Grid nodes beyond the surface's bounding box on each side (marching cubes needs outside nodes all round).
GRID_PADDING = 2
#: The most grid nodes (a tiny volume.edge_length coarsens the grid instead: about 3 s of winding numbers).
MAX_GRID_NODES = 2_000_000
#: Surfaces with more facets are decimated to this many first (VolumeOptions.max_input_facets' default).
MAX_FACETS = 3000
#: The marching-cubes surface is decimated to this many facets before the curve skeleton
#: (pygel3d's exhaustive local-separator search grows faster than linearly: docs/bench/skeleton.md).
SKELETON_FACETS = 1500
#: Which bone keeps which nodes is decided on every OWN_STRIDE-th node of the grid
#: along each axis (a lattice about as fine as the volume mesh) ...
OWN_STRIDE = 2
#: ... and a bone keeps at least this many of them (a margin: the volume mesh is irregular).
MIN_OWN_NODES = 3
#: Leaf joints are kept this far (times the target edge) inside the grid's closed surface,
#: where the volume mesh is inside too (it cuts across a scan's holes by whole elements).
LEAF_DEPTH = 0.5
#: A part is small only next to a much larger one (framework/rigging/small_parts.py's SMALL_FRACTION_OF_LARGEST).
SMALL_FRACTION_OF_LARGEST = 0.25


class SolidInterior:
    """A volume mesh's interior: point location in its elements."""

    def __init__(self, solid: Solid):
        from .weights import mean_edge_length, connected_parts

        self.solid = solid
        self.diagonal = solid.diagonal
        self.spacing = mean_edge_length(solid)
        #: The resolution bones are measured in (framework/rigging/skeleton.py's MIN_BONE_EDGES).
        self.unit = self.spacing
        self.labels, self.part_count = connected_parts(solid)
        self._centroids = None
        #: How deep leaf joints are kept (0: as they are, inside the elements).
        self.leaf_depth = 0.0

    @property
    def centroids(self) -> np.ndarray:
        if self._centroids is None:
            self._centroids = self.solid.vertices[self.solid.elements].mean(axis=1)
        return self._centroids

    def closed_surface(self) -> tuple[np.ndarray, np.ndarray]:
        """The volume mesh's boundary triangles over their own vertices."""
        faces = np.asarray(self.solid.boundary, dtype=np.int64)
        used, compact = np.unique(faces, return_inverse=True)
        return np.asarray(self.solid.vertices[used], dtype=float), compact.reshape(faces.shape)

    def contains(self, points: np.ndarray) -> np.ndarray:
        from .volume import containing_element

        return containing_element(self.solid, np.ascontiguousarray(points, dtype=float)) >= 0

    def nearest_inside(self, points: np.ndarray) -> np.ndarray:
        """The element centroid nearest each point."""
        from scipy.spatial import cKDTree

        return self.centroids[cKDTree(self.centroids).query(points)[1]]

    def orphans(self, handles: Handles) -> list[int]:
        from .weights import handles_without_vertices

        return handles_without_vertices(self.solid, handles)

    def part_of(self, points: np.ndarray) -> np.ndarray:
        """The part of the element containing each point, -1 outside."""
        from .volume import containing_element

        element = containing_element(self.solid, np.ascontiguousarray(points, dtype=float))
        part = self.labels[self.solid.elements[np.maximum(element, 0), 0]]
        return np.where(element >= 0, part, -1)

    def part_centre(self, part: int) -> np.ndarray:
        """The element centroid of the part nearest the mean of its vertices."""
        element_part = self.labels[self.solid.elements[:, 0]]
        mine = np.flatnonzero(element_part == part)
        centre = self.solid.vertices[self.labels == part].mean(axis=0)
        return self.centroids[mine[np.argmin(np.linalg.norm(self.centroids[mine] - centre, axis=1))]]


class SurfaceInterior:
    """The interior of a (possibly open) triangle surface by its winding number; see the module docstring.

    Parameters
    ----------
    vertices : (n, 3) array, faces : (f, 3) int array
        The input surface, outward oriented.
    spacing : float
        The volume mesh's target edge length (absolute: ``VolumeOptions.edge_length``
        times the surface's bounding-box diagonal).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, spacing: float):
        from scipy import ndimage

        V = np.asarray(vertices, dtype=float)
        F = np.asarray(faces, dtype=np.int64)
        if V.ndim != 2 or V.shape[1] != 3 or len(F) == 0:
            raise HandleError("handles=skeleton needs a 3D surface with facets", "use handles=auto for 2D shapes")
        if not np.isfinite(spacing) or spacing <= 0:
            raise HandleError(f"the skeleton's spacing {spacing!r} is not a positive length", "pass VolumeOptions.edge_length times the diagonal")
        used = V[np.unique(F)]
        self.diagonal = float(np.linalg.norm(used.max(axis=0) - used.min(axis=0)))
        self.spacing = float(spacing)
        if len(F) > MAX_FACETS:
            from .volume import decimate

            V, F = decimate(V, F, MAX_FACETS)
        self.surface = (np.ascontiguousarray(V), np.ascontiguousarray(F, dtype=np.int64))
        low, high = used.min(axis=0), used.max(axis=0)
        box = high - low + 2 * GRID_PADDING * GRID_FRACTION * self.spacing
        h = max(GRID_FRACTION * self.spacing, float(np.prod(box) / MAX_GRID_NODES) ** (1.0 / 3.0))
        self.step = h
        # Centred on the box, so that the nodes do not fall on its faces (a winding number of 0.5 there).
        shape = np.ceil((high - low) / h).astype(np.int64) + 2 * GRID_PADDING
        start = 0.5 * (low + high) - 0.5 * h * (shape - 1)
        axes = [start[c] + h * np.arange(shape[c]) for c in range(3)]
        z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
        self.grid_shape = tuple(int(n) for n in shape)  # (nx, ny, nz); node x + nx * (y + ny * z)
        self.grid = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
        self.winding = self.winding_number(self.grid)
        inside = (self.winding > 0.5).reshape(shape[2], shape[1], shape[0])
        labels, count = ndimage.label(inside, structure=np.ones((3, 3, 3)))  # 26-neighbours; numbered in node order
        labels = labels.ravel() - 1
        nodes = np.flatnonzero(labels >= 0)
        lowest, highest = np.full((count, 3), np.inf), np.full((count, 3), -np.inf)
        np.minimum.at(lowest, labels[nodes], self.grid[nodes])
        np.maximum.at(highest, labels[nodes], self.grid[nodes])
        extents = np.linalg.norm(highest - lowest, axis=1)  # each part's box diagonal
        keep = extents >= min(self.spacing, SMALL_FRACTION_OF_LARGEST * extents.max()) if count else np.zeros(0, dtype=bool)
        if not keep.any():
            raise HandleError(
                "the surface encloses no volume at the volume mesh's resolution (no grid node inside it)",
                "use handles=auto, or a finer volume mesh (smaller volume.edge_length)",
            )
        new = np.full(count, -1, dtype=np.int64)
        new[keep] = np.arange(int(keep.sum()))
        nodes = nodes[keep[labels[nodes]]]
        #: Grid node ids inside kept parts, their positions and parts (0 .. part_count - 1).
        self.node_ids = nodes
        self.nodes = self.grid[nodes]
        self.labels = new[labels[nodes]]
        self.part_count = int(keep.sum())
        from scipy.spatial import cKDTree

        self._tree = cKDTree(self.nodes)
        ix, iy, iz = nodes % shape[0], (nodes // shape[0]) % shape[1], nodes // (shape[0] * shape[1])
        coarse = (ix % OWN_STRIDE == 0) & (iy % OWN_STRIDE == 0) & (iz % OWN_STRIDE == 0)
        self.own_nodes = self.nodes[coarse] if coarse.any() else self.nodes
        self._own_tree = cKDTree(self.own_nodes)
        self.unit = OWN_STRIDE * h  # the ownership lattice's spacing
        self.leaf_depth = LEAF_DEPTH * self.spacing
        self._level_set = None

    def winding_number(self, points: np.ndarray) -> np.ndarray:
        import igl

        V, F = self.surface
        return np.asarray(igl.fast_winding_number(V, F, np.ascontiguousarray(points, dtype=float).reshape(-1, 3)))

    def closed_surface(self) -> tuple[np.ndarray, np.ndarray]:
        """Marching cubes of the winding number at 0.5 (the kept parts), decimated to :data:`SKELETON_FACETS`."""
        V, F = self.level_set()
        if len(F) > SKELETON_FACETS:
            from .volume import decimate

            V, F = decimate(V, F, SKELETON_FACETS)
        return V, F

    def level_set(self) -> tuple[np.ndarray, np.ndarray]:
        """Marching cubes of the winding number at 0.5, over the kept parts' nodes only."""
        import igl

        if self._level_set is not None:
            return self._level_set
        field = np.zeros(len(self.grid))
        field[self.node_ids] = self.winding[self.node_ids]  # dropped parts read as outside
        nx, ny, nz = self.grid_shape
        # Negated: libigl orients the surface's normals towards the field's lower values.
        V, F, _ = igl.marching_cubes(-field, self.grid, nx, ny, nz, -0.5)
        self._level_set = (np.asarray(V, dtype=float), np.asarray(F, dtype=np.int64))
        return self._level_set

    def depth(self, points: np.ndarray) -> np.ndarray:
        """(q,) distance from each point inside to the level set (:meth:`level_set`), 0 outside."""
        import igl

        points = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
        V, F = self.level_set()
        distance = np.sqrt(np.asarray(igl.point_mesh_squared_distance(points, V, F)[0]))
        return np.where(self.contains(points), distance, 0.0)

    def contains(self, points: np.ndarray) -> np.ndarray:
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        if len(points) == 0:
            return np.zeros(0, dtype=bool)
        return self.winding_number(points) > 0.5

    def nearest_inside(self, points: np.ndarray) -> np.ndarray:
        """The kept grid node nearest each point."""
        return self.nodes[self._tree.query(np.asarray(points, dtype=float).reshape(-1, 3))[1]]

    def orphans(self, handles: Handles) -> list[int]:
        """The handles that the split of the lattice's nodes (framework/rigging/weights.py's rule for
        volume vertices) leaves with fewer than :data:`MIN_OWN_NODES` of their own."""
        from .weights import split_shared_vertices

        h = self.unit
        claimed = []
        for start, end in zip(handles.starts, handles.ends):
            samples = max(2, int(np.ceil(np.linalg.norm(end - start) / (0.5 * h))) + 1)
            points = start + np.linspace(0.0, 1.0, samples)[:, None] * (end - start)
            claimed.append(np.unique(self._own_tree.query(points)[1]))
        owned, _ = split_shared_vertices(self.own_nodes, handles, claimed, h)
        holders = np.bincount(np.concatenate(owned), minlength=len(self.own_nodes))
        return [j for j, ids in enumerate(owned) if (holders[ids] == 1).sum() < MIN_OWN_NODES]

    def part_of(self, points: np.ndarray) -> np.ndarray:
        """The part of the kept node nearest each point inside, -1 outside."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        part = self.labels[self._tree.query(points)[1]]
        return np.where(self.contains(points), part, -1)

    def part_centre(self, part: int) -> np.ndarray:
        """The part's node nearest the mean of its nodes."""
        mine = self.nodes[self.labels == part]
        return mine[np.argmin(np.linalg.norm(mine - mine.mean(axis=0), axis=1))]
