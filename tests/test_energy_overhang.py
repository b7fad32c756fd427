"""Overhang: closed forms on tilted cubes and a T, in 3D and 2D."""

from __future__ import annotations

import numpy as np
import pytest

from supportless.energies.overhang import OverhangEnergy
from supportless.framework.problems.energy import DeformationBatch
from supportless.framework.errors import ConfigError
from solids import box_union, make_context, rigid_parameters, tee


def tilted_cube_batch(dim: int, phi: float, alpha_max: float = 45.0):
    """Unit cube (square) centred at 0, rotated by phi about x (3D) or z (2D)."""
    if dim == 3:
        solid = box_union([((-0.5,) * 3, (0.5,) * 3)])
        angles = [phi, 0.0, 0.0]
    else:
        solid = box_union([((-0.5,) * 2, (0.5,) * 2)])
        angles = [phi]
    centre = np.zeros((1, dim))
    context = make_context(solid, centre, weights=np.ones((len(solid.vertices), 1)), alpha_max=alpha_max)
    x = rigid_parameters(centre, angles, np.zeros(dim))
    return context, DeformationBatch(context, x)


def tilted_cube_closed_form(phi: float, alpha_max: float):
    """After the rotation two faces (edges) of size 1 face down: the former
    bottom with n . d = -cos(phi) and the former -y (3D) / -x (2D) side with
    n . d = -sin(phi). Their centres lie at heights sin(phi)/2 and cos(phi)/2
    above the lowest corner (unit size, centred cube)."""
    tau = np.sin(np.radians(alpha_max))
    down = np.array([np.cos(phi), np.sin(phi)])  # |n . d| of the two faces
    centre_height = np.array([np.sin(phi), np.cos(phi)]) / 2
    hinge = np.maximum(0.0, down - tau)
    return {
        "area": hinge.sum(),
        "smooth": (hinge**2).sum(),
        "prism": (down * centre_height)[hinge > 0].sum(),
        "risky_area": float((hinge > 0).sum()),
    }


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("alpha_max", [30.0, 45.0, 60.0])
@pytest.mark.parametrize("phi_degrees", [20.0, 50.0])
def test_tilted_facets_closed_forms(dim, alpha_max, phi_degrees):
    phi = np.radians(phi_degrees)
    # The printer keeps 45 degrees; the term's override must win.
    context, batch = tilted_cube_batch(dim, phi, alpha_max=45.0)
    expected = tilted_cube_closed_form(phi, alpha_max)
    for variant in ("area", "smooth", "prism"):
        energy = OverhangEnergy(context, variant=variant, alpha_max=alpha_max, normalize=False)
        np.testing.assert_allclose(energy(batch), [expected[variant]], rtol=1e-12, atol=1e-14, err_msg=variant)
    energy = OverhangEnergy(context, alpha_max=alpha_max, normalize=False)
    np.testing.assert_allclose(energy.risky_area(batch), [expected["risky_area"]], rtol=1e-12)


@pytest.mark.parametrize("dim", [2, 3])
def test_count_variant_on_a_tilted_cube(dim):
    phi = np.radians(20.0)
    context, batch = tilted_cube_batch(dim, phi, alpha_max=30.0)
    energy = OverhangEnergy(context, variant="count", normalize=False)
    facets_per_face = 2 if dim == 3 else 1  # Kuhn split: 2 triangles per square
    expected = facets_per_face * (np.cos(phi) - 0.5)  # only the bottom exceeds tau = 0.5
    np.testing.assert_allclose(energy(batch), [expected], rtol=1e-12)
    normalised = OverhangEnergy(context, variant="count")
    np.testing.assert_allclose(normalised(batch), [expected / len(context.rig.surface_faces)], rtol=1e-12)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("variant", ["count", "area", "prism", "smooth"])
def test_cube_on_the_plate_gives_zero(dim, variant):
    context, batch = tilted_cube_batch(dim, 0.0)
    assert OverhangEnergy(context, variant=variant)(batch)[0] == 0.0


