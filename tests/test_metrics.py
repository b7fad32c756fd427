"""Outcome metrics against closed forms computed by hand from the dimensions,
and against an independent ray caster (trimesh + embree)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from solids import cell_union_surface

from supportless.experiments.measure.distortion import enclosed_volume, hausdorff_after_alignment, inverted_elements, kabsch
from supportless.experiments.measure.metrics import outcome_metrics
from supportless.experiments.measure.support import column_origins, risky_facets, support_volume

UP = np.array([0.0, 0.0, 1.0])


# Shapes, all unions of boxes on one grid so they are watertight.
def t_shape():
    """Column 10 x 10 x 20 standing on the plate, cap 30 x 30 x 10 on top of it."""
    occupied = np.zeros((3, 3, 2), dtype=bool)
    occupied[1, 1, 0] = True
    occupied[:, :, 1] = True
    return cell_union_surface(occupied, [0, 10, 20, 30], [0, 10, 20, 30], [0, 20, 30])


# By hand: the cap's underside minus the column, 30*30 - 10*10 = 800, is 20 above the plate.
T_SUPPORT = 800.0 * 20.0


def upside_down(vertices, faces):
    """Mirror z (and flip the winding): the cap now lies on the plate."""
    return vertices * [1.0, 1.0, -1.0], faces[:, ::-1]


def shelves():
    """A 10-wide, 30-tall wall with two 20-long, 7-deep shelves sticking out:
    the lower one at z 10..15, the upper one at z 25..30."""
    occupied = np.zeros((2, 1, 4), dtype=bool)
    occupied[0, 0, :] = True
    occupied[1, 0, 1] = True
    occupied[1, 0, 3] = True
    return cell_union_surface(occupied, [0, 10, 30], [0, 7], [0, 10, 15, 25, 30])


# By hand: lower shelf underside 20 x 7 at z = 10 down to the plate (10),
# upper shelf underside 20 x 7 at z = 25 down to the lower shelf's top at 15 (10).
SHELVES_SUPPORT = 20.0 * 7.0 * (10.0 + 10.0)
SHELVES_TO_PLATE = 20.0 * 7.0 * (10.0 + 25.0)  # what counting down to the plate would give


def t_profile_2d():
    """2D T, counter-clockwise: column x 10..20, y 0..20; cap x 0..30, y 20..30."""
    points = np.array([[10, 0], [20, 0], [20, 20], [30, 20], [30, 30], [0, 30], [0, 20], [10, 20]], float)
    edges = np.stack([np.arange(8), (np.arange(8) + 1) % 8], axis=1)
    return points, edges


def test_test_shapes_are_closed_solids():
    for vertices, faces in (t_shape(), shelves()):
        mesh = trimesh.Trimesh(vertices, faces, process=False)
        assert mesh.is_watertight and mesh.is_winding_consistent
        assert mesh.volume > 0  # outward
    # 10*10*20 + 30*30*10, by hand
    assert enclosed_volume(*t_shape()) == pytest.approx(11000.0)
    assert trimesh.Trimesh(*t_shape(), process=False).volume == pytest.approx(11000.0)


def test_cube_on_the_plate_needs_no_support():
    cube = trimesh.creation.box([10.0, 20.0, 30.0])
    assert support_volume(cube.vertices, cube.faces, UP) == 0.0
    # The bottom faces point straight down but lie on the plate.
    assert not risky_facets(cube.vertices, cube.faces, UP).any()


def test_t_support_is_the_volume_under_its_cap():
    vertices, faces = t_shape()
    assert support_volume(vertices, faces, UP, 45.0, resolution=256) == pytest.approx(T_SUPPORT, rel=0.02)
    # Any rigid motion of shape and print direction together changes nothing.
    R = Rotation.from_euler("xyz", [0.4, -0.3, 1.1]).as_matrix()
    moved = vertices @ R.T + [5.0, -2.0, 7.0]
    assert support_volume(moved, faces, R @ UP, 45.0, resolution=256) == pytest.approx(T_SUPPORT, rel=0.02)


@pytest.mark.parametrize("resolution", [10, 20, 30, 40])
def test_columns_on_facet_edges_are_counted_once(resolution):
    # The built-in mushroom (a 12 x 12 column under a 40 x 40 cap at height 30) on a
    # grid whose columns run exactly along its facets' edges: by hand (40^2 - 12^2) x 30.
    from supportless.framework.meshes.shapes import builtin_shape

    mesh = builtin_shape("mushroom").mesh
    assert support_volume(mesh.vertices, mesh.faces, UP, 45.0, resolution=resolution) == pytest.approx(43_680.0, rel=1e-12)


def test_a_grid_that_misses_the_shape_finds_no_support():
    # One column through the centre of a ring: it passes through the hole.
    ring = trimesh.creation.annulus(r_min=4.0, r_max=5.0, height=1.0)
    ring.apply_translation([0.0, 0.0, 3.0])
    floor = trimesh.creation.box([0.1, 0.1, 0.1])
    floor.apply_translation([6.0, 6.0, 0.05])
    both = trimesh.util.concatenate([ring, floor])
    assert support_volume(both.vertices, both.faces, UP, 45.0, resolution=1) == 0.0


def test_upside_down_t_needs_no_support():
    vertices, faces = upside_down(*t_shape())
    assert support_volume(vertices, faces, UP) == 0.0
    # Printing the upright T downwards is the same thing.
    assert support_volume(*t_shape(), -UP) == 0.0


def test_upper_overhang_is_supported_down_to_the_lower_one_not_the_plate():
    vertices, faces = shelves()
    measured = support_volume(vertices, faces, UP, 45.0, resolution=300)
    assert measured == pytest.approx(SHELVES_SUPPORT, rel=0.02)
    assert abs(measured - SHELVES_TO_PLATE) > 0.2 * SHELVES_TO_PLATE


def test_2d_t_support_is_the_area_under_its_cap():
    points, edges = t_profile_2d()
    # By hand: cap overhang 30 - 10 = 20 wide, 20 above the plate.
    assert support_volume(points, edges, [0.0, 1.0], 45.0, resolution=1000) == pytest.approx(400.0, rel=0.01)
    mirrored = points * [1.0, -1.0], edges[:, ::-1]
    assert support_volume(*mirrored, [0.0, 1.0]) == 0.0
    assert enclosed_volume(points, edges) == pytest.approx(500.0)


def test_sphere_support_matches_the_integral_at_another_angle():
    """Risky means n.up < -sin(alpha_max) (not cos): checked at 30 degrees.

    For a sphere of radius r resting on the plate, the risky cap projects onto
    the disk rho < r cos(alpha); the support under it is
    integral (r - sqrt(r^2 - rho^2)) dA = pi r^3 cos^2 a - 2 pi r^3 (1 - sin^3 a) / 3.
    """
    r = 10.0
    sphere = trimesh.creation.icosphere(subdivisions=6, radius=r)
    for alpha in (30.0, 45.0, 60.0):
        a = math.radians(alpha)
        expected = math.pi * r**3 * math.cos(a) ** 2 - 2 * math.pi * r**3 * (1 - math.sin(a) ** 3) / 3
        measured = support_volume(sphere.vertices, sphere.faces, UP, alpha, resolution=400)
        assert measured == pytest.approx(expected, rel=0.03), alpha


def test_risky_uses_sine_of_alpha_max():
    # One facet tilted so that n.up = -0.7: risky at 30 degrees (sin 30 = 0.5),
    # not at 45 (sin 45 = 0.707); a cos-based test would say the opposite at 30.
    nz = -0.7
    nx = math.sqrt(1 - nz**2)
    # A triangle with normal (nx, 0, nz), lifted off the plate by the other facet.
    u = np.array([0.0, 1.0, 0.0])
    w = np.cross([nx, 0.0, nz], u)
    tri = np.array([[0, 0, 5.0], 5 * u + [0, 0, 5.0], 5 * w + [0, 0, 5.0]])
    vertices = np.vstack([tri, [[0, 0, 0.0], [1, 0, 0.0]]])
    faces = np.array([[0, 1, 2], [3, 4, 3]])
    normal = np.cross(tri[1] - tri[0], tri[2] - tri[0])
    assert normal[2] / np.linalg.norm(normal) == pytest.approx(nz)
    assert risky_facets(vertices, faces, UP, 30.0)[0]
    assert not risky_facets(vertices, faces, UP, 45.0)[0]


def test_column_casting_agrees_with_embree_on_a_real_mesh():
    from conftest import shared_mesh

    mesh = trimesh.load(shared_mesh("cow.obj"), force="mesh")
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    up = np.array([0.3, 0.2, 0.93])
    up /= np.linalg.norm(up)
    resolution = 64
    ours = support_volume(vertices, faces, up, 45.0, resolution)

    # Independent reference: embree multi-hit ray casting along the same columns.
    origins, direction, cell = column_origins(vertices, up, resolution)
    locations, ray_ids, tri_ids = mesh.ray.intersects_location(
        origins, np.tile(direction, (len(origins), 1)), multiple_hits=True
    )
    risky = risky_facets(vertices, faces, up, 45.0)
    plate = (vertices @ up).min()
    heights = locations @ up
    total = 0.0
    for ray in np.unique(ray_ids):  # brute force, one column at a time
        hits = np.flatnonzero(ray_ids == ray)
        order = hits[np.argsort(heights[hits])]
        below = plate
        for hit in order:
            if risky[tri_ids[hit]]:
                total += heights[hit] - below
            below = heights[hit]
    assert ours == pytest.approx(total * cell, rel=0.01)


def test_kabsch_recovers_a_rigid_motion():
    rng = np.random.default_rng(3)
    points = rng.normal(size=(50, 3))
    R = Rotation.from_euler("xyz", [0.2, 1.0, -0.7]).as_matrix()
    t = np.array([1.0, -2.0, 0.5])
    R_found, t_found = kabsch(points, points @ R.T + t)
    np.testing.assert_allclose(R_found, R, atol=1e-12)
    np.testing.assert_allclose(t_found, t, atol=1e-12)


def test_hausdorff_is_zero_for_a_rigid_motion():
    vertices, faces = t_shape()
    R = Rotation.from_euler("xyz", [2.0, 0.1, -0.4]).as_matrix()
    distance, relative = hausdorff_after_alignment(vertices, vertices @ R.T + 3.0, faces)
    assert distance < 1e-9 and relative < 1e-9


def test_hausdorff_of_a_scaled_cube():
    # Half-side a, scaled by s about its centre: the outer corner is
    # sqrt(3) (s - 1) a from the inner cube (by hand); the diagonal is 2 sqrt(3) a.
    a, s = 5.0, 1.1
    cube = trimesh.creation.box([2 * a] * 3)
    distance, relative = hausdorff_after_alignment(cube.vertices, s * cube.vertices, cube.faces)
    assert distance == pytest.approx(math.sqrt(3) * (s - 1) * a, rel=1e-9)
    assert relative == pytest.approx((s - 1) / 2, rel=1e-9)


def test_hausdorff_measures_surfaces_not_vertices():
    # A vertex sliding inside the flat top of a box leaves the surface where
    # it was: vertex-to-vertex would report the slide, the surface distance
    # only the tiny shift of the best alignment.
    occupied = np.ones((4, 4, 1), dtype=bool)
    vertices, faces = cell_union_surface(occupied, np.arange(5.0), np.arange(5.0), [0.0, 1.0])
    top_inner = np.flatnonzero((vertices[:, 2] == 1) & (vertices[:, 0] == 2) & (vertices[:, 1] == 2))
    slide = 0.3
    moved = vertices.copy()
    moved[top_inner, 0] += slide
    distance, _ = hausdorff_after_alignment(vertices, moved, faces)
    assert distance < 0.2 * slide


def test_2d_hausdorff_of_a_scaled_square():
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float) - 1.0
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])
    distance, relative = hausdorff_after_alignment(square, 1.5 * square, edges)
    # Corner (1.5, 1.5) to the unit square's corner: 0.5 sqrt(2); diagonal 2 sqrt(2).
    assert distance == pytest.approx(0.5 * math.sqrt(2))
    assert relative == pytest.approx(0.25)


def test_inverted_elements_counts_non_positive_tetrahedra():
    rest = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float)
    elements = np.array([[0, 1, 2, 3], [1, 2, 3, 4]])
    # Second tet positively oriented? det of edges (1->2, 1->3, 1->4), by hand:
    # (-1,1,0), (-1,0,1), (0,1,1): det = -1*(0-1) - 1*(-1-0) + 0 = 2 > 0.
    assert inverted_elements(rest, elements) == 0
    flattened = rest.copy()
    flattened[3] = [0.2, 0.2, 0.0]  # tet 0 becomes flat: volume 0 counts as inverted
    assert inverted_elements(flattened, elements) == 1
    mirrored = rest * [1, 1, -1]
    assert inverted_elements(mirrored, elements) == 2


def test_outcome_metrics_of_turning_the_t_upside_down():
    rest, faces = t_shape()
    flipped = rest @ Rotation.from_euler("x", 180, degrees=True).as_matrix().T
    seen = []
    out = outcome_metrics(rest, flipped, faces, UP, 45.0, self_intersection=lambda V, F: seen.append(V) or 7.0,
                          rest_self_intersection=3.0)
    json.loads(json.dumps(out))  # plain floats
    assert all(isinstance(v, float) for v in out.values())
    assert out["rest_support_volume"] == pytest.approx(T_SUPPORT, rel=0.02)
    assert out["support_volume"] == 0.0
    assert out["support_reduction"] == 1.0
    assert out["rest_risky_area"] == pytest.approx(800.0)
    assert out["risky_area"] == 0.0 and out["risky_facets"] == 0.0
    assert out["hausdorff_rel"] < 1e-9  # a reorientation is not a distortion
    assert out["volume_change_rel"] == pytest.approx(0.0, abs=1e-12)
    # A callable is called on the deformed surface and its value passed on, as is the rest's.
    assert out["self_intersection_volume"] == 7.0 and out["rest_self_intersection_volume"] == 3.0
    np.testing.assert_array_equal(seen[0], flipped)
    assert math.isnan(out["inverted_elements"])  # no elements given


def test_outcome_metrics_volume_change_from_elements():
    rest = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    elements = np.array([[0, 1, 2, 3]])
    faces = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
    stretched = rest * [2.0, 1.0, 1.0]
    out = outcome_metrics(
        rest, stretched, faces, UP, 45.0,
        elements=elements, rest_volume_vertices=rest, deformed_volume_vertices=stretched,
        self_intersection=0.0,
    )
    assert out["volume_change_rel"] == pytest.approx(1.0)
    assert out["inverted_elements"] == 0.0
    assert out["rest_volume"] == pytest.approx(1 / 6)


def test_chunking_does_not_change_the_result():
    vertices, faces = t_shape()
    whole = support_volume(vertices, faces, UP, 45.0, resolution=128)
    assert support_volume(vertices, faces, UP, 45.0, resolution=128, chunk=500) == whole


def test_column_casting_agrees_with_the_energies_ray_grid():
    """Two independent column casters (this module's, and the compiled one the
    self-intersection energy uses) on a real mesh, each on its own grid."""
    from supportless.energies import raygrid
    from conftest import shared_mesh

    mesh = trimesh.load(shared_mesh("cow.obj"), force="mesh")
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    up = np.array([-0.2, 0.5, 0.84])
    up /= np.linalg.norm(up)
    risky = risky_facets(vertices, faces, up, 45.0)
    theirs = raygrid.RayGrid(up, 400).support(vertices[None], faces, risky[None])[0]
    ours = support_volume(vertices, faces, up, 45.0, resolution=400)
    assert ours == pytest.approx(theirs, rel=0.01)


def test_outcome_metrics_in_2d():
    points, edges = t_profile_2d()
    out = outcome_metrics(points, points, edges, [0.0, 1.0], 45.0, resolution=1000)
    assert out["rest_support_volume"] == pytest.approx(400.0, rel=0.01)
    assert out["rest_risky_area"] == pytest.approx(20.0)  # two 10-long cap undersides
    assert out["hausdorff"] == 0.0 and out["volume_change_rel"] == 0.0
    turned = points @ np.array([[-1.0, 0.0], [0.0, -1.0]]).T  # half turn: cap on the plate
    out = outcome_metrics(points, turned, edges, [0.0, 1.0], 45.0, resolution=1000)
    assert out["support_volume"] == 0.0 and out["support_reduction"] == 1.0
    assert out["hausdorff_rel"] < 1e-12
