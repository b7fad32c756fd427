"""Reduced ARAP: zero on rigid motions, exact against a per-element brute force."""

from __future__ import annotations

import numpy as np
import pytest

from supportless.energies.arap import ArapEnergy, cluster_elements, max_rotation_trace
from supportless.framework.problems.energy import DeformationBatch
from supportless.framework.errors import ConfigError
from supportless.framework.rigging.skinning import deform, transforms
from solids import box_union, make_context, rigid_parameters


def bar_context(dim: int, scale: float = 1.0):
    """A bar 4 x 1 (x 1) with three handles along it."""
    if dim == 3:
        solid = box_union([((0, 0, 0), (4 * scale, scale, scale))], refine=0.5 * scale)
        points = np.array([(0.5, 0.5, 0.5), (2, 0.5, 0.5), (3.5, 0.5, 0.5)]) * scale
    else:
        solid = box_union([((0, 0), (4 * scale, scale))], refine=0.25 * scale)
        points = np.array([(0.5, 0.5), (2, 0.5), (3.5, 0.5)]) * scale
    return make_context(solid, points)


def random_deformations(context, count, rng, amplitude=0.3):
    x = rng.uniform(-amplitude, amplitude, size=(count, context.rig.num_parameters))
    return x


def brute_force_arap(context, x: np.ndarray) -> float:
    """Per-element loop: deformation gradient F, optimal rotation by SVD (polar
    factor, last singular vector flipped when det < 0), 1/2 vol |F - R|^2,
    summed and divided by the rest term d * volume / 2.

    Shares nothing with the reduced matrices (no cotangent weights: for linear
    elements the cotangent energy of an affine map equals vol |F - R|^2)."""
    solid = context.rig.solid
    T = transforms(x[None], context.rig.handles.centroids)
    deformed = deform(context.rig.lbs, T)[0]
    dim = solid.dim
    total = 0.0
    volume = 0.0
    for element in solid.elements:
        rest = (solid.vertices[element[1:]] - solid.vertices[element[0]]).T  # columns: edges
        now = (deformed[element[1:]] - deformed[element[0]]).T
        F = now @ np.linalg.inv(rest)
        U, _, Vt = np.linalg.svd(F)
        flip = np.eye(dim)
        flip[-1, -1] = np.sign(np.linalg.det(U @ Vt))
        R = U @ flip @ Vt
        vol = abs(np.linalg.det(rest)) / (6.0 if dim == 3 else 2.0)
        total += 0.5 * vol * np.sum((F - R) ** 2)
        volume += vol
    return total / (0.5 * dim * volume)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("clusters", [None, 64, 3])
def test_zero_at_rest_and_under_rigid_motions(dim, clusters):
    context = bar_context(dim)
    energy = ArapEnergy(context, clusters=clusters)
    rng = np.random.default_rng(7)
    rows = [np.zeros(context.rig.num_parameters)]
    for _ in range(5):
        angles = rng.uniform(-np.pi, np.pi, size=3 if dim == 3 else 1)
        rows.append(rigid_parameters(context.rig.handles.centroids, angles, rng.normal(size=dim) * 3))
    values = energy(DeformationBatch(context, np.array(rows)))
    # Normalised by the rest term, so this is a relative tolerance.
    assert np.all(np.abs(values) < 1e-9), values


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("clusters", [None, 64, 3])
def test_value_before_the_clamp_is_zero_under_rigid_motions(dim, clusters):
    """The energy is clamped at 0, so a rest term that is too small (the quadratic
    minus the rotations plus too little) still reads 0 at a rigid motion: check
    the value before the clamp, relative to a bending's."""
    context = bar_context(dim)
    energy = ArapEnergy(context, clusters=clusters)
    rng = np.random.default_rng(17)
    rows = [np.zeros(context.rig.num_parameters)]
    for _ in range(4):
        angles = rng.uniform(-np.pi, np.pi, size=3 if dim == 3 else 1)
        rows.append(rigid_parameters(context.rig.handles.centroids, angles, rng.normal(size=dim) * 3))
    batch = DeformationBatch(context, np.array(rows))
    assert np.all(np.abs(energy.unclamped(batch)) < 1e-9), energy.unclamped(batch)
    # Away from rigid motions the clamp does nothing.
    bent = DeformationBatch(context, random_deformations(context, 3, rng))
    np.testing.assert_array_equal(energy(bent), energy.unclamped(bent))
    assert np.all(energy(bent) > 1e-4)


def brute_force_clustered_arap(context, x: np.ndarray, labels: np.ndarray) -> float:
    """One rotation per cluster by brute force: per element F and vol; the cluster's
    rotation minimises sum_e vol_e |F_e - R|^2, i.e. it is the polar factor of
    sum_e vol_e F_e (last singular vector flipped when det < 0); the energy is
    sum_e 1/2 vol_e |F_e - R_g(e)|^2 over the rest term d * volume / 2."""
    solid = context.rig.solid
    dim = solid.dim
    deformed = deform(context.rig.lbs, transforms(x[None], context.rig.handles.centroids))[0]
    gradients, volumes = [], []
    for element in solid.elements:
        rest = (solid.vertices[element[1:]] - solid.vertices[element[0]]).T
        now = (deformed[element[1:]] - deformed[element[0]]).T
        gradients.append(now @ np.linalg.inv(rest))
        volumes.append(abs(np.linalg.det(rest)) / (6.0 if dim == 3 else 2.0))
    gradients, volumes = np.array(gradients), np.array(volumes)
    total = 0.0
    for g in np.unique(labels):
        members = labels == g
        U, _, Vt = np.linalg.svd(np.einsum("e,eij->ij", volumes[members], gradients[members]))
        flip = np.eye(dim)
        flip[-1, -1] = np.sign(np.linalg.det(U @ Vt))
        R = U @ flip @ Vt
        total += 0.5 * np.sum(volumes[members] * np.sum((gradients[members] - R) ** 2, axis=(1, 2)))
    return total / (0.5 * dim * volumes.sum())


