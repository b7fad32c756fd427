"""The compiled batch kernels of issue 11 against the NumPy formulations they replaced.

Each kernel is compared with its reference on batches of large random
deformations (folded, partly inverted shapes, so no branch is left out). The
tolerance is 1e-10 relative unless a test says why not; heights near 0 are
compared with an absolute tolerance of 1e-12 x the shape's size instead,
because their relative error is meaningless there.
"""

from __future__ import annotations

import numpy as np
import pytest

from supportless.energies.overhang import VARIANTS
from supportless.framework.problems.energy import DeformationBatch
from supportless.framework.geometry.facets import facet_normals_3d, surface_geometry_3d, surface_geometry_reference
from supportless.framework.problems.limits import Limits, LimitSet
from supportless.framework.registry import ENERGIES
from supportless.energies.raygrid import RayGrid

from solids import box_union, concatenate, make_context

RTOL = 1e-10


def folded_context(alpha_max: float = 45.0):
    """An L-shaped solid with three handles (big random deformations fold it onto itself)."""
    solid = box_union([((0, 0, 0), (3, 1, 1)), ((0, 0, 1), (1, 1, 3))], refine=0.5)
    return make_context(solid, [(2.5, 0.5, 0.5), (0.5, 0.5, 0.5), (0.5, 0.5, 2.5)], alpha_max=alpha_max)


def random_parameters(context, count=12, seed=0, scale=1.5):
    X = np.random.default_rng(seed).uniform(-scale, scale, size=(count, context.rig.num_parameters))
    X[0] = 0.0
    return X


@pytest.mark.parametrize("up", [(0.0, 0.0, 1.0), (0.3, -0.5, 0.8)])
def test_fused_facet_geometry_equals_numpy(up):
    context = folded_context()
    rig = context.rig
    up = np.asarray(up) / np.linalg.norm(up)
    V = DeformationBatch(context, random_parameters(context)).surface_vertices
    F = np.ascontiguousarray(rig.surface_faces, dtype=np.int64)
    expected = surface_geometry_reference(V, F, up)
    # The kernel reads the first s rows of a longer array (the batch's surface-first skinning).
    padded = np.concatenate([V, np.full((len(V), 5, 3), np.nan)], axis=1)
    got = (facet_normals_3d(padded, F), *surface_geometry_3d(padded, V.shape[1], F, up))
    size = float(np.ptp(V, axis=1).max())
    for name, a, b in zip(("normals", "areas", "n . d_p", "vertex heights", "facet heights"), got, expected):
        assert a.shape == b.shape, name
        atol = 1e-12 * size if "heights" in name else 1e-14
        np.testing.assert_allclose(a, b, rtol=RTOL, atol=atol, err_msg=name)
    assert np.all(got[3].min(axis=1) == 0.0)  # the plate is through each shape's lowest vertex


def test_a_degenerate_facet_has_a_zero_normal_and_area():
    V = np.array([[[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]]])
    F = np.array([[0, 1, 2], [0, 1, 3]], dtype=np.int64)
    areas, up_dot, _, _ = surface_geometry_3d(V, 4, F, np.array([0.0, 0.0, 1.0]))
    normals = facet_normals_3d(V, F)
    assert areas[0, 0] == 0.0 and np.all(normals[0, 0] == 0.0) and up_dot[0, 0] == 0.0
    np.testing.assert_allclose(normals[0, 1], [0, 0, 1])
    np.testing.assert_allclose(areas[0, 1], 0.5)


@pytest.mark.parametrize("variant", VARIANTS)
def test_compiled_overhang_sum_equals_numpy(variant):
    """Summation order differs (sequential against NumPy's pairwise sums): 1e-10 relative holds with room."""
    context = folded_context()
    energy = ENERGIES.create("overhang", context, variant=variant, margin=5.0)
    batch = DeformationBatch(context, random_parameters(context, seed=2))
    got, expected = energy(batch), energy.reference(batch)
    assert np.count_nonzero(expected) >= 3, expected  # the comparison sees real values
    np.testing.assert_allclose(got, expected, rtol=RTOL, atol=1e-15)


