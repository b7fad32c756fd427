"""The orientation baseline: rotate the whole shape rigidly, deform nothing.

What Tweaker-style tools do, minimising the very overhang energy the
deformation optimiser uses (the ``overhang`` term of :data:`ENERGIES`), so
that "orientation only", "deformation only" and "orient, then deform" are
compared on one objective.

A rigid rotation is a rig with ONE handle at the centroid and all weights 1;
its parameters are ``x = [t, angles]`` (translation, then extrinsic xyz
Euler angles in 3D or one angle in 2D; see :mod:`framework.skinning`). The
translation never matters (the plate follows the lowest point), so it is 0.

Search (deterministic for a given seed):

1. candidates, evaluated as batches: the current orientation; every
   orientation that lays a convex-hull facet flat on the plate (the largest
   ``hull_candidates`` of them by area, coplanar hull triangles merged) --
   the only orientations where a facet is supported by the plate, which the
   overhang energy rewards discontinuously, so no local method would find them;
   and ``samples`` directions of a Fibonacci sphere (an even fan of angles in
   2D), turned by a random rotation drawn from ``seed``;
2. local refinement of the best ``refine`` candidates by nlopt's LN_BOBYQA
   over the two tilts about horizontal axes (the spin about the print
   direction changes no overhang energy: it depends only on n.d_p and
   heights along d_p). A refinement is kept only where it lowers the energy.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from . import skinning
from .energy import DeformationBatch, EnergyContext, Printer
from .errors import MeshError
from .handles import Handles
from .rig import Rig
from .solid import Solid

__all__ = [
    "OrientationResult",
    "best_orientation",
    "apply_orientation",
    "rigid_rig",
    "rotate_rig",
    "rotation_to_angles",
    "rotations_taking",
    "fibonacci_sphere",
]


@dataclass(frozen=True)
class OrientationResult:
    """The best rigid orientation found.

    Attributes
    ----------
    rotation : (d, d) rotation R; a point v goes to R (v - center) + center
    angles : (3,) extrinsic xyz Euler angles of R (radians), or (1,) in 2D
    center : (d,) the centre of rotation (the rest vertices' centroid)
    energy_before : energy of the input orientation
    energy_after : energy of the best orientation (<= energy_before)
    evaluations : number of energy evaluations spent
    parameters : (d + r,) the one-handle rig's x = [0, angles]
    """

    rotation: np.ndarray
    angles: np.ndarray
    center: np.ndarray
    energy_before: float
    energy_after: float
    evaluations: int
    parameters: np.ndarray = field(repr=False)

    def apply(self, vertices: np.ndarray) -> np.ndarray:
        """Rotate any (n, d) vertex array (surface, volume mesh, handles) the same way."""
        return apply_orientation(vertices, self.rotation, self.center)

    def as_dict(self) -> dict[str, Any]:
        """JSON-able summary."""
        return {
            "rotation": self.rotation.tolist(),
            "angles": self.angles.tolist(),
            "center": self.center.tolist(),
            "energy_before": self.energy_before,
            "energy_after": self.energy_after,
            "evaluations": self.evaluations,
        }


def apply_orientation(vertices: np.ndarray, rotation: np.ndarray, center: np.ndarray) -> np.ndarray:
    """``R (v - center) + center`` for every row v.

    Parameters
    ----------
    vertices : (n, d) array; rotation : (d, d); center : (d,)

    Returns
    -------
    (n, d) array (put it on the plate afterwards if needed; the energies and
    metrics measure heights from the lowest point anyway)
    """
    vertices = np.asarray(vertices, dtype=float)
    center = np.asarray(center, dtype=float)
    return (vertices - center) @ np.asarray(rotation, dtype=float).T + center


def rotation_to_angles(R: np.ndarray) -> np.ndarray:
    """Angles of rotation matrices in :mod:`framework.skinning`'s convention.

    Parameters
    ----------
    R : (..., 3, 3) or (..., 2, 2)

    Returns
    -------
    (..., 3) extrinsic xyz Euler angles, or (..., 1) in 2D
    """
    R = np.asarray(R, dtype=float)
    if R.shape[-1] == 2:
        return np.arctan2(R[..., 1, 0], R[..., 0, 0])[..., None]
    from scipy.spatial.transform import Rotation

    import warnings

    flat = R.reshape(-1, 3, 3)
    # scipy's lowercase "xyz" is extrinsic x, then y, then z: R = Rz Ry Rx, as in
    # skinning. At gimbal lock scipy warns and sets the third angle to 0; the
    # angles still reproduce R, which is all we need.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Gimbal lock detected")
        angles = Rotation.from_matrix(flat).as_euler("xyz")
    return angles.reshape(R.shape[:-2] + (3,))


def rotations_taking(directions: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The smallest rotations taking each unit direction onto ``target``.

    Parameters
    ----------
    directions : (k, 3) unit vectors; target : (3,) unit vector

    Returns
    -------
    R : (k, 3, 3) with ``R[i] @ directions[i] == target``
    """
    a = np.asarray(directions, dtype=float)
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = np.asarray(target, dtype=float)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    c = a @ b
    K = np.zeros((len(a), 3, 3))
    K[:, 0, 1], K[:, 0, 2] = -axis[:, 2], axis[:, 1]
    K[:, 1, 0], K[:, 1, 2] = axis[:, 2], -axis[:, 0]
    K[:, 2, 0], K[:, 2, 1] = -axis[:, 1], axis[:, 0]
    opposite = c < -1.0 + 1e-12
    factor = 1.0 / np.where(opposite, 1.0, 1.0 + c)
    R = np.eye(3) + K + factor[:, None, None] * (K @ K)
    if opposite.any():
        # Half turn about any axis perpendicular to the direction.
        helper = np.eye(3)[np.argmin(np.abs(b))]
        p = np.cross(b, helper)
        p /= np.linalg.norm(p)
        R[opposite] = 2.0 * np.outer(p, p) - np.eye(3)
    return R


def fibonacci_sphere(count: int) -> np.ndarray:
    """(count, 3) nearly uniform unit vectors (golden-angle spiral)."""
    i = np.arange(count) + 0.5
    z = 1.0 - 2.0 * i / count
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def rigid_rig(vertices: np.ndarray, faces: np.ndarray, elements: np.ndarray | None = None) -> Rig:
    """A one-handle rig that can only move the shape rigidly.

    Parameters
    ----------
    vertices : (n, d) array
    faces : (f, d) outward boundary facets (triangles in 3D, CCW edges in 2D)
    elements : (e, d+1) volume elements over ``vertices``, optional. Without
        them the solid is the fan of simplices from the centroid to each
        facet: enough for every overhang variant (its signed volumes sum to
        the enclosed volume, which ``prism`` normalises by), and the centroid
        is not a boundary vertex, so the surface is unchanged.

    Returns
    -------
    Rig with one point handle at the centroid of the surface vertices and weights 1
    """
    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] not in (2, 3) or faces.ndim != 2 or faces.shape[1] != vertices.shape[1]:
        raise MeshError(
            f"orientation needs (n, 2|3) vertices and matching facets, got {vertices.shape} and {faces.shape}",
            "pass the surface triangles (3D) or boundary edges (2D)",
        )
    center = vertices[np.unique(faces)].mean(axis=0)
    if elements is None:
        apex = len(vertices)
        vertices = np.vstack([vertices, center])
        elements = np.hstack([np.full((len(faces), 1), apex), faces])
    solid = Solid(vertices, np.asarray(elements, dtype=np.int64), faces)
    return Rig(solid, Handles.from_points(center[None]), np.ones((len(vertices), 1)))


