"""From an input mesh to the volume mesh (a coarse proxy) and back.

3D surfaces are tetrahedralized with fTetWild (pytetwild). Dense scans are first
decimated to a proxy surface, because fTetWild's time grows with the input
size (minutes on a 70k-facet scan) while the skinning weights only need a few
thousand tetrahedra. The deformation is then applied to the full-resolution
input surface, whose weights are interpolated from the tet mesh.

2D inputs are planar triangle meshes and are their own volume mesh.
"""

from __future__ import annotations

import logging
import os
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from ..errors import MeshError
from ..geometry.solid import Solid, boundary_facets, facet_signed_volumes, simplex_volumes

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class VolumeOptions:
    """How the volume mesh is built (3D surfaces only).

    Attributes
    ----------
    edge_length : float
        Target tet edge length relative to the bounding-box diagonal.
    max_input_facets : int
        Surfaces with more facets are decimated to this many before fTetWild.
    epsilon : float
        fTetWild's envelope size relative to the diagonal.
    coarsen : bool
        Let fTetWild coarsen the output while keeping quality.
    optimize_iterations : int
        fTetWild's mesh-improvement iterations (quality against time).
    stop_energy : float
        fTetWild stops improving once the worst element's AMIPS energy is
        below this; 20 (fTetWild's default is 10) is ample for a weight proxy
        and halves the time on scans.
    max_elements : int
        The most volume elements a run may use. A 3D surface whose estimated
        tet count at ``edge_length`` exceeds it is refused before fTetWild
        starts (an edge length of 0.002 would mean hours of meshing and
        weights); a 2D mesh or MEDIT volume mesh with more elements is refused.
    """

    edge_length: float = 0.06
    max_input_facets: int = 3000
    epsilon: float = 1e-3
    coarsen: bool = True
    optimize_iterations: int = 20
    stop_energy: float = 20.0
    max_elements: int = 200_000

    def __post_init__(self):
        from ..errors import ConfigError

        def number(name: str) -> float:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
                raise ConfigError(f"VolumeOptions.{name} = {value!r} is not a finite number", f"give VolumeOptions.{name} a number")
            return float(value)

        if not 0.0 < number("edge_length") <= 1.0:
            raise ConfigError(
                f"VolumeOptions.edge_length = {self.edge_length} is not in (0, 1]",
                "give the tet edge length as a fraction of the bounding-box diagonal, e.g. 0.05",
            )
        if number("max_input_facets") < 100 or self.max_input_facets != int(self.max_input_facets):
            raise ConfigError(f"VolumeOptions.max_input_facets = {self.max_input_facets} is too small", "use at least 100")
        # fTetWild does not check these itself: a negative envelope aborts the
        # whole process (double free), so they are refused here.
        if not 0.0 < number("epsilon") < 1.0:
            raise ConfigError(
                f"VolumeOptions.epsilon = {self.epsilon} is not in (0, 1)",
                "give fTetWild's envelope as a small fraction of the bounding-box diagonal, e.g. 0.001",
            )
        if number("optimize_iterations") < 0 or self.optimize_iterations != int(self.optimize_iterations):
            raise ConfigError(f"VolumeOptions.optimize_iterations = {self.optimize_iterations} is not an integer >= 0", "use e.g. 20")
        if not number("stop_energy") > 0:
            raise ConfigError(f"VolumeOptions.stop_energy = {self.stop_energy} is not positive", "use e.g. 20")
        if number("max_elements") < 100 or self.max_elements != int(self.max_elements):
            raise ConfigError(f"VolumeOptions.max_elements = {self.max_elements} is not an integer >= 100", "use e.g. 200000")


#: A regular tetrahedron of edge L has volume L**3 / (6 sqrt 2); fTetWild's
#: meshes of the built-in shapes have 0.5 to 0.75 times the elements this
#: predicts, so the estimate is an upper one.
REGULAR_TET_VOLUME = 1.0 / (6.0 * np.sqrt(2.0))


def estimated_elements(vertices: np.ndarray, faces: np.ndarray, edge_length: float) -> float:
    """About how many tetrahedra fTetWild makes of a surface at a relative edge length.

    The enclosed volume (the bounding box's for an open or inside-out surface)
    divided by the volume of a regular tetrahedron of the target edge.

    Parameters
    ----------
    vertices : (n, 3) array
    faces : (f, 3) int array
    edge_length : float, relative to the bounding-box diagonal
    """
    vertices = np.asarray(vertices, dtype=float)
    span = vertices.max(axis=0) - vertices.min(axis=0)
    diagonal = float(np.linalg.norm(span))
    enclosed = float(facet_signed_volumes(vertices, faces).sum())
    box = float(np.prod(span))
    volume = enclosed if 0.0 < enclosed <= box else box
    edge = edge_length * diagonal
    return volume / (REGULAR_TET_VOLUME * edge**3) if edge > 0 else np.inf