def tee_batch(dim: int, upside_down: bool = False, direction=None, angles=None):
    solid = tee(dim)
    centre = np.zeros((1, dim))
    context = make_context(solid, centre, weights=np.ones((len(solid.vertices), 1)), direction=direction)
    if angles is None:
        angles = ([np.pi, 0, 0] if dim == 3 else [np.pi]) if upside_down else ([0, 0, 0] if dim == 3 else [0])
    x = rigid_parameters(centre, angles, np.zeros(dim))
    return context, DeformationBatch(context, x)


@pytest.mark.parametrize("dim", [2, 3])
def test_tee_cap_underside(dim):
    """Cap underside outside the column: area 15 (length 3 in 2D) at height 2,
    facing straight down; the column's foot is on the plate."""
    context, batch = tee_batch(dim)
    underside = 15.0 if dim == 3 else 3.0
    tau = np.sin(np.radians(45.0))
    area = OverhangEnergy(context, variant="area", normalize=False)
    np.testing.assert_allclose(area.risky_area(batch), [underside], rtol=1e-12)
    np.testing.assert_allclose(area(batch), [underside * (1 - tau)], rtol=1e-12)
    prism = OverhangEnergy(context, variant="prism", normalize=False)
    np.testing.assert_allclose(prism(batch), [2.0 * underside], rtol=1e-12)
    # Normalised by the rest volume: 16 + 2 = 18 in 3D, 4 + 2 = 6 in 2D.
    volume = 18.0 if dim == 3 else 6.0
    np.testing.assert_allclose(OverhangEnergy(context, variant="prism")(batch), [2.0 * underside / volume], rtol=1e-12)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("variant", ["count", "area", "prism", "smooth"])
def test_tee_upside_down_gives_zero(dim, variant):
    context, batch = tee_batch(dim, upside_down=True)
    assert OverhangEnergy(context, variant=variant)(batch)[0] == pytest.approx(0.0, abs=1e-12)


