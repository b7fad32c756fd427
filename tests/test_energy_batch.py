"""Every registered energy: a batch of P equals P separate calls; weighted sums."""

from __future__ import annotations

import numpy as np
import pytest

from supportless.framework.problems.energy import DeformationBatch, WeightedSum
from supportless.framework.registry import ENERGIES
from solids import box_union, make_context


def figure_context(dim: int):
    """An L-shaped solid with three handles: big random deformations fold it
    onto itself, so every term is non-zero somewhere in the batch."""
    if dim == 3:
        solid = box_union([((0, 0, 0), (3, 1, 1)), ((0, 0, 1), (1, 1, 3))], refine=0.5)
        points = [(2.5, 0.5, 0.5), (0.5, 0.5, 0.5), (0.5, 0.5, 2.5)]
    else:
        solid = box_union([((0, 0), (3, 1)), ((0, 1), (1, 3))], refine=0.25)
        points = [(2.5, 0.5), (0.5, 0.5), (0.5, 2.5)]
    return make_context(solid, points)


def random_batch(context, count=10, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-2.0, 2.0, size=(count, context.rig.num_parameters))
    X[0] = 0.0
    return X


def test_the_three_terms_are_registered():
    assert {"arap", "overhang", "intersection"} <= set(ENERGIES.names())


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("name", ENERGIES.names())
def test_batch_equals_separate_calls(dim, name):
    context = figure_context(dim)
    energy = ENERGIES.create(name, context)
    assert energy.name == name
    X = random_batch(context)
    together = energy(DeformationBatch(context, X))
    assert together.shape == (len(X),)
    assert np.all(together >= 0)
    assert np.count_nonzero(together) >= 2, together  # the check compares real values
    alone = np.concatenate([energy(DeformationBatch(context, x)) for x in X])
    np.testing.assert_allclose(together, alone, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("variant", ["count", "prism", "smooth"])
def test_batch_equals_separate_calls_for_overhang_variants(variant):
    context = figure_context(3)
    energy = ENERGIES.create("overhang", context, variant=variant)
    X = random_batch(context, seed=1)
    together = energy(DeformationBatch(context, X))
    assert np.count_nonzero(together) >= 2, together  # the check compares real values
    alone = np.concatenate([energy(DeformationBatch(context, x)) for x in X])
    np.testing.assert_allclose(together, alone, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("dim", [2, 3])
def test_weighted_sum_is_the_weighted_sum_of_its_terms(dim):
    context = figure_context(dim)
    weights = {"arap": 2.0, "overhang": 0.5, "intersection": 3.0}
    terms = {name: ENERGIES.create(name, context) for name in weights}
    total, values = WeightedSum(terms, weights).evaluate_terms(DeformationBatch(context, random_batch(context)))
    X = random_batch(context)
    expected = sum(w * ENERGIES.create(name, context)(DeformationBatch(context, X)) for name, w in weights.items())
    np.testing.assert_allclose(total, expected, rtol=1e-12)
    for name in weights:
        np.testing.assert_allclose(values[name], terms[name](DeformationBatch(context, X)), rtol=1e-12)
