"""As-rigid-as-possible energy, reduced to the skinning subspace (METHOD section 5).

For deformed vertices V' = M T and rest vertices V,

    E(V') = min_R 1/2 sum_e sum_{(i,j) in e} c_ij |(v'_i - v'_j) - R_g(e) (v_i - v_j)|^2

with c_ij the per-element cotangent weights (``igl.cotmatrix_entries``) and
one rotation per cluster g of elements. Expanding the square,

    E = 1/2 tr(T^T L~ T) - sum_g max_R tr(R S_g) + 1/2 sum c_ij |v_i - v_j|^2,

where L~ = M^T (D^T C D) M, D is the per-element edge difference operator and
C = diag(c), so D^T C D = -igl.cotmatrix (positive semidefinite), and
S_g = A_g T with A_g = E_g^T C_g D_g M (E_g: rest edge vectors of cluster g).
The maximum over rotations is sigma_1 + sigma_2 + sign(det S_g) sigma_3
(sigma_1 + sign(det S_g) sigma_2 in 2D): the optimal rotation itself is never
needed. Everything but the small (k d, (d+1) m) matrix product and k d x d
singular-value problems per deformation is precomputed, so an evaluation costs
the same for any number of elements.

Each element deforms affinely (F = deformation gradient), and its term equals
1/2 vol |F - R|_F^2 >= 0, so E >= 0 even where some cotangent weights are
negative; E = 0 at rest and under any rigid motion of the whole shape.

Normalisation: E is divided by the rest term 1/2 sum c_ij |v_i - v_j|^2
(= d * volume / 2), so the value is dimensionless and scale invariant:
it is the volume-weighted mean of |F - R|^2 / d.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp
from numba import njit, prange

import igl

from supportless.framework.problems.energy import DeformationBatch, EnergyContext
from supportless.framework.errors import ConfigError
from supportless.framework.geometry.quaternion import horn_top_eigen
from supportless.framework.registry import ENERGIES

# igl.cotmatrix_entries' column order: the element-local edges (i, j) it weighs.
_EDGES = {
    3: np.array([[1, 2], [2, 0], [0, 1]]),
    4: np.array([[1, 2], [2, 0], [0, 1], [3, 0], [3, 1], [3, 2]]),
}


def cluster_elements(weights: np.ndarray, elements: np.ndarray, clusters: int | None, seed: int = 0) -> np.ndarray:
    """Rotation cluster of each element: k-means on the elements' mean weight rows.

    Parameters
    ----------
    weights : (n, m) skinning weights
    elements : (e, d+1)
    clusters : requested number of clusters k, or None for one per element
    seed : k-means seed

    Returns
    -------
    labels : (e,) int array with values 0..k'-1 (k' <= k: empty clusters are dropped)
    """
    count = len(elements)
    if clusters is None or clusters >= count:
        return np.arange(count)
    from scipy.cluster.vq import kmeans2

    features = weights[elements].mean(axis=1)
    # Distinct feature rows cap k-means' useful k (else it warns about empty clusters).
    distinct = len(np.unique(np.round(features, 12), axis=0))
    k = max(1, min(int(clusters), distinct))
    with warnings.catch_warnings():
        # An emptied cluster is harmless: it is dropped by the relabelling below.
        warnings.simplefilter("ignore")
        _, labels = kmeans2(features, k, seed=np.random.default_rng(seed), minit="++", missing="warn")
    return np.unique(labels, return_inverse=True)[1].ravel()


@njit(cache=True)
def _jacobi_block(S, t):
    """max over rotations R of tr(R S[t]): the largest eigenvalue of Horn's
    symmetric 4 x 4 quaternion matrix (backward stable, no SVD), found by
    Jacobi sweeps (framework/geometry/quaternion.py)."""
    return horn_top_eigen(S[t])[0]


#: Newton steps on the characteristic quartic before a block falls back to Jacobi.
_NEWTON_STEPS = 16


@njit(parallel=True, cache=True)
def _max_rotation_trace_3d(S):
    """max over rotations R of tr(R S) for each 3 x 3 block: the largest root
    of the characteristic quartic of Horn's 4 x 4 matrix (Theobald's QCP), by
    Newton's method from an upper bound. A compiled, multi-threaded loop
    (prange) over the P k blocks, not a Python loop.

    Newton from above the largest root of a real-rooted polynomial falls to it
    monotonically and, for a simple root, quadratically: a few steps, against
    the Jacobi sweeps' hundreds of flops per block. A multiple largest root
    (e.g. S a reflection, sigma_2 = -sign(det S) sigma_3) converges only
    linearly; a block not converged after ``_NEWTON_STEPS`` steps is solved by
    the Jacobi sweeps (:func:`_jacobi_block`) instead, so every value is as
    accurate as the sweeps'.
    """
    n = S.shape[0]
    out = np.empty(n)
    for t in prange(n):
        sxx, sxy, sxz = S[t, 0, 0], S[t, 0, 1], S[t, 0, 2]
        syx, syy, syz = S[t, 1, 0], S[t, 1, 1], S[t, 1, 2]
        szx, szy, szz = S[t, 2, 0], S[t, 2, 1], S[t, 2, 2]
        sxx2, syy2, szz2 = sxx * sxx, syy * syy, szz * szz
        sxy2, syz2, sxz2 = sxy * sxy, syz * syz, sxz * sxz
        syx2, szy2, szx2 = syx * syx, szy * szy, szx * szx
        frobenius2 = sxx2 + syy2 + szz2 + sxy2 + syx2 + sxz2 + szx2 + syz2 + szy2
        if frobenius2 == 0.0:
            out[t] = 0.0
            continue
        # lambda^4 + c2 lambda^2 + c1 lambda + c0 (Horn's matrix is traceless):
        # c2 = -tr(N^2) / 2 = -2 |S|_F^2, c1 = -8 det S, c0 = det N.
        c2 = -2.0 * frobenius2
        c1 = 8.0 * (sxx * syz * szy + syy * szx * sxz + szz * sxy * syx - sxx * syy * szz - syz * szx * sxy - szy * syx * sxz)
        syzszymsyyszz2 = 2.0 * (syz * szy - syy * szz)
        sxx2syy2szz2syz2szy2 = syy2 + szz2 - sxx2 + syz2 + szy2
        sxy2sxz2syx2szx2 = sxy2 + sxz2 - syx2 - szx2
        sxzpszx, syzpszy, sxypsyx = sxz + szx, syz + szy, sxy + syx
        syzmszy, sxzmszx, sxymsyx = syz - szy, sxz - szx, sxy - syx
        sxxpsyy, sxxmsyy = sxx + syy, sxx - syy
        c0 = (
            sxy2sxz2syx2szx2 * sxy2sxz2syx2szx2
            + (sxx2syy2szz2syz2szy2 + syzszymsyyszz2) * (sxx2syy2szz2syz2szy2 - syzszymsyyszz2)
            + (-sxzpszx * syzmszy + sxymsyx * (sxxmsyy - szz)) * (-sxzmszx * syzpszy + sxymsyx * (sxxmsyy + szz))
            + (-sxzpszx * syzpszy - sxypsyx * (sxxpsyy - szz)) * (-sxzmszx * syzmszy - sxypsyx * (sxxpsyy + szz))
            + (sxypsyx * syzpszy + sxzpszx * (sxxmsyy + szz)) * (-sxymsyx * syzmszy + sxzpszx * (sxxpsyy + szz))
            + (sxypsyx * syzmszy + sxzmszx * (sxxmsyy - szz)) * (-sxymsyx * syzpszy + sxzmszx * (sxxpsyy - szz))
        )
        # sigma_1 + sigma_2 + sigma_3 <= sqrt(3) |S|_F (Cauchy-Schwarz): above every root.
        root = np.sqrt(3.0 * frobenius2)
        converged = False
        for _ in range(_NEWTON_STEPS):
            x2 = root * root
            b = (x2 + c2) * root
            a = b + c1
            slope = 2.0 * x2 * root + b + a
            if not slope > 0.0:
                break
            delta = (a * root + c0) / slope
            root -= delta
            if abs(delta) <= 1e-15 * abs(root):
                converged = True
                break
        out[t] = root if converged else _jacobi_block(S, t)
    return out


@njit(parallel=True, cache=True)
def _max_rotation_trace_jacobi(S):
    """The Jacobi sweeps on every block (the kernel :func:`_max_rotation_trace_3d`
    replaced, and its fallback), for the tests."""
    n = S.shape[0]
    out = np.empty(n)
    for t in prange(n):
        out[t] = _jacobi_block(S, t)
    return out


def max_rotation_trace(S: np.ndarray) -> np.ndarray:
    """max over rotations R of tr(R S), for a stack of d x d matrices.

    Equals sigma_1 + ... + sign(det S) sigma_d (singular values descending).

    Parameters
    ----------
    S : (..., d, d) array, d = 2 or 3

    Returns
    -------
    (...) array
    """
    S = np.asarray(S, dtype=float)
    if S.shape[-1] == 2:
        # R(theta) S has trace (s00 + s11) cos - (s01 - s10) sin: the amplitude.
        return np.hypot(S[..., 0, 0] + S[..., 1, 1], S[..., 0, 1] - S[..., 1, 0])
    flat = np.ascontiguousarray(S.reshape(-1, 3, 3))
    return _max_rotation_trace_3d(flat).reshape(S.shape[:-2])


@njit(parallel=True, fastmath=True, cache=True)
def _quadratic_and_covariances(L, C, T):
    """(P,) 1/2 tr(T^T L T) and (P, r, d) C T for every transform stack T (P, cols, d).

    One compiled pass per shape, parallel over the batch: the broadcast
    products (``L @ T``, ``C @ T``) are P small BLAS calls on one thread. Each
    shape's T is transposed first so the sums over the columns run over
    contiguous memory (and vectorise; ``fastmath`` lets them reassociate:
    the values agree with the products to rounding, tests/test_kernels.py).
    """
    P, cols, d = T.shape
    rows = C.shape[0]
    quadratic = np.empty(P)
    S = np.empty((P, rows, d))
    for p in prange(P):
        Tt = np.empty((d, cols))
        for j in range(cols):
            for a in range(d):
                Tt[a, j] = T[p, j, a]
        q = 0.0
        for a in range(d):
            column = Tt[a]
            for i in range(cols):
                total = 0.0
                for j in range(cols):
                    total += L[i, j] * column[j]
                q += column[i] * total
        quadratic[p] = 0.5 * q
        for r in range(rows):
            for a in range(d):
                column = Tt[a]
                total = 0.0
                for j in range(cols):
                    total += C[r, j] * column[j]
                S[p, r, a] = total
    return quadratic, S


@ENERGIES.register("arap", kind="distortion")
class ArapEnergy:
    """Reduced ARAP energy with rotation clusters, normalised by the rest term.

    Parameters
    ----------
    context : EnergyContext
    clusters : int, None or "elements"
        Number of rotation clusters k (k-means on the elements' mean weight
        rows, capped at the number of elements); None or "elements" gives one
        rotation per element (the exact, unreduced-rotation reference).
    seed : int, k-means seed
    normalize : bool, divide by the rest term (default True)

    Attributes
    ----------
    laplacian : ((d+1) m, (d+1) m) array, L~ = M^T (D^T C D) M
    covariance : (k d, (d+1) m) array, the stacked A_g (S_g = A_g T)
    rest_term : float, 1/2 sum c_ij |v_i - v_j|^2 (= d * volume / 2)
    labels : (e,) int array, each element's rotation cluster
    num_clusters : int, k

    Calling it on a batch returns (P,) values >= 0.
    """

    name = "arap"

    def __init__(self, context: EnergyContext, *, clusters: int | str | None = 64, seed: int = 0, normalize: bool = True):
        rig = context.rig
        solid = rig.solid
        dim = solid.dim
        if clusters == "elements":
            clusters = None
        if clusters is not None and (not isinstance(clusters, (int, np.integer)) or clusters < 1):
            raise ConfigError(
                f"arap clusters = {clusters!r} is not a positive integer",
                "set clusters to e.g. 64, or to 'elements' for one rotation per element",
            )
        V = solid.vertices
        elements = np.asarray(solid.elements, dtype=np.int64)
        count, corners = elements.shape
        local = _EDGES[corners]
        cot = igl.cotmatrix_entries(V if dim == 3 else np.hstack([V, np.zeros((len(V), 1))]), elements)
        # A zero-volume element has infinite cotangents but contributes
        # vol |F - R|^2 = 0: drop its weights rather than poison the sums.
        cot = np.where(np.isfinite(cot), cot, 0.0)
        heads = elements[:, local[:, 0]].ravel()
        tails = elements[:, local[:, 1]].ravel()
        c = cot.ravel()  # (e * edges,)
        rows = np.arange(c.size)
        D = sp.csr_matrix(
            (np.concatenate([np.ones(c.size), -np.ones(c.size)]), (np.tile(rows, 2), np.concatenate([heads, tails]))),
            shape=(c.size, len(V)),
        )
        M = rig.lbs
        # D^T C D = -igl.cotmatrix (positive semidefinite); L~ = M^T (D^T C D) M.
        stiffness = (D.T @ sp.diags(c) @ D).tocsr()
        self.laplacian = np.ascontiguousarray(M.T @ (stiffness @ M), dtype=np.float64)
        rest_edges = V[heads] - V[tails]
        self.labels = cluster_elements(rig.weights, elements, clusters, seed)
        edge_labels = np.repeat(self.labels, len(local))
        k = int(self.labels.max()) + 1
        # A_g = E_g^T C_g D_g M, stacked so that rows g*d + a give S_g[a, :] = (A T)[g*d + a].
        # Built through sparse (k d, n) factors: a dense (edges, d, cols) array
        # would not fit for big meshes.
        scatter_rows = edge_labels[:, None] * dim + np.arange(dim)[None, :]  # (edges, d)
        scatter = sp.csr_matrix(
            ((c[:, None] * rest_edges).ravel(), (scatter_rows.ravel(), np.repeat(rows, dim))),
            shape=(k * dim, c.size),
        )
        self.covariance = np.ascontiguousarray((scatter @ D) @ M, dtype=np.float64)
        self.num_clusters = k
        self.rest_term = 0.5 * float(np.sum(c * np.einsum("ij,ij->i", rest_edges, rest_edges)))
        self.scale = 1.0 / self.rest_term if normalize else 1.0
        self.dim = dim

    def unclamped(self, batch: DeformationBatch) -> np.ndarray:
        """(P,) the energy before the clamp at 0 in :meth:`__call__`.

        Exact arithmetic gives >= 0, and 0 under any rigid motion; tests check
        this value, because the clamp would hide a rest term that is too small.
        """
        T = np.ascontiguousarray(batch.transforms, dtype=np.float64)  # (P, cols, d)
        P = T.shape[0]
        quadratic, S = _quadratic_and_covariances(self.laplacian, self.covariance, T)
        S = S.reshape(P, self.num_clusters, self.dim, self.dim)
        rotated = max_rotation_trace(S).sum(axis=1)
        return (quadratic - rotated + self.rest_term) * self.scale

    def __call__(self, batch: DeformationBatch) -> np.ndarray:
        # Exact arithmetic gives energy >= 0; clamp the round-off of the cancellation.
        return np.maximum(self.unclamped(batch), 0.0)
