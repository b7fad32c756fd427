"""Simple solids for tests: unions of axis-aligned boxes as tet (or triangle) meshes.

Boxes are voxelised on the rectilinear grid of all their corner coordinates
(optionally refined), so a union of boxes is represented exactly. Each grid
cube is split into 6 tetrahedra around its main diagonal (Kuhn subdivision, the
same split in every cube, so the mesh is conforming); in 2D each square is split
into 2 triangles. Elements are positively oriented and the boundary comes from
:func:`framework.geometry.solid.boundary_facets`, so it is outward.
"""

from __future__ import annotations

import itertools

import numpy as np

from supportless.framework.problems.energy import EnergyContext, Printer
from supportless.framework.rigging.handles import Handles
from supportless.framework.rigging.rig import Rig
from supportless.framework.rigging.skinning import dofs_per_handle, rotation_matrices
from supportless.framework.geometry.solid import Solid, boundary_facets, simplex_volumes

_KUHN_TETS = np.array(
    [[0, 1 << a, (1 << a) | (1 << b), 7] for a, b, _ in itertools.permutations(range(3))]
)
_SQUARE_TRIANGLES = np.array([[0, 1, 3], [0, 3, 2]])


def _breakpoints(values: list[float], refine: float | None) -> np.ndarray:
    """Sorted unique coordinates; with ``refine`` each gap is split into pieces
    no longer than ``refine``."""
    coords = np.unique(np.asarray(values, dtype=float))
    if refine is None:
        return coords
    pieces = [coords[:1]]
    for lo, hi in zip(coords[:-1], coords[1:]):
        count = max(1, int(np.ceil((hi - lo) / refine - 1e-9)))
        pieces.append(np.linspace(lo, hi, count + 1)[1:])
    return np.concatenate(pieces)


def box_union(boxes, refine: float | None = None) -> Solid:
    """Union of axis-aligned boxes (3D) or rectangles (2D) as a simplex mesh.

    Parameters
    ----------
    boxes : sequence of (lo, hi) pairs, each a length-d sequence, d = 2 or 3
    refine : optional largest grid spacing

    Returns
    -------
    Solid with outward boundary
    """
    boxes = [(np.asarray(lo, float), np.asarray(hi, float)) for lo, hi in boxes]
    dim = boxes[0][0].size
    axes = [_breakpoints([c for lo, hi in boxes for c in (lo[a], hi[a])], refine) for a in range(dim)]
    shape = tuple(len(ax) for ax in axes)
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dim)
    vertex_id = np.arange(grid.shape[0]).reshape(shape)
    centres = [0.5 * (ax[1:] + ax[:-1]) for ax in axes]
    cell_centres = np.stack(np.meshgrid(*centres, indexing="ij"), axis=-1)
    inside = np.zeros(cell_centres.shape[:-1], bool)
    for lo, hi in boxes:
        inside |= np.all((cell_centres > lo) & (cell_centres < hi), axis=-1)
    cells = np.argwhere(inside)
    # Corner b of a cell has offset bit a of b along axis a.
    corner_offsets = np.array([[(b >> a) & 1 for a in range(dim)] for b in range(1 << dim)])
    corners = vertex_id[tuple((cells[:, None, :] + corner_offsets[None]).transpose(2, 0, 1))]
    local = _KUHN_TETS if dim == 3 else _SQUARE_TRIANGLES
    elements = corners[:, local].reshape(-1, dim + 1)
    return _finish(grid, elements)


def _finish(vertices: np.ndarray, elements: np.ndarray) -> Solid:
    negative = simplex_volumes(vertices, elements) < 0
    elements = elements.copy()
    elements[negative, :2] = elements[negative, 1::-1]
    used, remap = np.unique(elements, return_inverse=True)
    elements = remap.reshape(elements.shape)
    vertices = vertices[used]
    return Solid(vertices, elements, boundary_facets(elements))


def concatenate(*solids: Solid) -> Solid:
    """Disjoint union of solids (they may overlap in space)."""
    offsets = np.cumsum([0] + [len(s.vertices) for s in solids])
    return Solid(
        np.vstack([s.vertices for s in solids]),
        np.vstack([s.elements + o for s, o in zip(solids, offsets)]),
        np.vstack([s.boundary + o for s, o in zip(solids, offsets)]),
    )


