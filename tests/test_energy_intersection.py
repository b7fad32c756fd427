"""Self-intersection by the ray grid, and the ray grid itself."""

from __future__ import annotations

import numpy as np
import pytest

from supportless.energies.intersection import IntersectionEnergy
from supportless.framework.problems.energy import DeformationBatch
from supportless.framework.errors import ConfigError
from supportless.energies.raygrid import RayGrid, print_frame
from solids import box_union, concatenate, figure_with_arm, make_context, tee, tetrahedralize_file
from conftest import shared_mesh


def rest_batch(solid):
    context = make_context(solid, [solid.vertices.mean(axis=0)], weights=np.ones((len(solid.vertices), 1)))
    return context, DeformationBatch(context, np.zeros(context.rig.num_parameters))


def two_boxes(dim: int):
    """Two separate boxes that overlap in space, and the analytic overlap."""
    if dim == 3:
        a, b = ((0, 0, 0), (1.2, 1.0, 0.9)), ((0.45, 0.3, 0.2), (1.7, 1.35, 1.4))
    else:
        a, b = ((0, 0), (1.2, 0.9)), ((0.45, 0.2), (1.7, 1.4))
    lo = np.maximum(a[0], b[0])
    hi = np.minimum(a[1], b[1])
    return concatenate(box_union([a]), box_union([b])), float(np.prod(hi - lo))


@pytest.mark.parametrize("dim", [2, 3])
def test_two_boxes_give_their_overlap_at_the_default_resolution(dim):
    solid, overlap = two_boxes(dim)
    context, batch = rest_batch(solid)
    value = IntersectionEnergy(context, normalize=False)(batch)[0]
    # The rays' own discretisation error here is below 0.1 % (the exact per-ray
    # sum below); 0.5 % fails a bias of 1.5 %.
    assert value == pytest.approx(overlap, rel=0.005)
    normalised = IntersectionEnergy(context)(batch)[0]
    assert normalised == pytest.approx(value / solid.volume, rel=1e-12)


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (0.3, -0.5, 0.8)])
def test_overlap_does_not_depend_on_the_print_direction(direction):
    solid, overlap = two_boxes(3)
    value = RayGrid(direction, 96).overlap(solid.vertices[None], solid.boundary)[0]
    assert value == pytest.approx(overlap, rel=0.005)


@pytest.mark.parametrize("direction", [(1.0, 0.0), (0.6, -0.8)])
def test_overlap_area_does_not_depend_on_the_print_direction(direction):
    solid, overlap = two_boxes(2)
    value = RayGrid(direction, 256).overlap(solid.vertices[None], solid.boundary)[0]
    assert value == pytest.approx(overlap, rel=0.005)


def exact_ray_sum(grid: RayGrid, solid, lo, hi) -> float:
    """What the grid's rays measure of the box [lo, hi] (the two boxes' intersection),
    computed exactly: each ray's chord through the box by the slab method, times the
    cell area. Only the rays' positions come from the code under test."""
    hits = grid.hits(solid.vertices, solid.boundary)
    starts = hits.origins @ grid.frame[:-1]  # a point of each ray, in world coordinates
    direction = grid.frame[-1]
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    enter, leave = np.full(len(starts), -np.inf), np.full(len(starts), np.inf)
    for axis in range(len(lo)):
        if abs(direction[axis]) < 1e-15:
            inside = (starts[:, axis] >= lo[axis]) & (starts[:, axis] <= hi[axis])
            leave = np.where(inside, leave, -np.inf)
            continue
        a = (lo[axis] - starts[:, axis]) / direction[axis]
        b = (hi[axis] - starts[:, axis]) / direction[axis]
        enter, leave = np.maximum(enter, np.minimum(a, b)), np.minimum(leave, np.maximum(a, b))
    return hits.cell_area * float(np.maximum(leave - enter, 0.0).sum())


def overlap_box(dim: int):
    if dim == 3:
        a, b = ((0, 0, 0), (1.2, 1.0, 0.9)), ((0.45, 0.3, 0.2), (1.7, 1.35, 1.4))
    else:
        a, b = ((0, 0), (1.2, 0.9)), ((0.45, 0.2), (1.7, 1.4))
    return np.maximum(a[0], b[0]), np.minimum(a[1], b[1])