@pytest.mark.parametrize("variant", VARIANTS)
def test_the_overhang_from_the_rows_equals_the_sum_over_the_shared_geometry_bit_for_bit(variant):
    """A batch whose terms read no facet geometry gets the overhang straight from
    its vertices: the same values bit for bit as the sum over the geometry pass,
    on folded shapes, a shape resting on the plate (facets on it are skipped)
    and a shape with a NaN vertex (the NaN goes where the geometry path sends it)."""
    from supportless.energies.overhang import _overhang_from_rows, _overhang_sums
    from supportless.framework.geometry.facets import surface_heights_3d

    context = folded_context()
    energy = ENERGIES.create("overhang", context, variant=variant, margin=5.0)
    X = random_parameters(context, seed=2)
    rows = DeformationBatch(context, X, skin_volume=True).surface_rows.copy()
    rows[3, 5] = np.nan
    s = len(context.rig.surface_vertex_ids)
    F = np.ascontiguousarray(energy.faces, dtype=np.int64)
    up = np.ascontiguousarray(context.printer.up, dtype=np.float64)
    areas, up_dot, vertex_heights, facet_heights = surface_geometry_3d(rows, s, F, up)
    args = (energy.tau, energy.plate_tolerance, VARIANTS.index(variant))
    expected = _overhang_sums(areas, up_dot, facet_heights, *args)
    got = _overhang_from_rows(rows, surface_heights_3d(rows, s, up), F, up, *args)
    assert np.array_equal(got, expected, equal_nan=True)
    assert np.count_nonzero(expected[~np.isnan(expected)]) >= 3 and (facet_heights[0] <= energy.plate_tolerance).any()
    assert np.array_equal(surface_heights_3d(rows, s, up), vertex_heights, equal_nan=True)
    # The energy takes that path only while no term has asked for the geometry.
    fresh = DeformationBatch(context, X)
    from_rows = energy(fresh)
    assert not fresh.has_facet_geometry
    fresh.facet_areas
    assert fresh.has_facet_geometry and np.array_equal(energy(fresh), from_rows)


