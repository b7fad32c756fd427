"""Horn's quaternion matrix: rotations that best align 3D point sets, without an SVD.

For a 3 x 3 matrix H, max over rotations R of tr(R H) is the largest eigenvalue
of a symmetric 4 x 4 matrix N(H) built from H's entries, and its unit
eigenvector is that rotation as a quaternion (Horn 1987). ARAP's per-cluster
rotation term (energies/arap.py: the value, where its quartic solver has a
multiple root) and the limits' Kabsch alignment (framework/problems/limit_kernels.py:
the rotation) both take N(H) and its top eigenpair from here.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def horn_matrix(H):
    """N(H), (4, 4) symmetric, for H (3, 3): its largest eigenvalue is
    max over rotations R of tr(R H)."""
    sxx, sxy, sxz = H[0, 0], H[0, 1], H[0, 2]
    syx, syy, syz = H[1, 0], H[1, 1], H[1, 2]
    szx, szy, szz = H[2, 0], H[2, 1], H[2, 2]
    N = np.empty((4, 4))
    N[0, 0] = sxx + syy + szz
    N[0, 1] = N[1, 0] = syz - szy
    N[0, 2] = N[2, 0] = szx - sxz
    N[0, 3] = N[3, 0] = sxy - syx
    N[1, 1] = sxx - syy - szz
    N[1, 2] = N[2, 1] = sxy + syx
    N[1, 3] = N[3, 1] = szx + sxz
    N[2, 2] = -sxx + syy - szz
    N[2, 3] = N[3, 2] = syz + szy
    N[3, 3] = -sxx - syy + szz
    return N


@njit(cache=True)
def horn_top_eigen(H):
    """(largest eigenvalue of N(H), its eigenvector (4,) as a quaternion w, x, y, z)
    by cyclic Jacobi sweeps: backward stable, no SVD. The eigenvalue is
    max over rotations R of tr(R H); the eigenvector is that R."""
    A = horn_matrix(H)
    E = np.eye(4)
    for sweep in range(50):
        off = 0.0
        scale = 0.0
        for p in range(4):
            scale += A[p, p] * A[p, p]
            for q in range(p + 1, 4):
                off += A[p, q] * A[p, q]
        if off <= 1e-36 * scale or off == 0.0:
            break
        for p in range(3):
            for q in range(p + 1, 4):
                apq = A[p, q]
                if apq == 0.0:
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * apq)
                if abs(theta) > 1e150:
                    t = 0.5 / theta
                else:
                    t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                    if theta < 0.0:
                        t = -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(4):
                    akp, akq = A[k, p], A[k, q]
                    A[k, p] = c * akp - s * akq
                    A[k, q] = s * akp + c * akq
                for k in range(4):
                    apk, aqk = A[p, k], A[q, k]
                    A[p, k] = c * apk - s * aqk
                    A[q, k] = s * apk + c * aqk
                for k in range(4):
                    ekp, ekq = E[k, p], E[k, q]
                    E[k, p] = c * ekp - s * ekq
                    E[k, q] = s * ekp + c * ekq
    best = 0
    for k in range(1, 4):
        if A[k, k] > A[best, best]:
            best = k
    return A[best, best], E[:, best].copy()
