"""The validated mesh (:class:`InputMesh`) and the repairs that make one from raw arrays.

Repairs that cannot change the shape are done and reported, one notice each,
in :attr:`InputMesh.repairs`: merging duplicate vertices, dropping zero-area and
duplicate facets and unused vertices, making the winding consistent and
turning inward-facing normals outward. Inputs that cannot be used raise
:class:`~framework.errors.MeshError` with one line naming the problem and the
fix; no trimesh or numpy traceback reaches the user.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph

from ..errors import MeshError
from ..geometry.solid import boundary_facets, facet_signed_volumes, simplex_volumes

__all__ = ["InputMesh", "surface_mesh", "volume_mesh", "orient_outward", "boundary_edge_count", "PLANAR_TOLERANCE"]

# All z within this fraction of the bounding-box diagonal: the mesh is planar (2D).
PLANAR_TOLERANCE = 1e-9
# Singular-value ratio below which a point set spans fewer than d dimensions.
FLAT_TOLERANCE = 1e-9
# Diagonals (and centre offsets) outside this range are repaired on a copy
# scaled to a unit diagonal (trimesh's tolerances are absolute).
SAFE_SIZE = (1e-3, 1e7)


@dataclass(frozen=True, eq=False)
class InputMesh:
    """A validated mesh as read from the user's input.

    Attributes
    ----------
    vertices : (n, 3) or (n, 2) float64 array
        Vertex positions; 2D meshes have ``(x, y)`` only.
    faces : (f, 3) int64 array
        3D: the surface triangles, outward oriented (for a volume input, the
        boundary of ``tets``). 2D: the planar triangles, counter-clockwise.
    tets : (t, 4) int64 array or None
        Positively oriented tetrahedra of a MEDIT volume input, else None.
    dim : int
        2 or 3.
    name : str
        File name or ``builtin:NAME`` spec, for messages.
    repairs : tuple of str
        One human-readable notice for each repair done while loading.
    """

    vertices: np.ndarray
    faces: np.ndarray
    tets: np.ndarray | None = None
    dim: int = 3
    name: str = "mesh"
    repairs: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        vertices = np.ascontiguousarray(self.vertices, dtype=np.float64)
        faces = np.ascontiguousarray(self.faces, dtype=np.int64).reshape(-1, 3)
        if self.dim not in (2, 3) or vertices.ndim != 2 or vertices.shape[1] != self.dim:
            raise ValueError(f"vertices must be (n, {self.dim}) with dim 2 or 3, got {vertices.shape}")
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "faces", faces)
        if self.tets is not None:
            object.__setattr__(self, "tets", np.ascontiguousarray(self.tets, dtype=np.int64).reshape(-1, 4))
        object.__setattr__(self, "repairs", tuple(self.repairs))

    @property
    def is_volume(self) -> bool:
        """True when the input already holds tetrahedra (MEDIT volume mesh)."""
        return self.tets is not None

    @property
    def diagonal(self) -> float:
        """Length of the bounding-box diagonal."""
        return float(np.linalg.norm(self.vertices.max(0) - self.vertices.min(0)))


# ----------------------------------------------------------------------------- validation


def _check_arrays(vertices: np.ndarray, faces: np.ndarray, label: str) -> None:
    if not len(faces):
        raise MeshError(
            f"{label} contains no facets (a point cloud or a file that is not a mesh)",
            "give a triangle surface or a tetrahedral mesh",
        )
    if not np.all(np.isfinite(vertices)):
        bad = int((~np.isfinite(vertices)).any(axis=1).sum())
        raise MeshError(f"{label} has {bad} vertices with NaN or infinite coordinates", "repair or re-export the mesh")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError(f"{label} has facets that refer to missing vertices", "repair or re-export the mesh")


def _flat_rank(points: np.ndarray) -> int:
    """Number of independent directions the point cloud spans (0..d)."""
    centred = points - points.mean(axis=0)
    singular = np.linalg.svd(centred, compute_uv=False)
    if singular[0] == 0:
        return 0
    return int((singular > FLAT_TOLERANCE * singular[0]).sum())


def surface_mesh(
    vertices: np.ndarray, faces: np.ndarray, label: str, dim: int | None, *, report_merge: bool = True
) -> InputMesh:
    """Validate and repair a triangle surface (3D) or planar triangle mesh (2D)."""
    import trimesh

    _check_arrays(vertices, faces, label)
    repairs: list[str] = []
    # trimesh's merge and zero-area tolerances are absolute (1e-8): far too
    # coarse for a part measured in kilometres of micrometres, and its integer
    # rounding overflows beyond about 1e11. Outside a safe range the repairs run
    # on a copy scaled to a unit diagonal, so the tolerances are relative.
    used = np.unique(faces)
    low, high = vertices[used].min(axis=0), vertices[used].max(axis=0)
    size = float(np.linalg.norm(high - low))
    centre = 0.5 * (low + high)
    rescale = size > 0 and (size < SAFE_SIZE[0] or size > SAFE_SIZE[1] or float(np.abs(centre).max()) > SAFE_SIZE[1])
    if rescale:
        vertices = (vertices - centre) / size
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False, validate=False)

    unused = len(mesh.vertices) - len(np.unique(mesh.faces))
    if unused:
        mesh.remove_unreferenced_vertices()
        repairs.append(f"removed {unused} vertices not used by any facet")
    before = len(mesh.vertices)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    if len(mesh.vertices) < before and report_merge:
        repairs.append(f"merged {before - len(mesh.vertices)} duplicate vertices")
    keep = mesh.nondegenerate_faces()
    if not keep.all():
        mesh.update_faces(keep)
        repairs.append(f"removed {int((~keep).sum())} degenerate (zero-area) facets")
    if not len(mesh.faces):
        raise MeshError(f"{label} has no facets with non-zero area", "give a mesh that encloses a volume or covers an area")
    unique = np.asarray(mesh.unique_faces(), dtype=bool)  # same corners in any order: a duplicate
    if not unique.all():
        mesh.update_faces(unique)
        repairs.append(f"removed {int((~unique).sum())} duplicate facets")
    orphaned = len(mesh.vertices) - len(np.unique(mesh.faces))
    if orphaned:
        mesh.remove_unreferenced_vertices()
        repairs.append(f"removed {orphaned} vertices left unused by the removed facets")

    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if rescale:
        vertices = vertices * size + centre
    diagonal = float(np.linalg.norm(vertices.max(0) - vertices.min(0)))
    z_span = float(np.ptp(vertices[:, 2]))
    planar = z_span <= PLANAR_TOLERANCE * diagonal

    if dim == 2 or (dim is None and planar):
        if not planar:
            raise MeshError(
                f"{label} is not planar (z spans {z_span:.4g}) but a 2D mesh was asked",
                "give a mesh with all z equal, or use it in 3D",
            )
        return _planar_mesh(vertices, faces, label, repairs)

    if planar or _flat_rank(vertices) < 3:
        raise MeshError(
            f"{label} has no volume: all its vertices lie in one plane",
            "give a solid (closed) surface, or load a planar mesh at constant z as 2D",
        )
    faces, notices = orient_outward(vertices, faces)
    repairs.extend(notices)
    open_edges = boundary_edge_count(faces)
    if open_edges:
        repairs.append(
            f"the surface is open ({open_edges} edges bound a single facet): the volume mesh closes it "
            "(fTetWild keeps what the surface's winding number puts inside); check the result"
        )
    return InputMesh(vertices, faces, None, 3, label, tuple(repairs))


def boundary_edge_count(faces: np.ndarray) -> int:
    """Number of edges used by exactly one facet (0 for a closed surface)."""
    faces = np.asarray(faces, dtype=np.int64)
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    key = edges[:, 0] * (int(faces.max()) + 1) + edges[:, 1]
    _, uses = np.unique(key, return_counts=True)
    return int((uses == 1).sum())


def _planar_mesh(vertices: np.ndarray, faces: np.ndarray, label: str, repairs: list[str]) -> InputMesh:
    z = float(vertices[0, 2])
    if z != 0.0:
        repairs.append(f"planar mesh lies at z = {z:.6g}: used its (x, y) coordinates")
    points = vertices[:, :2].copy()
    if _flat_rank(points) < 2:
        raise MeshError(f"{label} has no area: all its vertices lie on one line", "give a 2D mesh that covers an area")
    corners = points[faces]
    edges = corners[:, 1:] - corners[:, :1]
    signed = edges[:, 0, 0] * edges[:, 1, 1] - edges[:, 0, 1] * edges[:, 1, 0]
    clockwise = signed < 0
    if clockwise.any():
        faces = faces.copy()
        faces[clockwise] = faces[clockwise][:, ::-1]
        which = "all" if clockwise.all() else f"{int(clockwise.sum())} of"
        repairs.append(f"{which} {len(faces)} triangles were clockwise: reversed them to counter-clockwise")
    return InputMesh(points, faces, None, 2, label, tuple(repairs))


def volume_mesh(vertices: np.ndarray, tets: np.ndarray, label: str, dim: int | None) -> InputMesh:
    """Validate a MEDIT tetrahedral mesh; its faces are the outward boundary of the tets."""
    if dim == 2:
        raise MeshError(f"{label} is a tetrahedral (3D) mesh but a 2D mesh was asked", "use it in 3D")
    _check_arrays(vertices, tets, label)
    repairs: list[str] = []
    diagonal = float(np.linalg.norm(vertices.max(0) - vertices.min(0)))
    volumes = simplex_volumes(vertices, tets)
    flat = np.abs(volumes) <= 1e-12 * diagonal**3
    if flat.all():
        raise MeshError(f"{label} has no volume: every tetrahedron is flat", "give a tetrahedral mesh of a solid")
    if flat.any():
        tets, volumes = tets[~flat], volumes[~flat]
        repairs.append(f"removed {int(flat.sum())} degenerate (zero-volume) tetrahedra")
    inverted = volumes < 0
    if inverted.any():
        tets = tets.copy()
        tets[inverted] = tets[inverted][:, [0, 2, 1, 3]]
        repairs.append(f"reoriented {int(inverted.sum())} of {len(tets)} negatively oriented tetrahedra")
    used = np.unique(tets)
    if len(used) < len(vertices):
        repairs.append(f"removed {len(vertices) - len(used)} vertices not used by any tetrahedron")
        remap = np.full(len(vertices), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        vertices, tets = vertices[used], remap[tets]
    faces = boundary_facets(tets)
    return InputMesh(vertices, faces, tets, 3, label, tuple(repairs))


def orient_outward(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Make the winding consistent and the normals point outward.

    Orientation is propagated across manifold edges (edges shared by exactly
    two facets): within each connected piece the minority of facets that
    disagree with their neighbours is flipped. Then each closed piece is
    turned to face outward if it is an outer shell (inside an even number of
    other closed pieces: its signed volume must be positive) and inward if it
    is a cavity (inside an odd number: negative), so a hollow part stays
    hollow; the open pieces together are inverted when their summed signed
    volume is negative.

    Parameters
    ----------
    vertices : (n, 3) float array
    faces : (f, 3) int array

    Returns
    -------
    faces : (f, 3) int64 array, reoriented copy
    notices : list of str, one per kind of repair done
    """
    faces = np.asarray(faces, dtype=np.int64)
    count = len(faces)
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)  # (3f, 2), edge k of face k // 3
    owner = np.repeat(np.arange(count), 3)
    # One integer per undirected edge (1D unique is much faster than unique rows).
    key = directed.min(axis=1) * (int(faces.max()) + 1) + directed.max(axis=1)
    _, edge_id, uses = np.unique(key, return_inverse=True, return_counts=True)
    edge_id = edge_id.ravel()
    order = np.argsort(edge_id, kind="stable")
    manifold = uses[edge_id[order]] == 2
    pairs = order[manifold].reshape(-1, 2)  # the two half-edges of each manifold edge
    face_a, face_b = owner[pairs[:, 0]], owner[pairs[:, 1]]
    # Neighbours agree when they traverse the shared edge in opposite directions.
    agree = directed[pairs[:, 0], 0] != directed[pairs[:, 1], 0]

    # Orientation double cover: node f means "face f as is", node f + count "face f flipped".
    rows = np.concatenate([face_a, face_a + count])
    cols = np.concatenate([np.where(agree, face_b, face_b + count), np.where(agree, face_b + count, face_b)])
    graph = scipy.sparse.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(2 * count, 2 * count))
    _, label = scipy.sparse.csgraph.connected_components(graph, directed=False)
    as_is, flipped = label[:count], label[count:]
    orientable = as_is != flipped  # equal only on a Moebius-like piece: leave it alone
    piece = np.minimum(as_is, flipped)  # one id per connected piece of the surface
    relative = as_is > flipped  # which of the two consistent classes each face is in
    pieces = piece.max() + 1
    n_relative = np.bincount(piece, weights=relative, minlength=pieces)
    n_faces = np.bincount(piece, minlength=pieces)
    minority_is_relative = n_relative < n_faces - n_relative
    flip = orientable & (relative == minority_is_relative[piece])
    winding_fixes = int(flip.sum())
    oriented = faces.copy()
    oriented[flip] = oriented[flip][:, ::-1]

    # Signed volume per piece about the mesh centre (origin-independent when closed).
    signed = facet_signed_volumes(vertices, oriented)
    piece_volume = np.bincount(piece, weights=signed, minlength=pieces)
    open_piece = np.zeros(pieces, dtype=bool)
    open_piece[piece[owner[uses[edge_id] == 1]]] = True
    closed = np.flatnonzero(~open_piece)
    depth = np.zeros(pieces, dtype=np.int64)
    if len(closed) > 1:
        depth[closed] = _nesting_depths(vertices, oriented, piece, closed)
    cavity = depth % 2 == 1
    invert_piece = ~open_piece & ((piece_volume < 0) != cavity)
    if open_piece.any() and piece_volume[open_piece].sum() < 0:
        invert_piece |= open_piece
    invert = invert_piece[piece] & orientable
    oriented[invert] = oriented[invert][:, ::-1]

    notices = []
    if winding_fixes:
        notices.append(f"fixed inconsistent winding: flipped {winding_fixes} of {count} facets to match their neighbours")
    if invert.any():
        scope = "all facets" if invert.all() else f"{int(invert.sum())} facets in {int(invert_piece.sum())} pieces"
        notices.append(f"normals pointed inward (negative enclosed volume): inverted {scope}")
    if not orientable.all():
        notices.append(f"{int((~orientable).sum())} facets form a non-orientable piece: left their winding as is")
    if cavity.any():
        notices.append(f"{int(cavity.sum())} closed pieces lie inside others: kept as cavities (normals facing into them)")
    return oriented, notices


