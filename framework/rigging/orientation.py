"""Rigid turns of a shape: the one-handle rig, rotations and their angles, and the turned rig.

The orientation baseline turns the whole shape rigidly and deforms nothing
(what Tweaker-style tools do); its search is an optimizer
(:mod:`optimizers.orientation`). This module holds the geometry it and the
app share.

A rigid rotation is a rig with ONE handle at the centroid and all weights 1;
its parameters are ``x = [t, angles]`` (translation, then extrinsic xyz
Euler angles in 3D or one angle in 2D; see :mod:`framework.rigging.skinning`). The
translation never matters (the plate follows the lowest point), so it is 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import MeshError
from .handles import Handles
from .rig import Rig
from ..geometry.solid import Solid

__all__ = [
    "OrientationResult",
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
    """Angles of rotation matrices in :mod:`framework.rigging.skinning`'s convention.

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
    result : OrientationResult of the orientation search (:mod:`optimizers.orientation`) on this rig's shape
    """
    solid = rig.solid
    turned = Solid(result.apply(solid.vertices), solid.elements, solid.boundary)
    handles = Handles(result.apply(rig.handles.starts), result.apply(rig.handles.ends))
    return Rig(turned, handles, rig.weights)