@pytest.mark.parametrize(
    "direction, resolution",
    [((0, 0, 1), None), ((1.0, 0.0, 0.0), 96), ((0.3, -0.5, 0.8), 96), ((0.3, -0.5, 0.8), 17),
     ((0, 1), None), ((1.0, 0.0), 256), ((0.6, -0.8), 256), ((0.6, -0.8), 13)],
)
def test_overlap_equals_the_exact_sum_over_its_rays(direction, resolution):
    """Tighter than the analytic volume allows at a finite resolution: the overlap
    equals, to the vertices' fixed-point snapping (~1e-5 of a cell), the exact
    chords of its own rays through the intersection box."""
    dim = len(direction)
    solid, overlap = two_boxes(dim)
    lo, hi = overlap_box(dim)
    assert np.prod(hi - lo) == overlap
    if resolution is None:  # the energy at its default resolution, as the app calls it
        context = make_context(solid, [solid.vertices.mean(axis=0)], weights=np.ones((len(solid.vertices), 1)))
        energy = IntersectionEnergy(context, normalize=False)
        grid = energy.grid
        value = energy(DeformationBatch(context, np.zeros(context.rig.num_parameters)))[0]
    else:
        grid = RayGrid(direction, resolution)
        value = grid.overlap(solid.vertices[None], solid.boundary)[0]
    reference = exact_ray_sum(grid, solid, lo, hi)
    assert value == pytest.approx(reference, rel=1e-4)
    assert reference == pytest.approx(overlap, rel=0.05 if resolution in (13, 17) else 0.005)


def test_overlap_converges_with_resolution():
    solid, overlap = two_boxes(3)
    errors = [abs(RayGrid((0, 0, 1), r).overlap(solid.vertices[None], solid.boundary)[0] - overlap) for r in (16, 256)]
    assert errors[1] < 0.2 * errors[0]
    assert errors[1] < 2e-3 * overlap


@pytest.mark.parametrize("dim", [2, 3])
def test_shapes_that_do_not_overlap_give_zero(dim):
    for solid in (tee(dim), box_union([((0,) * dim, (1,) * dim)], refine=0.3)):
        context, batch = rest_batch(solid)
        assert IntersectionEnergy(context)(batch)[0] == 0.0


@pytest.mark.parametrize("twist", [0.0, None])
def test_rays_through_vertices_and_along_edges_hit_one_facet(twist):
    """Every ray crosses a closed surface an even number of times, also when it
    passes exactly through a vertex (odd resolutions put the centre ray through
    a symmetric shape's middle vertex) or along an edge (an unturned grid)."""
    from supportless.energies.raygrid import GRID_TWIST

    for solid in (tee(3, refine=0.5), box_union([((-1, -1, 0), (1, 1, 2))], refine=0.5)):
        used, local = np.unique(solid.boundary, return_inverse=True)
        V, F = solid.vertices[used], local.reshape(solid.boundary.shape)
        for resolution in (3, 7, 12, 15, 21, 33, 65):
            angle = GRID_TWIST if twist is None else twist
            grid = RayGrid((0, 0, 1), resolution, twist=angle)
            per_ray = np.diff(grid.hits(V, F).offsets)
            assert grid.overlap(V[None], F)[0] == 0.0, resolution
            # Both shapes are prisms over a square footprint: a ray inside it enters
            # once and leaves once, a ray outside misses.
            assert set(per_ray.tolist()) <= {0, 2}, (resolution, np.unique(per_ray))
            if angle == 0.0:
                assert (per_ray == 2).all()  # the unturned grid covers the footprint exactly
            elif resolution >= 33:
                # Turned by the angle, the square fills 1 / (cos + sin)^2 of the grid's box.
                share = 1.0 / (np.cos(angle) + np.sin(angle)) ** 2
                assert (per_ray == 2).mean() == pytest.approx(share, abs=4.0 / resolution)


