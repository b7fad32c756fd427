"""Frames of the build direction: the plane normal to it, and the rotation that turns it to +z.

The outcome metrics cast columns along the build direction over a grid in
the plane normal to it; the orientation search tilts about two axes of that
plane; the slicer and the renders see the part with the build direction as
+z. Each of these asks the same two questions, answered once here.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plane_basis", "axis_angle", "rotation_to_z_up", "to_z_up"]


def plane_basis(up: np.ndarray) -> np.ndarray:
    """(d-1, d) orthonormal rows spanning the plane normal to the unit vector ``up`` (d = 2 or 3).

    In 3D the rows (e1, e2) are right-handed with ``up``: e1 x e2 = up.
    """
    up = np.asarray(up, dtype=float)
    if len(up) == 2:
        return np.array([[up[1], -up[0]]])
    helper = np.eye(3)[np.argmin(np.abs(up))]
    e1 = np.cross(up, helper)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(up, e1)])


def _rodrigues(axis: np.ndarray, sin: float, cos: float) -> np.ndarray:
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + sin * K + (1 - cos) * K @ K


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` (radians) about the unit ``axis`` (Rodrigues' formula)."""
    return _rodrigues(np.asarray(axis, dtype=float), np.sin(angle), np.cos(angle))


def rotation_to_z_up(up: np.ndarray) -> np.ndarray:
    """(3, 3) the smallest rotation R with R @ up/|up| = +z (a half turn about x when up is -z)."""
    up = np.asarray(up, dtype=float)
    up = up / np.linalg.norm(up)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(up, z)
    s, c = np.linalg.norm(axis), float(up @ z)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    return _rodrigues(axis / s, s, c)


def to_z_up(vertices: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(n, 3) points rotated so that ``up`` becomes +z (see :func:`rotation_to_z_up`)."""
    return np.asarray(vertices) @ rotation_to_z_up(up).T
