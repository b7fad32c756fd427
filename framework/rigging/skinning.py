"""Linear blend skinning: V' = M T for a whole batch of parameter vectors.

Parameter layout (x has m (d + r) entries, x = 0 is the rest pose): handle j
owns ``x[j*(d+r) : (j+1)*(d+r)]``, first its translation t_j (d numbers, in the
mesh's length unit), then its rotation (r = 3 Euler angles in 3D, r = 1 angle
in 2D, radians).

Euler convention (3D): extrinsic rotations about the fixed world axes x, then
y, then z, i.e. ``R = Rz(gamma) @ Ry(beta) @ Rx(alpha)`` for angles
``(alpha, beta, gamma)``; the same as scipy's ``Rotation.from_euler("xyz", ...)``.

Each handle rotates about its own pivot c_j (METHOD section 3: its centroid;
or, for a bone, the joint it hangs from, :mod:`framework.rigging.pivots`):
``A_j(v) = R_j (v - c_j) + c_j + t_j``, so ``T_j = [R_j | c_j + t_j - R_j c_j]``.
With ``chain`` (``handles.pivot=chain``) a bone's A_j is then composed with its
parent's world transform (:func:`transforms`).
"""

from __future__ import annotations

import numpy as np
from numba import carray, njit, prange

from ..plumbing.scratch import stack_doubles


def rotation_dofs(dim: int) -> int:
    """Number of rotation parameters per handle: 3 in 3D, 1 in 2D."""
    if dim not in (2, 3):
        raise ValueError(f"dimension must be 2 or 3, got {dim}")
    return 3 if dim == 3 else 1


def dofs_per_handle(dim: int) -> int:
    return dim + rotation_dofs(dim)