def test_the_surface_first_skinning_is_the_same_deformation():
    context = folded_context()
    rig = context.rig
    X = random_parameters(context, seed=3)
    apart = DeformationBatch(context, X)
    together = DeformationBatch(context, X, skin_volume=True)
    order, position = rig.surface_first
    assert np.array_equal(order[: len(rig.surface_vertex_ids)], rig.surface_vertex_ids)
    assert np.array_equal(order[position], np.arange(len(order)))
    np.testing.assert_allclose(together.surface_vertices, apart.surface_vertices, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(together.volume_vertices, apart.volume_vertices, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(together.surface_rows[:, len(order) - 1], apart.volume_vertices[:, order[-1]], atol=1e-13)


def test_the_limits_read_the_surface_first_skinning_as_the_volume():
    context = folded_context()
    limit_set = LimitSet(context, Limits(), overlap=ENERGIES.create("intersection", context))
    assert limit_set.reads_volume
    X = random_parameters(context, seed=4, scale=0.4)
    apart = limit_set.measure(DeformationBatch(context, X))
    together = limit_set.measure(DeformationBatch(context, X, skin_volume=True))
    assert set(apart) == set(Limits().active)
    for name in apart:
        assert np.count_nonzero(apart[name]) >= 2 or name == "overlap", name
        np.testing.assert_allclose(together[name], apart[name], rtol=RTOL, atol=1e-14, err_msg=name)


def test_the_overlap_from_the_surface_rows_equals_the_numpy_plane_path():
    """Same rays, same hits: the grid-plane coordinates are computed in the kernel
    instead of by NumPy's product. Both are snapped to 2^-16 grid units before any
    test, so a last-bit difference of the product could flip a hit only for a
    vertex within 1e-16 of a snapping midpoint; the batch here has none (the
    values agree to 1e-12, and the coordinates themselves to 1e-15)."""
    from supportless.energies.overlap_cast import _plane_coordinates

    context = folded_context()
    energy = ENERGIES.create("intersection", context)
    batch = DeformationBatch(context, random_parameters(context, seed=5), skin_volume=True)
    rows, heights = batch.surface_rows, batch.vertex_heights
    assert rows.shape[1] > heights.shape[1]  # the interior rows follow the surface
    got = energy.grid.overlap(rows, energy.faces, heights)
    expected = energy.grid.overlap_reference(rows, energy.faces, heights)
    assert np.count_nonzero(expected) >= 3, expected
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=0.0)
    axes = np.ascontiguousarray(energy.grid.frame[:-1])
    plane = _plane_coordinates(rows[1], heights.shape[1], axes)
    np.testing.assert_allclose(plane, batch.surface_vertices[1] @ axes.T, rtol=0.0, atol=1e-15 * np.abs(rows).max())


@pytest.mark.parametrize("dim", [2, 3])
def test_the_grid_from_the_rows_equals_the_two_pass_setup_bit_for_bit(dim):
    """The one-axis-at-a-time grid setup the cast uses against the plane
    coordinates then the snapping: the same grid coordinates, origin, spacing
    and cell area, bit for bit, also for a shape flat along one axis."""
    from supportless.energies.overlap_cast import _grid_from_rows, _plane_coordinates
    from supportless.energies.ray_kernels import grid_setup
    from supportless.energies.raygrid import print_frame

    rng = np.random.default_rng(dim)
    counts = np.array([64, 48][: dim - 1], dtype=np.int64)
    tilted = np.ascontiguousarray(print_frame(rng.normal(size=dim), 0.4 if dim == 3 else 0.0)[:-1])
    upright = np.ascontiguousarray(print_frame(np.eye(dim)[-1])[:-1])  # e_u is the first world axis
    flat = rng.normal(size=(300, dim))
    flat[:, 0] = 0.5  # no extent along e_u: a zero spacing
    for W, axes in ((rng.normal(size=(500, dim)) * 7.0, tilted), (flat, upright)):
        for count in (len(W), len(W) - 37):
            expected = grid_setup(_plane_coordinates(W, count, axes), counts)
            got = _grid_from_rows(W, count, axes, counts)
            for a, b in zip(got, expected):
                assert np.array_equal(np.asarray(a), np.asarray(b))
        if axes is upright:
            assert got[2][0] == 0.0 and (got[0][:, 0] == -1.0).all()


def test_the_overlap_rejects_heights_that_do_not_fit_the_rows():
    context = folded_context()
    energy = ENERGIES.create("intersection", context)
    batch = DeformationBatch(context, random_parameters(context, count=2))
    with pytest.raises(ValueError, match="surface rows"):
        energy.grid.overlap(batch.surface_vertices[:, :5], energy.faces, batch.vertex_heights)


def test_the_quartic_rotation_trace_equals_the_jacobi_sweeps_and_the_svd():
    """Near-rigid blocks (the common case), random ones, and the degenerate ones
    that take the Jacobi fallback (a reflection: a triple largest root; zero;
    rank one). Errors are relative to the block's largest entry: 1e-13 (both
    methods are backward stable; measured 1e-14)."""
    from supportless.energies.arap import _max_rotation_trace_3d, _max_rotation_trace_jacobi

    rng = np.random.default_rng(0)
    S = rng.normal(size=(600, 3, 3))
    S[:200] = np.eye(3) + 1e-3 * rng.normal(size=(200, 3, 3))
    S[200:210] = np.diag([1.0, 1.0, -1.0])
    S[210:220] = 0.0
    S[220:230] = np.outer([1.0, 2.0, 3.0], [0.5, 0.1, 2.0])
    S[230:240] = np.diag([2.0, 1.0, 1e-9])
    sigma = np.linalg.svd(S, compute_uv=False)
    expected = sigma[:, 0] + sigma[:, 1] + np.sign(np.linalg.det(S)) * sigma[:, 2]
    scale = np.maximum(np.abs(S).reshape(len(S), -1).max(axis=1), 1e-300)
    fast, sweeps = _max_rotation_trace_3d(S), _max_rotation_trace_jacobi(S)
    assert np.max(np.abs(fast - expected) / scale) < 1e-13
    assert np.max(np.abs(fast - sweeps) / scale) < 1e-13
    np.testing.assert_allclose(fast[200:210], 1.0, rtol=1e-12)  # the reflection: its best rotation keeps trace 1


def test_arap_with_the_quartic_equals_arap_with_the_sweeps():
    """The energy cancels (quadratic - rotated + rest): a 1e-15 error per block
    becomes ~1e-13 of the energy for the near-rest batch; 1e-10 relative holds."""
    from supportless.energies import arap

    context = folded_context()
    energy = ENERGIES.create("arap", context, clusters=8)
    batch = DeformationBatch(context, random_parameters(context, seed=6, scale=0.05))
    T = batch.transforms
    S = np.ascontiguousarray((energy.covariance @ T).reshape(-1, 3, 3))
    got = energy.unclamped(batch)
    rotated = arap._max_rotation_trace_jacobi(S).reshape(len(T), -1).sum(axis=1)
    quadratic = 0.5 * np.einsum("pcd,pcd->p", T, energy.laplacian @ T)
    expected = (quadratic - rotated + energy.rest_term) * energy.scale
    assert np.all(expected[1:] > 1e-8), expected
    np.testing.assert_allclose(got[1:], expected[1:], rtol=RTOL)
    assert abs(got[0]) < 1e-13  # the rest pose


def test_the_written_out_3d_limit_kernels_equal_the_generic_ones():
    """Same loops, the dimension written out; ``fastmath`` may reorder the sums
    (the centre, the covariance, the total volume) and the 3D deviation's rotation
    is Horn's quaternion, not the SVD: 1e-10 relative holds with room (4e-14 seen)."""
    from supportless.framework.problems.limit_kernels import (
        _aligned_deviations_3d,
        _aligned_deviations_any,
        _element_limits_3d,
        _element_limits_any,
    )

    context = folded_context()
    limit_set = LimitSet(context, Limits(), overlap=ENERGIES.create("intersection", context))
    batch = DeformationBatch(context, random_parameters(context, seed=7, scale=2.0), skin_volume=True)
    W = batch.surface_first_vertices
    rest = limit_set._rest_centred
    deviation = _aligned_deviations_3d(W, rest)
    assert np.count_nonzero(deviation[1:]) == len(W) - 1
    np.testing.assert_allclose(deviation, _aligned_deviations_any(W, rest), rtol=RTOL, atol=1e-13)
    gauge = limit_set._surface_first_gauge
    arrays = (W, gauge.edges, gauge._inverse_squared_lengths, gauge.elements, gauge._inverse_volumes)
    got, expected = _element_limits_3d(*arrays), _element_limits_any(*arrays)
    assert np.any(expected[1] < 0)  # some shapes turn an element inside out
    for a, b in zip(got, expected):
        np.testing.assert_allclose(a, b, rtol=RTOL, atol=1e-13)


def test_the_overlap_of_two_crossing_boxes_is_their_intersection():
    """Two unit boxes overlapping in a 0.5 x 0.5 x 1 block: the exact value is 0.25
    (the grid resolves it to its cell size: within 2 %). Against the NumPy-plane
    path to 1e-12: the plane coordinates' last bit moves the cell area's."""
    from supportless.energies.raygrid import RayGrid
    a = box_union([((0, 0, 0), (1, 1, 1))])
    b = box_union([((0.5, 0.5, 0), (1.5, 1.5, 1))])
    V = np.concatenate([a.vertices[np.unique(a.boundary)], b.vertices[np.unique(b.boundary)]])
    ia, la = np.unique(a.boundary, return_inverse=True)
    ib, lb = np.unique(b.boundary, return_inverse=True)
    F = np.concatenate([la.reshape(a.boundary.shape), lb.reshape(b.boundary.shape) + len(ia)])
    grid = RayGrid((0.0, 0.0, 1.0), 64)
    heights = (V[:, 2] - V[:, 2].min())[None]
    got = grid.overlap(V[None], F, heights)
    np.testing.assert_allclose(got, grid.overlap_reference(V[None], F, heights), rtol=1e-12, atol=0)
    np.testing.assert_allclose(got, [0.25], rtol=0.02)


def test_the_written_out_triangle_boxes_equal_a_brute_force_count():
    """Each facet's candidate grid points by NumPy (ceil of the corners' minimum,
    floor of their maximum, clipped to the grid), and their total."""
    from supportless.energies.overlap_cast import _plane_coordinates
    from supportless.energies.ray_kernels import candidate_boxes, grid_setup

    context = folded_context()
    energy = ENERGIES.create("intersection", context)
    batch = DeformationBatch(context, random_parameters(context, count=3, seed=9))
    faces = np.ascontiguousarray(energy.faces, dtype=np.int64)
    nu, nv = (int(n) for n in energy.grid.counts)
    for p in range(3):
        plane = _plane_coordinates(batch.surface_vertices[p], batch.surface_vertices.shape[1], np.ascontiguousarray(energy.grid.frame[:-1]))
        g = grid_setup(plane, energy.grid.counts)[0]
        boxes, total, _ = candidate_boxes(g, faces, nu, nv)
        corners = g[faces]  # (f, 3, 2)
        expected = np.stack([
            np.maximum(0, np.ceil(corners[..., 0].min(axis=1))),
            np.minimum(nu - 1, np.floor(corners[..., 0].max(axis=1))),
            np.maximum(0, np.ceil(corners[..., 1].min(axis=1))),
            np.minimum(nv - 1, np.floor(corners[..., 1].max(axis=1))),
        ], axis=1).astype(np.int64)
        assert np.array_equal(boxes, expected)
        width, height = expected[:, 1] - expected[:, 0] + 1, expected[:, 3] - expected[:, 2] + 1
        assert total == int(np.sum(np.where((width > 0) & (height > 0), width * height, 0))) > 0


# The overlap cast restricted to the rays entered twice (energies/overlap_cast.py).


def _entering_per_ray(grid, V, F, heights):
    """Brute force: the entering hits of every ray of a full cast."""
    hits = grid.hits(V, F, heights)
    ray_of_hit = np.repeat(np.arange(grid.ray_count), np.diff(hits.offsets))
    return np.bincount(ray_of_hit[hits.entering], minlength=grid.ray_count)


def _silhouette_counts(grid, V, F, heights):
    from supportless.energies.overlap_cast import _entering_counts, _plane_coordinates, edge_table
    from supportless.energies.ray_kernels import candidate_boxes, grid_setup

    faces = np.ascontiguousarray(F, dtype=np.int64)
    plane = _plane_coordinates(np.ascontiguousarray(V, dtype=float), len(V), np.ascontiguousarray(grid.frame[:-1]))
    g = grid_setup(plane, grid.counts)[0]
    nu, nv = (int(n) for n in grid.counts)
    down = candidate_boxes(g, faces, nu, nv)[2]
    return _entering_counts(g, down, edge_table(faces), nu, nv)[:, :nu].ravel()


def test_the_edge_table_pairs_every_edge_of_a_closed_surface_with_two_opposite_facets():
    F = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])  # a tetrahedron's outward facets
    from supportless.energies.overlap_cast import edge_table

    edges, twins, sign, offsets, incident, forward = edge_table(F)
    assert edges.tolist() == [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]
    assert np.diff(offsets).tolist() == [2] * 6
    for e, (i, j) in enumerate(edges):
        facets = incident[offsets[e]:offsets[e + 1]]
        assert all(i in F[f] and j in F[f] for f in facets)
        assert sorted(forward[offsets[e]:offsets[e + 1]].tolist()) == [False, True]
        assert sorted(twins[e].tolist()) == sorted(facets.tolist())
        # The first twin runs lower -> higher index where sign is +1.
        corners = F[twins[e, 0]].tolist()
        runs_up = corners[(corners.index(i) + 1) % 3] == j
        assert sign[e] == (1 if runs_up else -1)
    # An edge with three facets (or two running the same way) is left to the general path.
    edges, twins, *_ = edge_table(np.vstack([F, [[0, 1, 2]]]))
    assert (twins[(edges == [0, 1]).all(axis=1)] == -1).all() and (twins[(edges == [0, 3]).all(axis=1)] >= 0).all()