def tee(dim: int = 3, refine: float | None = None) -> Solid:
    """A T: column [-0.5, 0.5]^(d-1) x [0, 2] under a cap [-2, 2]^(d-1) x [2, 3].

    The cap's underside (outside the column) is at height 2; its area is
    4 * 4 - 1 = 15 in 3D (length 4 - 1 = 3 in 2D).
    """
    if dim == 3:
        return box_union([((-0.5, -0.5, 0), (0.5, 0.5, 2)), ((-2, -2, 2), (2, 2, 3))], refine)
    return box_union([((-0.5, 0), (0.5, 2)), ((-2, 2), (2, 3))], refine)


def inverse_distance_weights(vertices: np.ndarray, points: np.ndarray, power: float = 2.0) -> np.ndarray:
    """Smooth skinning weights (n, m): w_ij ~ 1 / (|v_i - c_j|^2 + eps)^(power/2),
    rows normalised to 1."""
    scale = np.linalg.norm(vertices.max(0) - vertices.min(0))
    d2 = ((vertices[:, None, :] - points[None]) ** 2).sum(-1)
    w = 1.0 / (d2 + (1e-2 * scale) ** 2) ** (power / 2)
    return w / w.sum(axis=1, keepdims=True)


def make_context(solid: Solid, points, weights: np.ndarray | None = None, alpha_max: float = 45.0,
                 direction=None) -> EnergyContext:
    """Rig with point handles at ``points`` (inverse-distance weights unless
    given) and the default printer (+z / +y)."""
    points = np.atleast_2d(np.asarray(points, float))
    if weights is None:
        weights = inverse_distance_weights(solid.vertices, points)
    rig = Rig(solid, Handles.from_points(points), weights)
    printer = Printer.default(solid.dim, alpha_max) if direction is None else Printer(tuple(direction), alpha_max)
    return EnergyContext(rig, printer)


def rigid_parameters(centroids: np.ndarray, angles, translation) -> np.ndarray:
    """Parameters x that move the whole shape rigidly: v -> R v + t.

    Each handle rotates about its own centroid c_j, so it needs the translation
    t_j = t + R c_j - c_j for all of them to agree on one rigid motion.
    """
    centroids = np.asarray(centroids, float)
    m, dim = centroids.shape
    angles = np.atleast_1d(np.asarray(angles, float))
    R = rotation_matrices(angles, dim)
    t = np.asarray(translation, float)
    per_handle = np.hstack([t + centroids @ R.T - centroids, np.tile(angles, (m, 1))])
    assert per_handle.shape[1] == dofs_per_handle(dim)
    return per_handle.ravel()


def tetrahedralize_file(path, edge_length_fac: float = 0.1) -> Solid:
    """Tet mesh of a surface file by fTetWild (pytetwild), positively oriented.

    ``optimize=False`` keeps it fast enough for tests; only the boundary
    matters to the tests that use it.
    """
    import pytetwild
    import trimesh

    from supportless.framework.rigging.volume import scratch_directory

    mesh = trimesh.load(str(path), force="mesh")
    with scratch_directory():  # fTetWild drops a debug file into the working directory
        vertices, tets = pytetwild.tetrahedralize(
            np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int32), edge_length_fac=edge_length_fac, optimize=False
        )
    return _finish(np.asarray(vertices, float), np.asarray(tets, np.int64))


