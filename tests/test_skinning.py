"""V' = M T against the per-vertex sum of METHOD section 4, and its identities."""

import igl
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from supportless.framework.rigging import skinning


@pytest.fixture(params=[2, 3])
def rig_data(request):
    dim = request.param
    rng = np.random.default_rng(dim)
    n, m = 40, 5
    V = rng.normal(size=(n, dim))
    W = rng.random((n, m))
    W /= W.sum(1, keepdims=True)
    centroids = rng.normal(size=(m, dim))
    return dim, V, W, centroids, rng


def per_vertex_sum(V, W, centroids, x, dim):
    """v'_i = sum_j w_ij (R_j (v_i - c_j) + c_j + t_j), written out per vertex."""
    per = skinning.dofs_per_handle(dim)
    out = np.zeros_like(V)
    for i in range(len(V)):
        for j in range(W.shape[1]):
            t = x[j * per : j * per + dim]
            angles = x[j * per + dim : (j + 1) * per]
            if dim == 3:
                R = Rotation.from_euler("xyz", angles).as_matrix()
            else:
                c, s = np.cos(angles[0]), np.sin(angles[0])
                R = np.array([[c, -s], [s, c]])
            out[i] += W[i, j] * (R @ (V[i] - centroids[j]) + centroids[j] + t)
    return out


def test_stacked_lbs_equals_per_vertex_sum(rig_data):
    dim, V, W, centroids, rng = rig_data
    M = skinning.lbs_matrix(V, W)
    X = rng.normal(size=(3, W.shape[1] * skinning.dofs_per_handle(dim)))
    batch = skinning.deform(M, skinning.transforms(X, centroids))
    for p in range(3):
        np.testing.assert_allclose(batch[p], per_vertex_sum(V, W, centroids, X[p], dim), atol=1e-12)


def test_lbs_matrix_matches_libigl(rig_data):
    dim, V, W, *_ = rig_data
    np.testing.assert_allclose(skinning.lbs_matrix(V, W), igl.lbs_matrix(V, W), atol=1e-14)


def test_rest_pose_reproduces_vertices_exactly(rig_data):
    dim, V, W, centroids, _ = rig_data
    M = skinning.lbs_matrix(V, W)
    X = np.zeros((1, W.shape[1] * skinning.dofs_per_handle(dim)))
    # Exact up to the round-off of summing weights that add up to one.
    np.testing.assert_allclose(skinning.deform(M, skinning.transforms(X, centroids))[0], V, rtol=0, atol=1e-13 * np.abs(V).max())


def test_same_translation_translates_shape(rig_data):
    dim, V, W, centroids, rng = rig_data
    per = skinning.dofs_per_handle(dim)
    t = rng.normal(size=dim)
    x = np.zeros(W.shape[1] * per)
    for j in range(W.shape[1]):
        x[j * per : j * per + dim] = t
    out = skinning.deform(skinning.lbs_matrix(V, W), skinning.transforms(x, centroids))[0]
    np.testing.assert_allclose(out, V + t, atol=1e-12)


def test_rotation_keeps_handle_centroid_fixed(rig_data):
    dim, V, W, centroids, rng = rig_data
    per = skinning.dofs_per_handle(dim)
    x = np.zeros(W.shape[1] * per)
    x[dim:per] = rng.normal(size=per - dim)  # rotate handle 0 only
    T = skinning.transforms(x, centroids)[0]
    T0 = T[: dim + 1]  # T_0^T
    moved = np.append(centroids[0], 1.0) @ T0
    np.testing.assert_allclose(moved, centroids[0], atol=1e-12)


def test_euler_convention_is_extrinsic_xyz():
    angles = np.array([0.3, -0.7, 1.1])
    np.testing.assert_allclose(
        skinning.rotation_matrices(angles, 3), Rotation.from_euler("xyz", angles).as_matrix(), atol=1e-14
    )


def test_parameter_bounds_layout():
    lower, upper = skinning.parameter_bounds(2, 3, max_angle=0.5, max_translation=0.1, diagonal=10.0)
    np.testing.assert_allclose(upper, [1, 1, 1, 0.5, 0.5, 0.5] * 2)
    np.testing.assert_allclose(lower, -upper)
    lower2, upper2 = skinning.parameter_bounds(3, 2, max_angle=0.2, max_translation=0.05, diagonal=4.0)
    np.testing.assert_allclose(upper2, [0.2, 0.2, 0.2] * 3)


def test_wrong_parameter_count_is_an_error():
    with pytest.raises(ValueError, match="expected 12 parameters"):
        skinning.transforms(np.zeros(5), np.zeros((2, 3)))