@pytest.mark.parametrize("twist", [0.0, None])
def test_the_silhouette_count_is_the_entering_hits_of_every_ray(twist):
    """Counted from the silhouette edges alone, the down-facing facets over each
    ray equal the entering hits of a full cast, ray by ray: on folded random
    deformations, and on an unturned grid through the vertices and along the
    edges of axis-aligned boxes (every tie of the fill rule)."""
    from supportless.energies.raygrid import GRID_TWIST

    angle = GRID_TWIST if twist is None else twist
    context = folded_context()
    batch = DeformationBatch(context, random_parameters(context, count=8, seed=3))
    F = context.rig.surface_faces
    cases = [(batch.surface_vertices[p], batch.vertex_heights[p]) for p in range(8)]
    two = box_union([((0, 0, 0), (2, 2, 1)), ((0, 0, 1), (1, 1, 3))], refine=0.5)
    used, local = np.unique(two.boundary, return_inverse=True)
    boxes_V, boxes_F = two.vertices[used], local.reshape(two.boundary.shape)
    # A box floating over another, its bottom's edge at y = 1.5: on a row of the
    # unturned 3-, 9- and 15-ray grids over y in [0, 3], a horizontal silhouette
    # edge through grid points (where the crossing rule's half-open rows matter).
    floating = concatenate(box_union([((0, 0, 0), (2, 2, 1))]), box_union([((0, 1.5, 2), (2, 3, 3))]))
    used, local = np.unique(floating.boundary, return_inverse=True)
    float_V, float_F = floating.vertices[used], local.reshape(floating.boundary.shape)
    for resolution in (3, 9, 15):
        grid = RayGrid((0.0, 0.0, 1.0), resolution, twist=angle)
        heights = float_V[:, 2] - float_V[:, 2].min()
        expected = _entering_per_ray(grid, float_V, float_F, heights)
        assert np.array_equal(_silhouette_counts(grid, float_V, float_F, heights), expected), resolution
        if resolution > 3:
            assert expected.max() == 2  # rays under both bottoms
    tested = 0
    for resolution in (4, 7, 16, 64):
        grid = RayGrid((0.0, 0.0, 1.0), resolution, twist=angle)
        for V, heights in cases:
            got = _silhouette_counts(grid, V, F, heights)
            assert np.array_equal(got, _entering_per_ray(grid, V, F, heights)), resolution
            tested += int((got >= 2).sum())
        # Folded over a box: a stack of boxes seen from below enters each ray twice.
        tilted = boxes_V @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float).T
        for V in (boxes_V, tilted):
            heights = V[:, 2] - V[:, 2].min()
            assert np.array_equal(_silhouette_counts(grid, V, boxes_F, heights), _entering_per_ray(grid, V, boxes_F, heights))
    assert tested > 100  # rays entered twice or more were there to count