def figure_with_arm(dim: int = 3):
    """A body with one arm, and a rig that swings the arm about a shoulder
    pivot inside the body.

    Body [0, 1] x [0, 1] x [0, 3] (2D: [0, 1] x [0, 3]); arm along +x on top,
    [1, 3] x [0.25, 0.75] x [2.5, 3] (2D: [1, 3] x [2.5, 3]). Handle 0 (the
    body) owns every vertex with x <= 1, handle 1 (the arm) the others.

    Returns
    -------
    context : EnergyContext
    swing : callable(angle) -> (num_parameters,) parameters turning the arm
        down (towards -z, or -y in 2D) about the pivot (0.75, 0.5, 2.75)
    """
    if dim == 3:
        solid = box_union([((0, 0, 0), (1, 1, 3)), ((1, 0.25, 2.5), (3, 0.75, 3))], refine=0.25)
        points = np.array([(0.5, 0.5, 1.5), (2.0, 0.5, 2.75)])
        pivot = np.array([0.75, 0.5, 2.75])
    else:
        solid = box_union([((0, 0), (1, 3)), ((1, 2.5), (3, 3))], refine=0.25)
        points = np.array([(0.5, 1.5), (2.0, 2.75)])
        pivot = np.array([0.75, 2.75])
    arm = solid.vertices[:, 0] > 1.0 + 1e-9
    weights = np.stack([~arm, arm], axis=1).astype(float)
    context = make_context(solid, points, weights=weights)
    centre = points[1]

    def swing(angle: float) -> np.ndarray:
        # 3D: about +y (x turns towards -z); 2D: clockwise.
        angles = np.array([0.0, angle, 0.0]) if dim == 3 else np.array([-angle])
        R = rotation_matrices(angles, dim)
        x = np.zeros((2, dofs_per_handle(dim)))
        # Rotate about the pivot: t = (R - I)(c - pivot).
        x[1, :dim] = (R - np.eye(dim)) @ (centre - pivot)
        x[1, dim:] = angles
        return x.ravel()

    return context, swing


def cell_union_surface(occupied: np.ndarray, *edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Watertight outward triangle surface of a union of axis-aligned grid cells.

    Shapes with analytic support volumes (a cube, a T, shelves) are unions of
    boxes; building them on one grid makes every face share its vertices with
    its neighbours, so the surface is closed and manifold (as long as no two
    cells touch only along an edge or at a corner).

    Parameters
    ----------
    occupied : (nx, ny, nz) bool array, True for solid cells
    edges : three increasing arrays of grid-line coordinates, lengths nx+1, ny+1, nz+1

    Returns
    -------
    vertices : (n, 3) array; faces : (f, 3) int array (two triangles per cell face)
    """
    occupied = np.asarray(occupied, dtype=bool)
    edges = [np.asarray(e, dtype=float) for e in edges]
    if occupied.ndim != 3 or len(edges) != 3 or any(len(e) != s + 1 for e, s in zip(edges, occupied.shape)):
        raise ValueError("give a 3D occupancy array and three edge arrays one longer than its sides")
    padded = np.pad(occupied, 1)
    shape = np.array(occupied.shape) + 1  # grid points per axis

    def point_id(idx):  # idx: (..., 3) grid-point indices
        return (idx[..., 0] * shape[1] + idx[..., 1]) * shape[2] + idx[..., 2]

    quads = []
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3
        lower = np.take(padded, np.arange(0, padded.shape[a] - 1), axis=a)
        upper = np.take(padded, np.arange(1, padded.shape[a]), axis=a)
        # Interior cells of the padded array in the two other axes.
        trim = [slice(1, -1)] * 3
        trim[a] = slice(None)
        lower, upper = lower[tuple(trim)], upper[tuple(trim)]
        for sign, mask in ((+1, lower & ~upper), (-1, upper & ~lower)):
            idx = np.argwhere(mask)  # plane index along a, cell indices along b, c
            if len(idx) == 0:
                continue
            corner = np.zeros((len(idx), 4, 3), dtype=np.int64)
            corner[:, :, a] = idx[:, a, None]
            offsets = np.array([[0, 0], [1, 0], [1, 1], [0, 1]])
            corner[:, :, b] = idx[:, b, None] + offsets[:, 0]
            corner[:, :, c] = idx[:, c, None] + offsets[:, 1]
            # (b, c) counter-clockwise seen from +a is an outward +a face.
            ids = point_id(corner)
            quads.append(ids if sign > 0 else ids[:, ::-1])
    quads = np.concatenate(quads)
    used, local = np.unique(quads, return_inverse=True)
    local = local.reshape(quads.shape)
    i, rem = np.divmod(used, shape[1] * shape[2])
    j, k = np.divmod(rem, shape[2])
    vertices = np.stack([edges[0][i], edges[1][j], edges[2][k]], axis=1)
    faces = np.concatenate([local[:, [0, 1, 2]], local[:, [0, 2, 3]]])
    return vertices, faces