def lbs_matrix(vertices: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The LBS matrix M, ``M[i, j*(d+1)+k] = w_ij [v_i; 1]_k``.

    Parameters
    ----------
    vertices : (n, d) array
    weights : (n, m) array

    Returns
    -------
    M : (n, (d+1) m) array
    """
    vertices = np.asarray(vertices, dtype=float)
    weights = np.asarray(weights, dtype=float)
    homogeneous = np.hstack([vertices, np.ones((len(vertices), 1))])
    n, m = weights.shape
    return (weights[:, :, None] * homogeneous[:, None, :]).reshape(n, m * homogeneous.shape[1])


def rotation_matrices(angles: np.ndarray, dim: int) -> np.ndarray:
    """Rotation matrices for a batch of angle vectors.

    Parameters
    ----------
    angles : (..., r) array, r = 3 (3D, extrinsic xyz) or 1 (2D)

    Returns
    -------
    R : (..., d, d) array
    """
    angles = np.asarray(angles, dtype=float)
    if dim == 2:
        c, s = np.cos(angles[..., 0]), np.sin(angles[..., 0])
        R = np.empty(angles.shape[:-1] + (2, 2))
        R[..., 0, 0], R[..., 0, 1] = c, -s
        R[..., 1, 0], R[..., 1, 1] = s, c
        return R
    ca, sa = np.cos(angles[..., 0]), np.sin(angles[..., 0])
    cb, sb = np.cos(angles[..., 1]), np.sin(angles[..., 1])
    cg, sg = np.cos(angles[..., 2]), np.sin(angles[..., 2])
    R = np.empty(angles.shape[:-1] + (3, 3))
    # Rz(g) @ Ry(b) @ Rx(a), written out.
    R[..., 0, 0] = cg * cb
    R[..., 0, 1] = cg * sb * sa - sg * ca
    R[..., 0, 2] = cg * sb * ca + sg * sa
    R[..., 1, 0] = sg * cb
    R[..., 1, 1] = sg * sb * sa + cg * ca
    R[..., 1, 2] = sg * sb * ca - cg * sa
    R[..., 2, 0] = -sb
    R[..., 2, 1] = cb * sa
    R[..., 2, 2] = cb * ca
    return R


def transforms(X: np.ndarray, pivots: np.ndarray, chain: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Stacked transposed handle transforms for a batch of parameter vectors.

    Parameters
    ----------
    X : (P, m (d + r)) or (m (d + r),) array of parameters
    pivots : (m, d) array, the handles' centres of rotation (``EnergyContext.rotation_centres``)
    chain : optional ``(parents, order)`` (:func:`framework.rigging.pivots.joint_parents`):
        each handle's own transform L_j is then carried by its parent's,
        ``A_j = A_parent(j) o L_j`` (forward kinematics), composed in ``order``
        (parents first); None: every handle moves on its own

    Returns
    -------
    T : (P, (d+1) m, d) array with ``T[p, j*(d+1):(j+1)*(d+1)] = T_j^T``
    """
    pivots = np.asarray(pivots, dtype=float)
    m, dim = pivots.shape
    per = dofs_per_handle(dim)
    X = np.atleast_2d(np.asarray(X, dtype=float))
    if X.shape[1] != m * per:
        raise ValueError(f"expected {m * per} parameters for {m} handles in {dim}D, got {X.shape[1]}")
    P = X.shape[0]
    params = X.reshape(P, m, per)
    translation = params[:, :, :dim]
    R = rotation_matrices(params[:, :, dim:], dim)  # (P, m, d, d)
    offset = pivots[None] + translation - np.einsum("pjab,jb->pja", R, pivots)
    if chain is not None:
        parents, order = chain
        for j in order:  # parents first: R[:, p], offset[:, p] are already the parent's world transform
            p = parents[j]
            if p >= 0:
                offset[:, j] = np.einsum("pab,pb->pa", R[:, p], offset[:, j]) + offset[:, p]
                R[:, j] = R[:, p] @ R[:, j]
    T = np.empty((P, m, dim + 1, dim))
    T[:, :, :dim, :] = np.swapaxes(R, -1, -2)
    T[:, :, dim, :] = offset
    return T.reshape(P, m * (dim + 1), dim)


def deform(M: np.ndarray, T: np.ndarray) -> np.ndarray:
    """V' = M T for every transform stack of the batch.

    Parameters
    ----------
    M : (n, (d+1) m) array
    T : (P, (d+1) m, d) array

    Returns
    -------
    V' : (P, n, d) C-contiguous array (what the compiled kernels downstream read),
    ``np.matmul(M, T)`` to rounding (the compiled kernel sums in another order)
    """
    if (
        np.ndim(M) != 2
        or np.ndim(T) != 3
        or np.result_type(M, T) != np.float64
        or np.shape(M)[1] != np.shape(T)[1]
    ):
        # Anything else (a float32 pair, an unbatched T, a shape mismatch) keeps
        # matmul's own result type, broadcasting and errors.
        return np.matmul(M, T)
    M = np.ascontiguousarray(M, dtype=np.float64)
    T = np.ascontiguousarray(T, dtype=np.float64)
    out = np.empty((T.shape[0], M.shape[0], T.shape[2]))
    if T.shape[2] == 3 and M.shape[1] % 4 == 0:
        _deform_3d(M, T, out)
    else:
        _deform_any(M, T, out)
    return out


#: Vertices per block of the skinning kernels: the block's transposed rows of M
#: (44 x 64 doubles for 11 handles, 22 KiB) stay in L1 while every shape of the
#: batch is skinned from them.
_BLOCK = 64

#: The three coordinate accumulators of a block, on the kernel's stack (no
#: run-time overlap check against M's rows each time the inner loop starts).
_coordinate_scratch = stack_doubles(3 * _BLOCK)


@njit(cache=True, inline="always")
def _transposed_block(M, start, count):
    """(K, _BLOCK) rows start .. start + count of M transposed, zero past count
    (so the skinning loops run over a whole block)."""
    K = M.shape[1]
    Mt = np.zeros((K, _BLOCK))
    for i in range(count):
        for c in range(K):
            Mt[c, i] = M[start + i, c]
    return Mt


@njit(parallel=True, fastmath=True, cache=True)
def _deform_3d(M, T, out):
    """``out[p] = M @ T[p]`` for d = 3, handle by handle (4 rows of M at a time).

    ``prange`` runs over blocks of vertices; each block copies its rows of M
    transposed once (so the inner loop runs over contiguous vertices and
    vectorises) and skins every shape of the batch from that copy, accumulating
    the three coordinates in small buffers before interleaving them into ``out``.
    """
    n, K = M.shape
    P = T.shape[0]
    blocks = (n + _BLOCK - 1) // _BLOCK
    for b in prange(blocks):
        start = b * _BLOCK
        count = min(_BLOCK, n - start)
        Mt = _transposed_block(M, start, count)
        xyz = carray(_coordinate_scratch(), (3, _BLOCK))
        x, y, z = xyz[0], xyz[1], xyz[2]
        for p in range(P):
            x[:] = 0.0
            y[:] = 0.0
            z[:] = 0.0
            for c in range(0, K, 4):
                a0, a1, a2 = T[p, c, 0], T[p, c, 1], T[p, c, 2]
                b0, b1, b2 = T[p, c + 1, 0], T[p, c + 1, 1], T[p, c + 1, 2]
                c0, c1, c2 = T[p, c + 2, 0], T[p, c + 2, 1], T[p, c + 2, 2]
                d0, d1, d2 = T[p, c + 3, 0], T[p, c + 3, 1], T[p, c + 3, 2]
                m0, m1, m2, m3 = Mt[c], Mt[c + 1], Mt[c + 2], Mt[c + 3]
                for i in range(_BLOCK):
                    x[i] += m0[i] * a0 + m1[i] * b0 + m2[i] * c0 + m3[i] * d0
                    y[i] += m0[i] * a1 + m1[i] * b1 + m2[i] * c1 + m3[i] * d1
                    z[i] += m0[i] * a2 + m1[i] * b2 + m2[i] * c2 + m3[i] * d2
            for i in range(count):
                out[p, start + i, 0] = x[i]
                out[p, start + i, 1] = y[i]
                out[p, start + i, 2] = z[i]


@njit(parallel=True, fastmath=True, cache=True)
def _deform_any(M, T, out):
    """``out[p] = M @ T[p]`` for any d (2D, or an M whose width is no multiple of 4)."""
    n, K = M.shape
    P, d = T.shape[0], T.shape[2]
    blocks = (n + _BLOCK - 1) // _BLOCK
    for b in prange(blocks):
        start = b * _BLOCK
        count = min(_BLOCK, n - start)
        Mt = _transposed_block(M, start, count)
        acc = np.empty((d, _BLOCK))
        for p in range(P):
            acc[:] = 0.0
            for c in range(K):
                row = Mt[c]
                for k in range(d):
                    t = T[p, c, k]
                    line = acc[k]
                    for i in range(_BLOCK):
                        line[i] += row[i] * t
            for i in range(count):
                for k in range(d):
                    out[p, start + i, k] = acc[k, i]


DEFAULT_MAX_ANGLE_DEG = 15.0
"""Handle rotations within +-15 degrees when no bounds are configured."""
DEFAULT_MAX_TRANSLATION = 0.05
"""Handle translations within +-0.05 x the bounding-box diagonal when no bounds are configured."""


def parameter_bounds(
    num_handles: int,
    dim: int,
    *,
    max_angle: float,
    max_translation: float,
    diagonal: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Box bounds for x: angles within +-max_angle (radians), translations
    within +-max_translation * diagonal.

    Returns
    -------
    lower, upper : (m (d + r),) arrays
    """
    if max_angle < 0 or max_translation < 0:
        raise ValueError("bounds must be non-negative")
    per_handle = np.concatenate(
        [np.full(dim, max_translation * diagonal), np.full(rotation_dofs(dim), max_angle)]
    )
    upper = np.tile(per_handle, num_handles)
    return -upper, upper