def test_the_overlap_cast_at_the_rays_entered_twice_equals_the_full_cast_bit_for_bit():
    from supportless.energies.overlap_cast import overlap_batch_rows

    context = folded_context()
    energy = ENERGIES.create("intersection", context)
    X = random_parameters(context, count=40, seed=11)
    batch = DeformationBatch(context, X, skin_volume=True)
    rows, heights = batch.surface_rows, batch.vertex_heights
    faces = np.ascontiguousarray(energy.faces, dtype=np.int64)
    axes = np.ascontiguousarray(energy.grid.frame[:-1])
    culled = overlap_batch_rows(rows, heights.shape[1], axes, heights, faces, energy.grid.counts, energy.edges)
    full = overlap_batch_rows(rows, heights.shape[1], axes, heights, faces, energy.grid.counts)
    assert np.count_nonzero(full) >= 10, full
    assert np.array_equal(culled, full)
    # The energy goes through the restricted cast.
    assert np.array_equal(energy.grid.overlap(rows, energy.faces, heights), full)
    # Both shortcuts of the restricted sweep were on trial: rays of 4 hits and
    # rays of more that reach depth 2 (sorted and swept) or do not (skipped).
    deep, shallow = {4: 0, 6: 0}, {4: 0, 6: 0}
    for p in range(len(X)):
        hits = energy.grid.hits(rows[p, :heights.shape[1]], faces, heights[p])
        for start, stop in zip(hits.offsets[:-1], hits.offsets[1:]):
            if stop - start >= 4:
                depth = np.cumsum(np.where(hits.entering[start:stop], 1, -1))[:-1]
                reached = bool(((depth >= 2) & (np.diff(hits.heights[start:stop]) > 0)).any())
                (deep if reached else shallow)[4 if stop - start == 4 else 6] += 1
    assert min(deep.values()) >= 20 and min(shallow.values()) >= 20, (deep, shallow)