def rotate_rig(rig: Rig, result: "OrientationResult") -> Rig:
    """The same rig turned by an orientation ("orient, then deform").

    Vertices and handles are rotated about ``result.center``; the weights are
    kept (bounded biharmonic weights do not change under a rigid motion), so
    nothing is recomputed. The LBS matrices of the returned rig are built from
    the turned vertices.

    Parameters
    ----------
    rig : Rig (any number of handles)
    result : OrientationResult of :func:`best_orientation` on this rig's shape
    """
    solid = rig.solid
    turned = Solid(result.apply(solid.vertices), solid.elements, solid.boundary)
    handles = Handles(result.apply(rig.handles.starts), result.apply(rig.handles.ends))
    return Rig(turned, handles, rig.weights)


def _hull_down_directions(vertices: np.ndarray, count: int) -> np.ndarray:
    """Outward normals of the largest convex-hull facets (coplanar ones merged), (k, d).

    Laying hull facet f on the plate means turning its normal to -d_p.
    """
    if count <= 0:
        return np.zeros((0, vertices.shape[1]))
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(vertices)
    except (QhullError, ValueError):  # flat or degenerate point sets have no hull facets
        return np.zeros((0, vertices.shape[1]))
    normals = hull.equations[:, :-1]
    corners = vertices[hull.simplices]
    if vertices.shape[1] == 3:
        areas = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    else:
        areas = np.linalg.norm(corners[:, 1] - corners[:, 0], axis=1)
    # Coplanar hull triangles share (up to round-off) one plane: merge by plane.
    # A convex polytope has one facet per outward normal, so grouping by normal suffices.
    _, group = np.unique(np.round(normals, 6), axis=0, return_inverse=True)
    group = group.ravel()
    total = np.bincount(group, weights=areas)
    best = np.argsort(-total)[:count]
    representative = np.array([np.flatnonzero(group == g)[np.argmax(areas[group == g])] for g in best])
    return normals[representative]