@pytest.mark.parametrize("name", ["cow.obj", "fandisk.obj"])
def test_rest_meshes_give_zero(name):
    solid = tetrahedralize_file(shared_mesh(name))
    context, batch = rest_batch(solid)
    # Zero up to the test mesh's own slivers: fTetWild (unoptimised, different every
    # run) once gave fandisk a boundary folded over itself by 1.8e-10 (of a volume
    # of 20), found alike along both directions below.
    tiny = 1e-8 * solid.volume
    assert IntersectionEnergy(context, normalize=False)(batch)[0] <= tiny
    # Also along a direction no face of the mesh is aligned with.
    assert RayGrid((0.3, 0.5, 0.8), 64).overlap(solid.vertices[None], solid.boundary)[0] <= tiny


@pytest.mark.parametrize("dim", [2, 3])
def test_swinging_the_arm_into_the_body_grows_the_value(dim):
    context, swing = figure_with_arm(dim)
    energy = IntersectionEnergy(context, normalize=False)
    angles = np.radians([0.0, 45.0, 67.5, 90.0])
    values = energy(DeformationBatch(context, np.array([swing(a) for a in angles])))
    assert values[0] == 0.0
    assert np.all(np.diff(values) > 0), values
    # At 90 degrees the rigid part of the arm (x >= 1.25, i.e. 0.5 to 2.25
    # from the pivot) hangs inside the body: 1.75 x 0.5 (x 0.5 in 3D), plus
    # part of the stretched joint.
    assert values[-1] >= (0.4375 if dim == 3 else 0.875) * 0.98


def test_support_sweep_under_the_tee_cap():
    """Column casting: the cap underside (area 15) is 2 above the plate."""
    solid = tee(3)
    down = np.array([np.einsum("ij,ij->i", *_normals_and_up(solid))]) < -np.sin(np.radians(45))
    grid = RayGrid((0, 0, 1), 64, twist=0.0)  # the column's sides fall between rays
    assert grid.support(solid.vertices[None], solid.boundary, down)[0] == pytest.approx(30.0, rel=1e-12)


def test_support_sweep_in_2d():
    """2D T: the cap underside (length 3) is 2 above the plate: area 6."""
    solid = tee(2)
    corners = solid.vertices[solid.boundary]
    edge = corners[:, 1] - corners[:, 0]
    normal_y = -edge[:, 0] / np.linalg.norm(edge, axis=1)  # outward normal = edge turned right
    risky = (normal_y < -np.sin(np.radians(45)))[None]
    value = RayGrid((0, 1), 256).support(solid.vertices[None], solid.boundary, risky)[0]
    assert value == pytest.approx(6.0, rel=1e-12)


def test_support_sweep_stacked_overhangs():
    """Two shelves over each other: the upper one is supported down to the lower."""
    solid = box_union(
        [((0, 0, 0), (1, 1, 3)), ((1, 0, 1), (2, 1, 1.5)), ((1, 0, 2.5), (2, 1, 3))]
    )
    down = np.array([np.einsum("ij,ij->i", *_normals_and_up(solid))]) < -0.5
    grid = RayGrid((0, 0, 1), 64, twist=0.0)
    # Lower shelf: area 1 at height 1. Upper shelf: area 1 at 2.5, above the
    # lower shelf's top at 1.5.
    assert grid.support(solid.vertices[None], solid.boundary, down)[0] == pytest.approx(1.0 + 1.0, rel=1e-12)


def _normals_and_up(solid):
    corners = solid.vertices[solid.boundary]
    n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n, np.tile([0.0, 0.0, 1.0], (len(n), 1))


@pytest.mark.parametrize("resolution", [1, 2, 3, 5])
def test_rays_through_shared_edges_hit_once(resolution):
    """Aligned with a unit cube, odd grids put a ray exactly through the
    diagonal of the top and bottom squares (both triangles share it), and
    every grid puts rays on the diagonals: each ray must still see exactly
    one entry and one exit."""
    cube = box_union([((0, 0, 0), (1, 1, 1))])
    hits = RayGrid((0, 0, 1), resolution, twist=0.0).hits(cube.vertices, cube.boundary)
    counts = np.diff(hits.offsets)
    assert np.all(counts == 2), counts
    assert np.all(hits.entering[0::2]) and not np.any(hits.entering[1::2])
    np.testing.assert_allclose(hits.heights, np.tile([0.0, 1.0], resolution**2), atol=1e-15)
    assert hits.cell_area == pytest.approx(1.0 / resolution**2)
    assert hits.origins.shape == (resolution**2, 2)