@pytest.mark.parametrize("dim", [2, 3])
def test_default_clusters_equal_a_per_cluster_brute_force(dim):
    """The default (64 rotation clusters) exactly, not only bounded by the per-element case."""
    context = bar_context(dim)
    energy = ArapEnergy(context)  # the default number of clusters
    assert len(context.rig.solid.elements) > 64 and 32 < energy.num_clusters <= 64
    X = random_deformations(context, 3, np.random.default_rng(23))
    values = energy(DeformationBatch(context, X))
    reference = np.array([brute_force_clustered_arap(context, x, energy.labels) for x in X])
    assert np.all(reference > 1e-4)
    np.testing.assert_allclose(values, reference, rtol=1e-9)
    # The same brute force with one cluster per element is the per-element reference.
    elements = np.arange(len(context.rig.solid.elements))
    assert brute_force_clustered_arap(context, X[0], elements) == pytest.approx(brute_force_arap(context, X[0]), rel=1e-12)


@pytest.mark.parametrize("dim", [2, 3])
def test_positive_for_a_bending(dim):
    context = bar_context(dim)
    x = np.zeros(context.rig.num_parameters)
    per = len(x) // 3
    x[per - 1] = 0.4  # rotate the first handle only: the bar bends
    x[-1] = -0.4
    value = ArapEnergy(context)(DeformationBatch(context, x))[0]
    assert value > 1e-3


@pytest.mark.parametrize("dim", [2, 3])
def test_one_rotation_per_element_equals_brute_force(dim):
    context = bar_context(dim)
    energy = ArapEnergy(context, clusters="elements")
    assert energy.num_clusters == len(context.rig.solid.elements)
    rng = np.random.default_rng(3)
    X = random_deformations(context, 4, rng)
    values = energy(DeformationBatch(context, X))
    reference = np.array([brute_force_arap(context, x) for x in X])
    assert np.all(reference > 1e-4)
    np.testing.assert_allclose(values, reference, rtol=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("clusters", [1, 5, 40])
def test_clusters_never_below_the_per_element_reference(dim, clusters):
    context = bar_context(dim)
    rng = np.random.default_rng(11)
    X = random_deformations(context, 6, rng)
    batch = DeformationBatch(context, X)
    reference = ArapEnergy(context, clusters=None)(batch)
    clustered = ArapEnergy(context, clusters=clusters)(batch)
    assert np.all(clustered >= reference * (1 - 1e-12))
    # Fewer rotations can only raise the minimum; one rotation for the whole
    # bar is strictly worse for a bending.
    if clusters == 1:
        assert np.all(clustered > reference)


def test_normalisation_makes_it_scale_invariant():
    small, large = bar_context(3, 1.0), bar_context(3, 10.0)
    rng = np.random.default_rng(5)
    x = random_deformations(small, 1, rng)[0]
    per = 6
    x_large = x.copy().reshape(-1, per)
    x_large[:, :3] *= 10.0  # translations scale with the mesh, angles do not
    e_small = ArapEnergy(small, clusters=None)(DeformationBatch(small, x))
    e_large = ArapEnergy(large, clusters=None)(DeformationBatch(large, x_large.ravel()))
    np.testing.assert_allclose(e_small, e_large, rtol=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
def test_max_rotation_trace_matches_singular_values(dim):
    rng = np.random.default_rng(0)
    S = rng.normal(size=(500, dim, dim))
    S[:5] = np.eye(dim)  # repeated singular values
    S[5:10] = -np.eye(dim) if dim == 3 else S[5:10]  # det < 0
    sigma = np.linalg.svd(S, compute_uv=False)
    expected = sigma[:, :-1].sum(axis=1) + np.sign(np.linalg.det(S)) * sigma[:, -1]
    np.testing.assert_allclose(max_rotation_trace(S), expected, rtol=1e-12, atol=1e-12)


def test_rejects_bad_cluster_count():
    context = bar_context(2)
    with pytest.raises(ConfigError, match="clusters"):
        ArapEnergy(context, clusters=0)


def test_clusters_are_deterministic_and_group_similar_weights():
    context = bar_context(3)
    W, elements = context.rig.weights, context.rig.solid.elements
    labels = cluster_elements(W, elements, 8, seed=3)
    np.testing.assert_array_equal(labels, cluster_elements(W, elements, 8, seed=3))
    assert labels.shape == (len(elements),)
    assert set(np.unique(labels)) == set(range(labels.max() + 1)) and labels.max() < 8
    np.testing.assert_array_equal(cluster_elements(W, elements, None), np.arange(len(elements)))
    # Elements of one cluster have closer mean weights than the whole mesh.
    features = W[elements].mean(axis=1)
    spread = np.mean([features[labels == g].std(axis=0).sum() for g in range(labels.max() + 1)])
    assert spread < 0.5 * features.std(axis=0).sum()