def best_orientation(
    vertices: np.ndarray,
    faces: np.ndarray,
    printer: Printer,
    *,
    elements: np.ndarray | None = None,
    energy: str = "overhang",
    energy_params: Mapping[str, Any] | None = None,
    samples: int = 256,
    hull_candidates: int = 64,
    refine: int = 4,
    refine_evaluations: int = 60,
    seed: int = 0,
    batch_size: int | None = None,
    energy_factory: Callable[[EnergyContext], Callable[[DeformationBatch], np.ndarray]] | None = None,
) -> OrientationResult:
    """Best rigid orientation of a shape for the overhang energy.

    Parameters
    ----------
    vertices : (n, d) rest vertices, d = 3 or 2
    faces : (f, d) outward surface facets (triangles, or CCW edges in 2D)
    printer : print direction and alpha_max (the energy's threshold)
    elements : (e, d+1) volume elements over ``vertices``, optional (see :func:`rigid_rig`)
    energy, energy_params : the registered energy to minimise and its
        parameters; default ``ENERGIES.create("overhang", context, variant="area")``
    samples : Fibonacci-sphere directions (angles in 2D) of the global sampling
    hull_candidates : largest convex-hull facets tried flat on the plate
    refine : how many of the best candidates are refined locally
    refine_evaluations : BOBYQA budget per refined candidate
    seed : seeds the random turn of the sampling lattice
    batch_size : candidates per batch (default: about 2 million vertex positions per batch)
    energy_factory : build the energy from the context instead of the registry
        (for experiments with other terms)

    Returns
    -------
    OrientationResult

    Examples
    --------
    On a prepared rig's own volume mesh, then "orient, then deform"::

        solid = rig.solid
        result = best_orientation(solid.vertices, solid.boundary, printer, elements=solid.elements)
        oriented = rotate_rig(rig, result)   # optimise the deformation on this one
    """
    rig = rigid_rig(vertices, faces, elements)
    dim = rig.dim
    printer = printer.for_dim(dim)
    context = EnergyContext(rig, printer)
    if energy_factory is not None:
        term = energy_factory(context)
    else:
        from .registry import ENERGIES

        params = {"variant": "area"} if energy_params is None and energy == "overhang" else dict(energy_params or {})
        term = ENERGIES.create(energy, context, **params)
    up = printer.up
    rng = np.random.default_rng(seed)
    per = skinning.dofs_per_handle(dim)
    surface_size = len(rig.surface_vertex_ids)
    chunk = batch_size or max(1, 2_000_000 // max(surface_size, 1))
    evaluations = 0

    def evaluate(R: np.ndarray) -> np.ndarray:
        """(k,) energies of the rotations (k, d, d), in batches."""
        nonlocal evaluations
        X = np.zeros((len(R), per))
        X[:, dim:] = rotation_to_angles(R)
        values = np.concatenate(
            [np.asarray(term(DeformationBatch(context, X[s : s + chunk])), dtype=float) for s in range(0, len(X), chunk)]
        )
        evaluations += len(R)
        return values

    identity = np.eye(dim)[None]
    surface = rig.rest_surface - rig.handles.centroids[0]
    if dim == 3:
        from scipy.spatial.transform import Rotation

        turn = Rotation.random(random_state=rng).as_matrix()
        sampled = rotations_taking(fibonacci_sphere(samples) @ turn.T, up) if samples > 0 else np.zeros((0, 3, 3))
        hull = _hull_down_directions(surface, hull_candidates)
        snapped = rotations_taking(-hull, up) if len(hull) else np.zeros((0, 3, 3))
    else:
        phase = rng.uniform(0.0, 2 * np.pi / max(samples, 1))
        sampled = skinning.rotation_matrices((phase + 2 * np.pi * np.arange(samples) / max(samples, 1))[:, None], 2)
        hull = _hull_down_directions(surface, hull_candidates)
        # Turn the outward hull normal n onto -up: angle(-up) - angle(n).
        theta = np.arctan2(-up[1], -up[0]) - np.arctan2(hull[:, 1], hull[:, 0])
        snapped = skinning.rotation_matrices(theta[:, None], 2) if len(hull) else np.zeros((0, 2, 2))
    candidates = np.concatenate([identity, snapped, sampled])
    values = evaluate(candidates)
    before = float(values[0])  # the input orientation is candidate 0
    order = np.argsort(values, kind="stable")
    best_R, best_value = candidates[order[0]], float(values[order[0]])

    if refine > 0 and refine_evaluations > 0:
        import nlopt

        tilt_axes = _tilt_axes(up) if dim == 3 else None

        def local_rotation(params: np.ndarray, R0: np.ndarray) -> np.ndarray:
            if dim == 2:
                return skinning.rotation_matrices(np.asarray(params)[None, :], 2)[0] @ R0
            return _axis_angle(tilt_axes[0], params[0]) @ _axis_angle(tilt_axes[1], params[1]) @ R0

        step = np.radians(10.0)
        for index in order[:refine]:
            R0, start = candidates[index], float(values[index])
            n_params = 1 if dim == 2 else 2
            optimizer = nlopt.opt(nlopt.LN_BOBYQA, n_params)
            optimizer.set_lower_bounds(np.full(n_params, -np.pi / 2))
            optimizer.set_upper_bounds(np.full(n_params, np.pi / 2))
            optimizer.set_initial_step(step)
            optimizer.set_maxeval(refine_evaluations)
            optimizer.set_xtol_abs(1e-6)
            found = {"value": start, "R": R0}

            def objective(params, grad, R0=R0, found=found):
                R = local_rotation(params, R0)
                value = float(evaluate(R[None])[0])
                if value < found["value"]:
                    found["value"], found["R"] = value, R
                return value

            optimizer.set_min_objective(objective)
            try:
                optimizer.optimize(np.zeros(n_params))
            except (nlopt.RoundoffLimited, ValueError):  # keep the best point seen so far
                pass
            if found["value"] < best_value:
                best_R, best_value = found["R"], found["value"]

    angles = rotation_to_angles(best_R)
    # Report the rotation the angles reproduce, so R, angles and x agree
    # exactly, and its energy as evaluated through them.
    rotation = skinning.rotation_matrices(angles, dim)
    after = float(evaluate(rotation[None])[0])
    if after > before:  # round-off lifted a snapped facet off the plate: keep the input
        rotation, angles, after = np.eye(dim), np.zeros(len(angles)), before
    x = np.zeros(per)
    x[dim:] = angles
    return OrientationResult(
        rotation=rotation,
        angles=angles,
        center=rig.handles.centroids[0].copy(),
        energy_before=before,
        energy_after=after,
        evaluations=evaluations,
        parameters=x,
    )


def _tilt_axes(up: np.ndarray) -> np.ndarray:
    """(2, 3) orthonormal horizontal axes (perpendicular to up)."""
    helper = np.eye(3)[np.argmin(np.abs(up))]
    e1 = np.cross(up, helper)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(up, e1)])


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` about the unit ``axis`` (Rodrigues)."""
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
