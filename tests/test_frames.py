"""Frames of the build direction (framework.geometry.frames), against scipy's rotations as the reference."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from supportless.framework.geometry.frames import axis_angle, plane_basis, rotation_to_z_up, to_z_up

Z = np.array([0.0, 0.0, 1.0])


def unit_vectors(count: int, seed: int = 0) -> np.ndarray:
    ups = np.random.default_rng(seed).normal(size=(count, 3))
    return ups / np.linalg.norm(ups, axis=1, keepdims=True)


AXES = [Z, -Z, np.array([1.0, 0, 0]), np.array([0, -1.0, 0]), *unit_vectors(8)]


@pytest.mark.parametrize("up", AXES, ids=lambda up: np.array2string(up, precision=2))
def test_plane_basis_is_an_orthonormal_right_handed_frame_of_the_plane(up):
    basis = plane_basis(up)
    assert basis.shape == (2, 3)
    np.testing.assert_allclose(basis @ basis.T, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(basis @ up, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.cross(basis[0], basis[1]), up, atol=1e-12)


def test_plane_basis_in_2d_is_the_clockwise_normal():
    for angle in np.linspace(0, 2 * np.pi, 7):
        up = np.array([np.cos(angle), np.sin(angle)])
        (row,) = plane_basis(up)
        assert row @ up == pytest.approx(0.0, abs=1e-12) and np.linalg.norm(row) == pytest.approx(1.0)
        assert up[0] * row[1] - up[1] * row[0] < 0  # row is up turned clockwise


@pytest.mark.parametrize("up", AXES, ids=lambda up: np.array2string(up, precision=2))
def test_rotation_to_z_up_is_scipys_smallest_rotation(up):
    R = rotation_to_z_up(3.0 * up)  # any length
    np.testing.assert_allclose(R @ up, Z, atol=1e-12)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    if up @ Z > -1 + 1e-9:  # the smallest rotation is unique unless up = -z
        with np.errstate(all="ignore"):
            reference, _ = Rotation.align_vectors([Z], [up])
        np.testing.assert_allclose(R, reference.as_matrix(), atol=1e-9)
    points = unit_vectors(5, seed=1)
    np.testing.assert_allclose(to_z_up(points, up), points @ R.T)


def test_axis_angle_is_scipys_rotation_vector():
    for axis, angle in zip(unit_vectors(6, seed=2), np.linspace(-3.0, 3.0, 6)):
        np.testing.assert_allclose(axis_angle(axis, angle), Rotation.from_rotvec(angle * axis).as_matrix(), atol=1e-12)