def prism_volumes_by_convex_hulls(vertices: np.ndarray, faces: np.ndarray, up: np.ndarray, tau: float) -> float:
    """Second library: the volume (area in 2D) under each risky facet down to the
    plate, as the convex hull (scipy's qhull) of the facet and its shadow on the
    plate, summed. Normals and heights are worked out here from the vertices."""
    from scipy.spatial import ConvexHull

    heights = vertices @ up - (vertices @ up).min()
    corners = vertices[faces]
    if vertices.shape[1] == 3:
        normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    else:  # 2D outward normal: the edge turned right
        edge = corners[:, 1] - corners[:, 0]
        normals = np.stack([edge[:, 1], -edge[:, 0]], axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    total = 0.0
    for face, normal in zip(faces, normals):
        centroid_height = heights[face].mean()
        if normal @ up < -tau and centroid_height > 1e-9:
            shadow = vertices[face] - heights[face][:, None] * up
            total += ConvexHull(np.vstack([vertices[face], shadow])).volume
    return total


@pytest.mark.parametrize("dim", [2, 3])
def test_prism_on_a_tilted_tee_is_the_volume_under_its_risky_facets(dim):
    """Tilted, the T's down-facing facets are no longer horizontal, so a facet's
    true area and its projected area differ (by cos 20 degrees and more): the
    prism volume must use the projected one."""
    angles = [0.35, 0.2, 0.0] if dim == 3 else [0.35]
    context, batch = tee_batch(dim, angles=angles)
    up = np.eye(dim)[-1]
    prism = OverhangEnergy(context, variant="prism", normalize=False)
    vertices = batch.surface_vertices[0]
    reference = prism_volumes_by_convex_hulls(vertices, context.rig.surface_faces, up, np.sin(np.radians(45.0)))
    # The cap underside alone is 15 (3 in 2D) at about height 2: a sizeable volume.
    assert reference > (20.0 if dim == 3 else 4.0)
    np.testing.assert_allclose(prism(batch), [reference], rtol=1e-9)
    # The flat T, too, by the same second library.
    flat_context, flat = tee_batch(dim)
    flat_reference = prism_volumes_by_convex_hulls(flat.surface_vertices[0], flat_context.rig.surface_faces, up, np.sin(np.radians(45.0)))
    assert flat_reference == pytest.approx(2.0 * (15.0 if dim == 3 else 3.0), rel=1e-9)


def test_print_direction_is_configurable():
    """The T turned so that its up is +x, printed along +x: same prism volume."""
    context, batch = tee_batch(3, direction=(1.0, 0.0, 0.0), angles=[0.0, np.pi / 2, 0.0])
    prism = OverhangEnergy(context, variant="prism", normalize=False)
    np.testing.assert_allclose(prism(batch), [30.0], rtol=1e-12)


def test_rejects_unknown_variant_and_angle():
    context, _ = tee_batch(2)
    with pytest.raises(ConfigError, match="variant"):
        OverhangEnergy(context, variant="volume")
    with pytest.raises(ConfigError, match="alpha_max"):
        OverhangEnergy(context, alpha_max=90.0)



@pytest.mark.parametrize("dim", [2, 3])
def test_margin_lowers_the_threshold(dim):
    """Tilted 40 degrees, the former bottom faces down at cos(40) = 0.77: under
    tau = sin(60) = 0.87 but over sin(60 - 15) = 0.71, so risky only with the
    margin; the former side (sin(40) = 0.64) is risky in neither case."""
    phi = np.radians(40.0)
    context, batch = tilted_cube_batch(dim, phi, alpha_max=60.0)
    with_margin = OverhangEnergy(context, variant="area", margin=15.0, normalize=False)
    expected = tilted_cube_closed_form(phi, 45.0)
    np.testing.assert_allclose(with_margin(batch), [expected["area"]], rtol=1e-12)
    np.testing.assert_allclose(with_margin.risky_area(batch), [1.0])
    np.testing.assert_allclose(OverhangEnergy(context, variant="area", normalize=False).risky_area(batch), [0.0])
    with pytest.raises(ConfigError, match="margin"):
        OverhangEnergy(context, margin=-5.0)
    with pytest.raises(ConfigError, match="alpha_max - margin"):
        OverhangEnergy(context, margin=70.0)
    # A numpy number (a sweep's value) is an angle like any other.
    np.testing.assert_allclose(OverhangEnergy(context, variant="area", margin=np.int64(15), normalize=False)(batch), with_margin(batch))


def test_plate_tolerance_must_be_a_number_at_least_zero():
    context, _ = tilted_cube_batch(3, 0.0, alpha_max=45.0)
    for bad in (-1e-6, "1e-6", None, True, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match="plate_tolerance"):
            OverhangEnergy(context, plate_tolerance=bad)


def test_the_overhang_angle_is_checked_in_one_place():
    """check_alpha_max is the range check of every overhang angle (the printer's and the energy's
    threshold), and the energy's tau is Printer.tau at that threshold: sin of the angle."""
    from supportless.framework.problems.energy import DEFAULT_ALPHA_MAX, Printer, check_alpha_max

    assert check_alpha_max(45) == 45.0 and isinstance(check_alpha_max(np.int64(30)), float)
    for bad in (0, 90, -1.0, 95, float("nan"), True, "steep", None):
        with pytest.raises(ConfigError, match=r"is outside \(0, 90\) degrees"):
            check_alpha_max(bad)
    with pytest.raises(ConfigError, match=r"printer.alpha_max"):
        Printer((0.0, 0.0, 1.0), 90.0)
    assert Printer((0.0, 1.0)).alpha_max == DEFAULT_ALPHA_MAX
    assert Printer((0.0, 0.0, 1.0), 30.0).tau == pytest.approx(0.5, abs=1e-15)
    context, _ = tilted_cube_batch(3, 0.0, alpha_max=60.0)
    assert OverhangEnergy(context, margin=30.0).tau == pytest.approx(0.5, abs=1e-15)
    assert OverhangEnergy(context, alpha_max=45.0).tau == pytest.approx(np.sqrt(0.5), abs=1e-15)