def _nesting_depths(vertices: np.ndarray, faces: np.ndarray, piece: np.ndarray, closed: np.ndarray) -> np.ndarray:
    """For each closed piece, how many other closed pieces enclose it.

    One vertex of each piece is tested against every other closed piece by its
    generalised winding number (the solid angle of the piece's facets seen
    from the point, over 4 pi: +-1 inside, 0 outside, whatever the piece's
    orientation; libigl's ``winding_number``), which needs no ray and no
    watertight arithmetic. A probe outside a piece's bounding box is outside
    the piece (winding number 0) and is not tested.
    """
    import igl

    labels, first_facet = np.unique(piece, return_index=True)
    # A probe on each piece: the first corner of its first facet.
    probes = np.ascontiguousarray(vertices[faces[first_facet[np.searchsorted(labels, closed)], 0]], dtype=np.float64)
    points = np.ascontiguousarray(vertices, dtype=np.float64)
    order = np.argsort(piece, kind="stable")
    bounds = np.searchsorted(piece[order], np.stack([closed, closed + 1]))
    depths = np.zeros(len(closed), dtype=np.int64)
    for j in range(len(closed)):
        own = np.ascontiguousarray(faces[order[bounds[0, j]:bounds[1, j]]], dtype=np.int64)
        corners = points[own].reshape(-1, 3)
        low, high = corners.min(axis=0), corners.max(axis=0)
        tested = np.flatnonzero(np.all((probes >= low) & (probes <= high), axis=1))
        tested = tested[tested != j]  # a piece does not enclose itself
        if len(tested):
            winding = np.asarray(igl.winding_number(points, own, probes[tested])).ravel()
            depths[tested[np.abs(winding) > 0.5]] += 1
    return depths