def test_the_overlap_cast_of_an_open_surface_falls_back_to_the_full_cast():
    """With a facet missing, a ray through the hole under a down-facing one is
    left more often than entered: more hits than the room a closed surface
    gives it. The restricted cast sees that and takes the full cast (every
    seventh facet removed in turn; the overflow is seen in at least 5 shapes)."""
    from supportless.energies import overlap_cast
    from supportless.energies.ray_kernels import candidate_boxes, grid_setup

    context = folded_context()
    energy = ENERGIES.create("intersection", context)
    batch = DeformationBatch(context, random_parameters(context, count=12, seed=11), skin_volume=True)
    rows, heights = batch.surface_rows, batch.vertex_heights
    faces = np.ascontiguousarray(energy.faces, dtype=np.int64)
    axes = np.ascontiguousarray(energy.grid.frame[:-1])
    counts = energy.grid.counts
    nu, nv = (int(n) for n in counts)
    overflowed = 0
    for hole in range(0, len(faces), 7):
        open_faces = np.delete(faces, hole, axis=0)
        table = overlap_cast.edge_table(open_faces)
        culled = overlap_cast.overlap_batch_rows(rows, heights.shape[1], axes, heights, open_faces, counts, table)
        full = overlap_cast.overlap_batch_rows(rows, heights.shape[1], axes, heights, open_faces, counts)
        assert np.array_equal(culled, full), hole
        for p in range(len(rows)):
            g = grid_setup(overlap_cast._plane_coordinates(rows[p], heights.shape[1], axes), counts)[0]
            boxes, _, down = candidate_boxes(g, open_faces, nu, nv)
            first, rays, m, summed = overlap_cast._slots_of_rays(
                overlap_cast._entering_differences(g, down, table, nu, nv), nu, nv)
            kept, k = overlap_cast._facets_over(boxes, summed)
            slots = overlap_cast._rasterise_into_slots(g, heights[p], open_faces, nu, boxes, kept, k, first)
            overflowed += overlap_cast._deep_sum(*slots, first, rays, m, down, nu)[1]
    assert overflowed >= 5