def test_hits_are_sorted_and_balanced_on_a_real_mesh():
    solid = box_union([((0, 0, 0), (2, 1, 1)), ((0, 0, 1), (1, 1, 2)), ((0, 0, 2), (2, 1, 3))], refine=0.5)
    hits = RayGrid((0.2, 0.1, 1.0), 40).hits(solid.vertices, solid.boundary)
    for r in range(len(hits.offsets) - 1):
        segment = slice(hits.offsets[r], hits.offsets[r + 1])
        heights, entering = hits.heights[segment], hits.entering[segment]
        assert np.all(np.diff(heights) >= 0)
        depth = np.cumsum(np.where(entering, 1, -1))
        assert len(depth) == 0 or (depth[-1] == 0 and depth.min() >= 0 and depth.max() <= 1)


def test_frame_is_right_handed_with_the_direction_last():
    for direction in ((0, 0, 1), (1, 0, 0), (0.3, -0.5, 0.8), (0, -1, 0)):
        frame = print_frame(direction, twist=0.4)
        np.testing.assert_allclose(frame @ frame.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(frame) == pytest.approx(1.0)
        np.testing.assert_allclose(frame[-1], np.asarray(direction) / np.linalg.norm(direction))
    np.testing.assert_allclose(print_frame((0, 1)), np.eye(2))


def test_rejects_a_bad_resolution():
    context, _ = rest_batch(tee(3))
    with pytest.raises(ConfigError, match="resolution"):
        IntersectionEnergy(context, resolution=(64, 0))


def test_hits_agree_with_embree_on_a_deformed_shape():
    """Second library: the same rays cast by Embree (trimesh + embreex) find
    the same hits at the same heights."""
    pytest.importorskip("embreex")
    from trimesh import Trimesh
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    solid = box_union([((0, 0, 0), (3, 1, 1)), ((0, 0, 1), (1, 1, 3))], refine=0.5)
    context = make_context(solid, [(2.5, 0.5, 0.5), (0.5, 0.5, 0.5), (0.5, 0.5, 2.5)])
    x = np.random.default_rng(4).uniform(-0.4, 0.4, context.rig.num_parameters)
    batch = DeformationBatch(context, x)
    V = batch.surface_vertices[0]
    faces = context.rig.surface_faces
    grid = RayGrid((0.1, -0.2, 1.0), 48)
    hits = grid.hits(V, faces)
    low = (V @ grid.frame[-1]).min()
    origins = hits.origins @ grid.frame[:-1] + (low - 1.0) * grid.frame[-1]
    directions = np.tile(grid.frame[-1], (len(origins), 1))
    locations, ray_ids, _ = RayMeshIntersector(Trimesh(V, faces, process=False)).intersects_location(
        origins, directions, multiple_hits=True
    )
    embree_heights = locations @ grid.frame[-1] - low
    counts = np.diff(hits.offsets)
    embree_counts = np.bincount(ray_ids, minlength=len(origins))
    same = counts == embree_counts
    assert counts.sum() > 2 * len(origins) * 0.3  # the shape covers a good part of the grid
    assert same.mean() > 0.99
    order = np.lexsort((embree_heights, ray_ids))
    embree_sorted = np.split(embree_heights[order], np.cumsum(embree_counts)[:-1])
    for r in np.flatnonzero(same):
        mine = hits.heights[hits.offsets[r] : hits.offsets[r + 1]]
        np.testing.assert_allclose(mine, embree_sorted[r], atol=1e-5 * solid.diagonal)


def test_a_ray_count_must_be_a_whole_positive_number():
    assert RayGrid((0, 0, 1), 64.0).counts.tolist() == [64, 64]
    for bad in (64.9, 0, -3, "64", True, (32,), (32, 16, 8)):
        with pytest.raises(ConfigError, match="does not fit a 3D shape"):
            RayGrid((0, 0, 1), bad)