def check_element_limit(count: float, options: "VolumeOptions", what: str) -> None:
    """Refuse a volume mesh of more than ``options.max_elements`` elements, before the work."""
    if count > options.max_elements:
        raise MeshError(
            f"{what} has {count:.3g} elements, above the limit VolumeOptions.max_elements = {options.max_elements} "
            "(meshing, weights and every evaluation would take very long)",
            "use a coarser mesh (a larger VolumeOptions.edge_length for surfaces), or raise VolumeOptions.max_elements",
        )


def decimate(vertices: np.ndarray, faces: np.ndarray, target_facets: int) -> tuple[np.ndarray, np.ndarray]:
    """Quadric decimation (fast-simplification) to about ``target_facets`` facets."""
    import fast_simplification

    V, F = fast_simplification.simplify(
        np.ascontiguousarray(vertices, dtype=np.float64),
        np.ascontiguousarray(faces, dtype=np.int32),
        target_count=int(target_facets),
    )
    return np.asarray(V, dtype=float), np.asarray(F, dtype=np.int64)


def tetrahedralize(vertices: np.ndarray, faces: np.ndarray, options: VolumeOptions = VolumeOptions()) -> Solid:
    """Tet mesh of a (possibly open or self-intersecting) triangle surface."""
    import pytetwild

    V, F = np.asarray(vertices, dtype=float), np.asarray(faces, dtype=np.int64)
    estimate = estimated_elements(V, F, options.edge_length)
    check_element_limit(estimate, options, f"at VolumeOptions.edge_length = {options.edge_length:g} the volume mesh (estimated)")
    if len(F) > options.max_input_facets:
        log.info("decimating %d facets to %d before tetrahedralization", len(F), options.max_input_facets)
        V, F = decimate(V, F, options.max_input_facets)
    log.info("fTetWild: about %.0f tetrahedra expected at edge length %g of the diagonal", estimate, options.edge_length)
    try:
        with scratch_directory():
            TV, TT = pytetwild.tetrahedralize(
                V,
                F.astype(np.int32),
                edge_length_fac=options.edge_length,
                epsilon=options.epsilon,
                coarsen=options.coarsen,
                num_opt_iter=options.optimize_iterations,
                stop_energy=options.stop_energy,
                quiet=True,
            )
    except Exception as err:  # fTetWild reports failures as generic runtime errors
        raise MeshError(
            f"fTetWild could not tetrahedralize the surface ({err})",
            "repair the surface (close holes, remove stray parts) or try a larger VolumeOptions.epsilon",
        ) from None
    return solid_from_elements(np.asarray(TV, dtype=float), np.asarray(TT, dtype=np.int64))


@contextmanager
def scratch_directory():
    """Run in a temporary working directory: fTetWild writes a debug file
    (``__tracked_surface.stl``) into the current directory."""
    previous = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="supportless-tetwild-") as tmp:
        os.chdir(tmp)
        try:
            yield
        finally:
            os.chdir(previous)


def solid_from_elements(vertices: np.ndarray, elements: np.ndarray) -> Solid:
    """A Solid from simplices: drops unused vertices and degenerate elements,
    orients every element positively and finds the outward boundary."""
    vertices = np.asarray(vertices, dtype=float)
    elements = np.asarray(elements, dtype=np.int64)
    if len(elements) == 0:
        raise MeshError(
            "the volume mesh has no elements (the surface encloses no volume)",
            "check that the input is a closed solid, not a sheet or a line",
        )
    volumes = simplex_volumes(vertices, elements)
    scale = np.abs(volumes).max()
    keep = np.abs(volumes) > 1e-12 * scale
    elements, volumes = elements[keep], volumes[keep]
    flip = volumes < 0
    if flip.any():
        elements = elements.copy()
        elements[flip, 0], elements[flip, 1] = elements[flip, 1].copy(), elements[flip, 0].copy()
    used, compact = np.unique(elements, return_inverse=True)
    elements = compact.reshape(elements.shape)
    vertices = vertices[used]
    return Solid(vertices, elements, boundary_facets(elements))


def interpolate_weights(
    solid: Solid, weights: np.ndarray, points: np.ndarray
) -> np.ndarray:
    """Weights at arbitrary points from the volume mesh's vertex weights.

    Barycentric interpolation in the containing element; a point outside the
    volume mesh (the proxy is coarser than the input surface) takes, among
    the 16 elements with the nearest centroids, the one it is least outside
    (largest smallest barycentric coordinate; of tied ones, the lowest
    index), with its barycentric coordinates clamped to the element and
    renormalised.

    Parameters
    ----------
    solid : Solid with n vertices
    weights : (n, m) array
    points : (q, d) array

    Returns
    -------
    (q, m) array, rows summing to 1 when the rows of ``weights`` do.
    """
    T = solid.elements
    points = np.ascontiguousarray(points, dtype=float)
    element = containing_element(solid, points)
    outside = element < 0
    local = _LocalCoordinates(solid)
    if outside.any():
        element[outside] = _least_outside_element(solid, points[outside], local)
    bary = local(element, points)
    if outside.any():
        clamped = np.clip(bary[outside], 0.0, None)
        bary[outside] = clamped / clamped.sum(axis=1, keepdims=True)
    return np.einsum("qc,qcm->qm", bary, weights[T[element]])