def _skinning_inputs(dim, n, m, P, seed=0):
    """A random LBS matrix (weights rows summing to 1, homogeneous coordinates) and P transform stacks."""
    from supportless.framework.rigging import skinning

    rng = np.random.default_rng(seed)
    W = rng.random((n, m))
    W /= W.sum(axis=1, keepdims=True)
    M = skinning.lbs_matrix(rng.normal(size=(n, dim)), W)
    X = rng.uniform(-1.0, 1.0, size=(P, m * skinning.dofs_per_handle(dim)))
    return M, skinning.transforms(X, rng.normal(size=(m, dim)))


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("P", [1, 200])
# 11 handles on 1609 vertices is the bunny proxy; 130 and 65 vertices leave a partial block of the kernel.
@pytest.mark.parametrize("n, m", [(1609, 11), (130, 3), (65, 1)])
def test_the_compiled_skinning_equals_matmul(dim, P, n, m):
    """The blocked kernel sums the (d+1) m products in another order than BLAS: 1e-12 relative."""
    from supportless.framework.rigging import skinning

    M, T = _skinning_inputs(dim, n, m, P)
    got, expected = skinning.deform(M, T), np.matmul(M, T)
    assert got.shape == expected.shape == (P, n, dim) and got.dtype == np.float64 and got.flags.c_contiguous
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


def test_the_compiled_skinning_takes_strided_and_unaligned_widths():
    """A non-contiguous M and T are copied in; a width that is no multiple of 4 in 3D
    (not an LBS matrix, but a valid product) takes the generic kernel."""
    from supportless.framework.rigging import skinning

    M, T = _skinning_inputs(3, 300, 4, 7, seed=1)
    Mf = np.asfortranarray(M)
    wide = np.zeros(T.shape[:2] + (6,))
    wide[..., ::2] = T
    Ts = wide[..., ::2]
    assert not Mf.flags.c_contiguous and not Ts.flags.c_contiguous
    np.testing.assert_allclose(skinning.deform(Mf, Ts), np.matmul(M, T), rtol=1e-12, atol=1e-12 * np.abs(M).max())
    odd = np.random.default_rng(2).normal(size=(70, 10))
    Todd = np.random.default_rng(3).normal(size=(5, 10, 3))
    np.testing.assert_allclose(skinning.deform(odd, Todd), np.matmul(odd, Todd), rtol=1e-12, atol=1e-12 * 10)


def test_the_skinning_keeps_matmuls_types_and_shapes_elsewhere():
    """float32 stays float32, an integer product stays exact, an unbatched T gives (n, d),
    and a width mismatch is matmul's error."""
    from supportless.framework.rigging import skinning

    M, T = _skinning_inputs(3, 50, 2, 3)
    single = skinning.deform(M.astype(np.float32), T.astype(np.float32))
    assert single.dtype == np.float32
    np.testing.assert_allclose(single, np.matmul(M, T), rtol=1e-5, atol=1e-5 * np.abs(M).max())
    assert skinning.deform(M.astype(np.float32), T).dtype == np.float64
    np.testing.assert_allclose(skinning.deform(M.astype(np.float32), T), np.matmul(M.astype(np.float32), T), rtol=1e-12, atol=1e-12)
    Mi, Ti = np.arange(12).reshape(3, 4), np.arange(24).reshape(2, 4, 3)
    assert np.array_equal(skinning.deform(Mi, Ti), np.matmul(Mi, Ti))
    assert skinning.deform(M, T[0]).shape == (50, 3)
    with pytest.raises(ValueError):
        skinning.deform(M, T[:, 1:])


@pytest.mark.parametrize("count", [12, 70])
def test_the_element_pass_over_tetrahedra_equals_the_edge_list(count):
    """The strain from each element's six edges, with a block of LANES shapes in the
    vector lanes (both counts leave a partial block), against the generic
    edge-list kernel: the same products, fused differently."""
    from supportless.framework.problems.limit_kernels import LANES, _element_limits_any, tet_limits

    context = folded_context()
    limit_set = LimitSet(context, Limits(), overlap=ENERGIES.create("intersection", context))
    batch = DeformationBatch(context, random_parameters(context, count=count, seed=7, scale=2.0), skin_volume=True)
    W = batch.surface_first_vertices
    for gauge, V in ((limit_set._surface_first_gauge, W), (limit_set.gauge, batch.volume_vertices)):
        assert gauge._tet_edges is not None and count % LANES != 0
        expected = _element_limits_any(V, gauge.edges, gauge._inverse_squared_lengths, gauge.elements, gauge._inverse_volumes)
        got = tet_limits(V, gauge.elements, gauge._inverse_volumes, gauge._tet_edges)
        assert np.any(expected[1] < 0) and np.all(expected[0] > 0)
        for a, b in zip(got, expected):
            np.testing.assert_allclose(a, b, rtol=RTOL, atol=1e-13)
        for a, b in zip(gauge.measure(V), expected):
            np.testing.assert_allclose(a, b, rtol=RTOL, atol=1e-13)


