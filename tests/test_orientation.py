"""The orientation baseline finds analytic optima of the registered overhang energy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from solids import cell_union_surface

from supportless.experiments.measure.distortion import enclosed_volume
from supportless.experiments.measure.support import support_volume
from supportless.framework.rigging import skinning
from supportless.framework.problems.energy import DeformationBatch, EnergyContext, Printer
from supportless.framework.rigging.orientation import (
    apply_orientation,
    fibonacci_sphere,
    rigid_rig,
    rotation_to_angles,
    rotations_taking,
)
from supportless.framework.registry import ENERGIES
from supportless.optimizers import orientation as search

UP = np.array([0.0, 0.0, 1.0])


def best_orientation(vertices, faces, printer, **options):
    """The search for the area overhang term, whose optima these tests know
    (the search takes its term from the caller; it names none itself)."""
    return search.best_orientation(vertices, faces, printer, energy="overhang", energy_params={"variant": "area"}, **options)


def t_standing_on_its_column():
    """Column 10 x 10 x 20 on the plate, cap 30 x 30 x 10 on top (cap up)."""
    occupied = np.zeros((3, 3, 2), dtype=bool)
    occupied[1, 1, 0] = True
    occupied[:, :, 1] = True
    return cell_union_surface(occupied, [0, 10, 20, 30], [0, 10, 20, 30], [0, 20, 30])


def t_profile_2d():
    points = np.array([[10, 0], [20, 0], [20, 20], [30, 20], [30, 30], [0, 30], [0, 20], [10, 20]], float)
    edges = np.stack([np.arange(8), (np.arange(8) + 1) % 8], axis=1)
    return points, edges


def test_angles_reproduce_rotations_in_the_skinning_convention():
    rng = np.random.default_rng(0)
    R = Rotation.random(20, random_state=rng).as_matrix()
    # Add gimbal-lock cases (middle angle +-90 degrees).
    R = np.concatenate([R, Rotation.from_euler("xyz", [[0.3, np.pi / 2, 0.2], [1.0, -np.pi / 2, -0.5]]).as_matrix()])
    back = skinning.rotation_matrices(rotation_to_angles(R), 3)
    np.testing.assert_allclose(back, R, atol=1e-12)
    R2 = skinning.rotation_matrices(np.array([[0.4], [-2.9]]), 2)
    np.testing.assert_allclose(skinning.rotation_matrices(rotation_to_angles(R2), 2), R2, atol=1e-14)


def test_rotations_taking_directions_onto_a_target():
    directions = np.vstack([fibonacci_sphere(50), [[0, 0, -1.0], [0, 0, 1.0]]])
    R = rotations_taking(directions, UP)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", R, directions), np.tile(UP, (len(directions), 1)), atol=1e-12)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_rigid_rig_moves_the_shape_rigidly_and_keeps_its_volume():
    vertices, faces = t_standing_on_its_column()
    rig = rigid_rig(vertices, faces)
    # The fan from the centroid has the enclosed volume, 10*10*20 + 30*30*10.
    assert rig.solid.volume == pytest.approx(11000.0)
    assert len(rig.surface_vertex_ids) == len(vertices)
    angles = np.array([0.3, -1.2, 2.0])
    x = np.concatenate([[0.0, 0.0, 0.0], angles])
    moved = DeformationBatch(EnergyContext(rig, Printer((0, 0, 1))), x[None]).surface_vertices[0]
    expected = apply_orientation(rig.rest_surface, skinning.rotation_matrices(angles, 3), rig.handles.centroids[0])
    np.testing.assert_allclose(moved, expected, atol=1e-10)


@pytest.mark.parametrize("alpha_max", [30.0, 45.0])
def test_energy_before_is_the_registered_overhang_of_the_upright_t(alpha_max):
    vertices, faces = t_standing_on_its_column()
    result = best_orientation(vertices, faces, Printer((0, 0, 1), alpha_max), samples=16, refine=0)
    # By hand: only the cap's underside (30*30 - 10*10 = 800) is risky, its
    # penalty is 1 - sin(alpha_max); area variant normalised by the total area
    # 4*10*20 + 10*10 + 30*30 + 800 + 4*30*10 = 3800.
    assert result.energy_before == pytest.approx(800 * (1 - np.sin(np.radians(alpha_max))) / 3800)


def test_finds_the_upside_down_t():
    """Cap up, the T needs support under its cap; the only orientation with no
    overhang at alpha_max = 30 degrees is upside down, cap on the plate (any
    tilt makes one of its axis-aligned faces steeper than 60 degrees from
    vertical, lying on a side leaves the column hanging)."""
    vertices, faces = t_standing_on_its_column()
    printer = Printer((0, 0, 1), 30.0)
    result = best_orientation(vertices, faces, printer, seed=0)
    assert result.energy_before > 0.1
    assert result.energy_after == pytest.approx(0.0, abs=1e-12)
    # The column's axis (+z, from the plate to the cap) now points down.
    np.testing.assert_allclose(result.rotation @ [0, 0, 1.0], [0, 0, -1.0], atol=1e-9)
    np.testing.assert_allclose(result.rotation @ result.rotation.T, np.eye(3), atol=1e-12)
    # Measured independently: the column-cast support of the turned T is 0.
    turned = result.apply(vertices)
    assert support_volume(vertices, faces, UP, 30.0) > 15000
    assert support_volume(turned, faces, UP, 30.0) == 0.0
    # The registered energy agrees at the reported parameters.
    rig = rigid_rig(vertices, faces)
    energy = ENERGIES.create("overhang", EnergyContext(rig, printer), variant="area")
    value = energy(DeformationBatch(EnergyContext(rig, printer), result.parameters[None]))[0]
    assert value == pytest.approx(0.0, abs=1e-12)


def test_finds_the_upside_down_t_in_2d():
    points, edges = t_profile_2d()
    result = best_orientation(points, edges, Printer((0, 1), 30.0), samples=64)
    assert result.energy_before > 0 and result.energy_after == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(result.rotation @ [0, 1.0], [0, -1.0], atol=1e-9)
    assert support_volume(result.apply(points), edges, [0, 1.0], 30.0) == 0.0


def test_a_tilted_cube_is_put_back_on_a_face():
    occupied = np.ones((2, 2, 2), dtype=bool)
    vertices, faces = cell_union_surface(occupied, [0, 5, 10], [0, 5, 10], [0, 5, 10])
    tilt = Rotation.from_euler("xyz", [0.5, 0.9, -0.3]).as_matrix()
    tilted = vertices @ tilt.T
    result = best_orientation(tilted, faces, Printer((0, 0, 1), 45.0), samples=64)
    assert result.energy_before > 0 and result.energy_after == pytest.approx(0.0, abs=1e-12)
    # Some cube axis is vertical again.
    axes = result.rotation @ tilt
    assert np.isclose(np.abs(axes.T @ UP).max(), 1.0, atol=1e-9)
    assert enclosed_volume(result.apply(tilted), faces) == pytest.approx(1000.0)


def test_the_same_seed_gives_the_same_orientation():
    vertices, faces = t_standing_on_its_column()
    printer = Printer((0, 0, 1), 45.0)
    a = best_orientation(vertices, faces, printer, samples=32, hull_candidates=0, refine=1, seed=5)
    b = best_orientation(vertices, faces, printer, samples=32, hull_candidates=0, refine=1, seed=5)
    np.testing.assert_array_equal(a.rotation, b.rotation)
    assert a.energy_after == b.energy_after <= a.energy_before
    assert a.evaluations == b.evaluations


def test_refinement_improves_on_sampling_alone():
    # Without the hull snaps, at 30 degrees, no sampled orientation of the T is
    # overhang-free; the local tilts must lower what 24 samples found.
    vertices, faces = t_standing_on_its_column()
    printer = Printer((0, 0, 1), 30.0)
    coarse = best_orientation(vertices, faces, printer, samples=24, hull_candidates=0, refine=0)
    refined = best_orientation(vertices, faces, printer, samples=24, hull_candidates=0, refine=3)
    assert 0 < refined.energy_after < coarse.energy_after < coarse.energy_before
    assert refined.evaluations > coarse.evaluations


def test_rotate_rig_turns_solid_and_handles_and_keeps_weights():
    from supportless.framework.rigging.handles import Handles
    from supportless.framework.rigging.orientation import rotate_rig
    from supportless.framework.rigging.rig import Rig

    vertices, faces = t_standing_on_its_column()
    base = rigid_rig(vertices, faces)
    # A two-handle rig on the same solid: column and cap.
    handles = Handles.from_points(np.array([[15.0, 15.0, 5.0], [15.0, 15.0, 25.0]]))
    weights = np.clip(base.solid.vertices[:, 2:3] / 30.0, 0, 1)
    rig = Rig(base.solid, handles, np.hstack([1 - weights, weights]))
    result = best_orientation(vertices, faces, Printer((0, 0, 1), 30.0), samples=16)
    turned = rotate_rig(rig, result)
    np.testing.assert_allclose(turned.solid.vertices, result.apply(rig.solid.vertices))
    np.testing.assert_allclose(turned.handles.centroids, result.apply(handles.centroids))
    assert turned.weights is rig.weights
    # Its rest pose is the turned T: no overhang left.
    energy = ENERGIES.create("overhang", EnergyContext(turned, Printer((0, 0, 1), 30.0)), variant="area")
    rest = DeformationBatch(EnergyContext(turned, Printer((0, 0, 1), 30.0)), np.zeros((1, turned.num_parameters)))
    assert energy(rest)[0] == pytest.approx(0.0, abs=1e-12)