class _LocalCoordinates:
    """Barycentric coordinates in a solid's elements, each element's edge matrix inverted once.

    A dense scan's surface has tens of thousands of vertices outside the coarse
    proxy, each tried in 16 elements: one small matrix product per (point,
    element) instead of a batched solve of the same 3 x 3 system again and again
    (the same coordinates as :func:`barycentric` to rounding).
    """

    def __init__(self, solid: Solid):
        V, T = solid.vertices, solid.elements
        self.origin = V[T[:, 0]]
        edges = np.swapaxes(V[T[:, 1:]] - V[T[:, :1]], 1, 2)  # (m, d, d), the edges as columns
        self.inverse = np.linalg.inv(edges)

    def __call__(self, elements: np.ndarray, points: np.ndarray) -> np.ndarray:
        """(q, d+1) coordinates of ``points[i]`` in element ``elements[i]``."""
        rest = np.einsum("qij,qj->qi", self.inverse[elements], points - self.origin[elements])
        return np.concatenate([1.0 - rest.sum(axis=1, keepdims=True), rest], axis=1)


def containing_element(solid: Solid, points: np.ndarray) -> np.ndarray:
    """Index of an element containing each point, -1 outside; (q,) int array."""
    points = np.ascontiguousarray(points, dtype=float)
    if solid.dim == 3:
        import igl

        tree = igl.AABB()
        tree.init(solid.vertices, solid.elements)
        return np.asarray(igl.in_element(solid.vertices, solid.elements, points, tree), dtype=np.int64)
    # libigl's Python AABB is 3D only; matplotlib's trapezoid map locates
    # points in a 2D triangulation exactly.
    from matplotlib.tri import Triangulation

    tri = Triangulation(solid.vertices[:, 0], solid.vertices[:, 1], solid.elements)
    try:
        finder = tri.get_trifinder()
    except RuntimeError:  # matplotlib: "Triangulation is invalid"
        raise MeshError(
            "the 2D mesh has overlapping or crossing triangles (some of the plane is covered twice)",
            "repair the mesh so that its triangles meet only at shared edges, or give its outline instead",
        ) from None
    return np.asarray(finder(points[:, 0], points[:, 1]), dtype=np.int64)


def barycentric(corners: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Barycentric coordinates of points in simplices.

    Parameters
    ----------
    corners : (q, d+1, d) array
    points : (q, d) array

    Returns
    -------
    (q, d+1) array
    """
    edges = np.swapaxes(corners[:, 1:] - corners[:, :1], 1, 2)  # (q, d, d)
    rest = np.linalg.solve(edges, (points - corners[:, 0])[..., None])[..., 0]
    return np.concatenate([1.0 - rest.sum(axis=1, keepdims=True), rest], axis=1)


#: Smallest barycentric coordinates closer than this are a tie (:func:`_least_outside_element`).
TIE = 1e-12
#: Points handled at once by :func:`_least_outside_element`: bounds its temporary
#: arrays (16 candidates x this many points x a 3 x 3 inverse) to about 20 MB.
OUTSIDE_CHUNK = 16_384


def _least_outside_element(solid: Solid, points: np.ndarray, local: "_LocalCoordinates | None" = None, candidates: int = 16) -> np.ndarray:
    """For points outside the mesh: among the elements with the nearest
    centroids, the one whose smallest barycentric coordinate is largest."""
    from scipy.spatial import cKDTree

    T, V = solid.elements, solid.vertices
    local = local if local is not None else _LocalCoordinates(solid)
    k = min(candidates, len(T))
    _, near = cKDTree(V[T].mean(axis=1)).query(points, k=k)
    near = np.asarray(near).reshape(len(points), k)
    best = np.empty(len(points), dtype=np.int64)
    for start in range(0, len(points), OUTSIDE_CHUNK):
        rows = slice(start, start + OUTSIDE_CHUNK)
        block = near[rows]
        least = local(block.ravel(), np.repeat(points[rows], k, axis=0)).reshape(len(block), k, -1).min(axis=2)
        # Elements sharing the facet a point is beyond tie to rounding: the lowest index
        # of those within TIE of the best is taken, so the pick does not hang on rounding.
        tied = least >= least.max(axis=1, keepdims=True) - TIE
        best[rows] = np.where(tied, block, np.iinfo(np.int64).max).min(axis=1)
    return best