def test_the_element_gauge_keeps_the_edge_list_where_the_elements_do_not_cover_it():
    """A flat element (dropped) whose edges no kept element has, and triangles: no
    element table, the edge-list kernel. (A kept element with a dropped zero-length
    edge also has none; a solid element's edges are rarely that short.)"""
    from supportless.framework.problems.limit_kernels import _element_limits_any
    from supportless.framework.problems.limits import ElementGauge

    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [2, 2, 0]])
    one = np.array([[0, 1, 2, 3]])
    assert ElementGauge(V, one)._tet_edges is not None
    # Corner 4 lies in the plane z = 0 with 0, 1, 2: a flat element, edges 1-4 and 2-4 only in it.
    flat = ElementGauge(V, np.array([[0, 1, 2, 3], [0, 1, 4, 2]]))
    assert len(flat.elements) == 1 and flat._tet_edges is None
    deformed = (V * [1.1, 0.9, 1.0])[None]
    expected = _element_limits_any(deformed, flat.edges, flat._inverse_squared_lengths, flat.elements, flat._inverse_volumes)
    for a, b in zip(flat.measure(deformed), expected):
        np.testing.assert_allclose(a, b, rtol=RTOL)
    assert expected[0][0] > 0.1  # edge 1-4 (along x and y) still counts
    # Two corners at one position: the element with both is flat and its zero-length edge dropped.
    twin = ElementGauge(np.vstack([V, V[3:4]]), np.array([[0, 1, 2, 3], [0, 1, 2, 5], [0, 3, 1, 5]]))
    assert len(twin.elements) == 2 and twin._tet_edges is not None
    assert ElementGauge(V[:3, :2], np.array([[0, 1, 2]]))._tet_edges is None


def test_the_quaternion_rotation_equals_the_kabsch_svd():
    """Horn's quaternion against the SVD with the reflection fix (numpy), on noisy
    rotated point sets, flattened ones and reflected ones (the best proper rotation
    then); a symmetric H (the rest pose) gives the identity exactly."""
    from scipy.spatial.transform import Rotation

    from supportless.framework.problems.limit_kernels import _optimal_rotation

    rng = np.random.default_rng(5)
    for trial in range(300):
        r = rng.normal(size=(40, 3)) * rng.uniform(0.05, 1.0, 3)
        r -= r.mean(axis=0)
        w = r @ Rotation.random(random_state=trial).as_matrix().T + rng.uniform(0.0, 0.3) * rng.normal(size=r.shape)
        if trial % 3 == 0:
            w[:, 2] = -w[:, 2]
        H = r.T @ w
        U, _, Vt = np.linalg.svd(H)
        fix = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
        expected = Vt.T @ fix @ U.T
        got = _optimal_rotation(H)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got @ got.T, np.eye(3), rtol=0, atol=1e-14)
        assert np.linalg.det(got) > 0
    assert np.array_equal(_optimal_rotation(r.T @ r), np.eye(3))


def test_a_stack_scratch_has_a_positive_size():
    from supportless.framework.plumbing.scratch import stack_doubles

    with pytest.raises(ValueError):
        stack_doubles(0)


def test_the_compiled_arap_products_equal_the_broadcast_ones():
    """1/2 tr(T^T L T) and C T per shape against NumPy's broadcast products, on
    large random transforms (3D and 2D): to 1e-12 relative (the sums reassociate)."""
    from supportless.energies.arap import _quadratic_and_covariances

    for context in (folded_context(), make_context(box_union([((0, 0), (3, 1)), ((0, 1), (1, 3))], refine=0.5), [(2.5, 0.5), (0.5, 0.5), (0.5, 2.5)])):
        arap = ENERGIES.create("arap", context)
        T = DeformationBatch(context, random_parameters(context, count=9, seed=4)).transforms
        quadratic, S = _quadratic_and_covariances(arap.laplacian, arap.covariance, np.ascontiguousarray(T))
        expected_quadratic = 0.5 * np.einsum("pcd,pcd->p", T, arap.laplacian @ T)
        np.testing.assert_allclose(quadratic, expected_quadratic, rtol=1e-12, atol=0.0)
        expected_S = arap.covariance @ T
        np.testing.assert_allclose(S, expected_S, rtol=0.0, atol=1e-12 * np.abs(expected_S).max())
