"""Volume mesh, handles, weights, interpolation and the cache, in 2D and 3D."""

import json
import warnings

import numpy as np
import pytest
import trimesh
from scipy.spatial import Delaunay

from supportless.framework.plumbing.cache import Cache, digest
from supportless.framework.errors import HandleError, SupportlessError
from supportless.framework.rigging.handles import Handles, farthest_point_handles, read_handles, write_handles
from supportless.framework.geometry.solid import simplex_volumes
from supportless.framework.rigging.volume import VolumeOptions, interpolate_weights, solid_from_elements, tetrahedralize
from supportless.framework.rigging.weights import bbw_weights, handle_vertices


@pytest.fixture(scope="module")
def box_solid():
    box = trimesh.creation.box(extents=(4.0, 2.0, 1.0))
    return tetrahedralize(box.vertices, box.faces, VolumeOptions(edge_length=0.15))


@pytest.fixture(scope="module")
def grid_box():
    """The same box as a structured tet grid: deterministic, unlike fTetWild."""
    from solids import box_union

    return box_union([((-2.0, -1.0, -0.5), (2.0, 1.0, 0.5))], refine=0.25)


@pytest.fixture(scope="module")
def square_solid():
    g = np.linspace(0.0, 1.0, 9)
    P = np.array([(x, y) for x in g for y in g])
    return solid_from_elements(P, Delaunay(P).simplices)


def test_tet_mesh_is_positive_and_boundary_outward(box_solid):
    assert box_solid.dim == 3
    assert (simplex_volumes(box_solid.vertices, box_solid.elements) > 0).all()
    np.testing.assert_allclose(box_solid.volume, 8.0, rtol=1e-3)
    # Divergence theorem over the boundary: sum A (n . c) / 3 = +volume when outward.
    tri = box_solid.vertices[box_solid.boundary]
    scaled_normal = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flux = (scaled_normal * tri.mean(1)).sum() / 3.0
    np.testing.assert_allclose(flux, box_solid.volume, rtol=1e-9)


def test_2d_boundary_runs_counter_clockwise(square_solid):
    E = square_solid.vertices[square_solid.boundary]
    # Shoelace over boundary edges: positive for counter-clockwise.
    area = 0.5 * np.sum(E[:, 0, 0] * E[:, 1, 1] - E[:, 1, 0] * E[:, 0, 1])
    np.testing.assert_allclose(area, 1.0)


@pytest.mark.parametrize("which", ["box_solid", "grid_box", "square_solid"])
def test_bbw_weights_properties(which, request):
    solid = request.getfixturevalue(which)
    handles = farthest_point_handles(solid.vertices, 4)
    W = bbw_weights(solid, handles)
    np.testing.assert_allclose(W.sum(1), 1.0, atol=1e-12)
    assert W.min() >= 0.0 and W.max() <= 1.0
    for j, ids in enumerate(handle_vertices(solid, handles)):
        np.testing.assert_array_equal(W[ids, j], 1.0)


def test_bone_constrains_vertices_along_segment(grid_box):
    box_solid = grid_box
    bone = Handles(np.array([[-1.5, 0.0, 0.0], [1.5, 0.0, 0.0]]), np.array([[-0.5, 0.0, 0.0], [1.5, 0.0, 0.0]]))
    ids = handle_vertices(box_solid, bone)
    assert len(ids[0]) >= 3  # a row of vertices, not one point
    W = bbw_weights(box_solid, bone)
    np.testing.assert_array_equal(W[ids[0], 0], 1.0)
    along = box_solid.vertices[ids[0]]
    assert along[:, 0].min() < -1.2 and along[:, 0].max() > -0.8


def test_bones_of_one_skeleton_share_their_joint(grid_box):
    # A chain of two bones meeting at (0, 0, 0), as a .tgf skeleton gives them.
    chain = Handles(np.array([[-1.5, 0.0, 0.0], [0.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 0.0], [1.5, 0.0, 0.0]]))
    first, second = handle_vertices(grid_box, chain)
    shared = np.intersect1d(first, second)
    assert len(shared) >= 1
    assert np.linalg.norm(grid_box.vertices[shared], axis=1).max() < 0.3  # only next to the joint
    W = bbw_weights(grid_box, chain)
    np.testing.assert_allclose(W.sum(1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(W[shared], 0.5)  # split between the two bones, as libigl does
    np.testing.assert_array_equal(W[np.setdiff1d(first, shared), 0], 1.0)
    np.testing.assert_array_equal(W[np.setdiff1d(second, shared), 1], 1.0)
    # Bones that cross without sharing an end are refused.
    crossing = Handles(np.array([[-1.5, 0.0, 0.0], [0.0, -0.75, 0.0]]), np.array([[1.5, 0.0, 0.0], [0.0, 0.75, 0.0]]))
    with pytest.raises(HandleError, match=r"bones 0 and 1 cross at \[0.0, 0.0, 0.0\] without sharing an end"):
        handle_vertices(grid_box, crossing)


@pytest.mark.parametrize("which", ["box_solid", "square_solid"])
def test_interpolated_weights_at_vertices_equal_vertex_weights(which, request):
    solid = request.getfixturevalue(which)
    W = bbw_weights(solid, farthest_point_handles(solid.vertices, 3))
    picks = np.arange(0, len(solid.vertices), 7)
    np.testing.assert_allclose(interpolate_weights(solid, W, solid.vertices[picks]), W[picks], atol=1e-9)


def test_interpolation_outside_uses_nearby_element(grid_box):
    # On the structured grid, not fTetWild's box: how far the weights at the
    # nearest vertex are from those of the point depends on the mesh, and
    # fTetWild's coarse boxes (75 to 142 elements) put that over 0.2 in about
    # 3 % of fresh meshes.
    from supportless.framework.rigging.volume import barycentric

    W = bbw_weights(grid_box, farthest_point_handles(grid_box.vertices, 3))
    outside = np.array([[2.0 + 1e-3, 0.3, 0.1]])
    w = interpolate_weights(grid_box, W, outside)
    np.testing.assert_allclose(w.sum(), 1.0)
    assert (w >= 0).all()
    # Reference: the documented rule by brute force over every element (the
    # least-outside one, its barycentric coordinates clamped and renormalised).
    bary = barycentric(grid_box.vertices[grid_box.elements], np.repeat(outside, len(grid_box.elements), axis=0))
    best = np.argmax(bary.min(axis=1))
    clamped = np.clip(bary[best], 0.0, None)
    reference = (clamped / clamped.sum()) @ W[grid_box.elements[best]]
    np.testing.assert_allclose(w[0], reference, atol=1e-12)
    nearest = np.argmin(np.linalg.norm(grid_box.vertices - outside, axis=1))
    assert np.abs(w[0] - W[nearest]).max() < 0.2


@pytest.mark.parametrize("which", ["grid_box", "square_solid"])
def test_interpolation_of_many_outside_points_follows_the_rule_point_by_point(which, request, monkeypatch):
    """Many points outside (a scan's surface around a coarse proxy), in small chunks:
    each takes, of the 16 elements with the nearest centroids, the least-outside one
    (ties to 1e-12: the lowest index), checked one point at a time with a linear solve."""
    import supportless.framework.rigging.volume as volume
    from scipy.spatial import cKDTree

    solid = request.getfixturevalue(which)
    V, T = solid.vertices, solid.elements
    rng = np.random.default_rng(3)
    low, high = V.min(axis=0), V.max(axis=0)
    points = rng.uniform(low - 0.1 * (high - low), high + 0.1 * (high - low), size=(400, solid.dim))
    # Also points straight out from boundary facets' midpoints, where neighbours tie exactly.
    facets = solid.boundary[:: max(1, len(solid.boundary) // 40)]
    centre = V.mean(axis=0)
    mids = V[facets].mean(axis=1)
    points = np.vstack([points, mids + 0.02 * (mids - centre)])
    W = rng.dirichlet(np.ones(4), size=len(V))
    monkeypatch.setattr(volume, "OUTSIDE_CHUNK", 7)  # several chunks, one ragged
    got = interpolate_weights(solid, W, points)
    outside = volume.containing_element(solid, points) < 0
    assert outside.sum() > 50
    _, near = cKDTree(V[T].mean(axis=1)).query(points, k=16)
    for i in np.flatnonzero(outside):
        least = []
        for e in near[i]:
            corners = V[T[e]]
            rest = np.linalg.solve((corners[1:] - corners[0]).T, points[i] - corners[0])
            least.append(min(1.0 - rest.sum(), rest.min()))
        least = np.array(least)
        e = min(near[i][least >= least.max() - 1e-12])
        corners = V[T[e]]
        rest = np.linalg.solve((corners[1:] - corners[0]).T, points[i] - corners[0])
        clamped = np.clip(np.concatenate([[1.0 - rest.sum()], rest]), 0.0, None)
        np.testing.assert_allclose(got[i], (clamped / clamped.sum()) @ W[T[e]], atol=1e-12)


def test_handle_outside_solid_is_an_error(box_solid):
    with pytest.raises(HandleError, match="handle 1 .* lies outside the solid"):
        handle_vertices(box_solid, Handles.from_points([[0, 0, 0], [9.0, 0, 0]]))


def test_duplicate_handles_are_an_error(box_solid):
    # Both handles sit next to one vertex, a millionth of the spacing apart
    # towards the centre, so they share it whatever mesh fTetWild made (two
    # points midway between a coarse mesh's layers could round to different
    # vertices: CI's fTetWild left no vertex at z = 0).
    V = box_solid.vertices
    vertex = V[np.argmin(np.linalg.norm(V - [0.5, 0.0, 0.0], axis=1))]
    towards_centre = (V.mean(axis=0) - vertex) * 1e-6
    with pytest.raises(HandleError, match="handles 0 and 1 are closer than"):
        handle_vertices(box_solid, Handles.from_points([vertex + towards_centre, vertex + 2 * towards_centre]))


def test_more_handles_than_vertices_is_an_error(square_solid):
    with pytest.raises(HandleError, match="only 81 vertices"):
        farthest_point_handles(square_solid.vertices, 500)


def test_handles_json_and_tgf_round_trip(tmp_path):
    h = Handles(np.array([[0.0, 0, 0], [1.0, 0, 0]]), np.array([[0.0, 0, 0], [1.0, 1, 0]]))
    write_handles(tmp_path / "h.json", h)
    back = read_handles(tmp_path / "h.json", 3)
    np.testing.assert_array_equal(back.starts, h.starts)
    np.testing.assert_array_equal(back.ends, h.ends)
    (tmp_path / "h.tgf").write_text("1 1 0 0\n2 1 1 0\n3 0 0 0\n#\n1 2 1 0 0 0\n#\n")
    tgf = read_handles(tmp_path / "h.tgf", 3)
    np.testing.assert_array_equal(tgf.starts, [[1, 0, 0], [0, 0, 0]])
    np.testing.assert_array_equal(tgf.is_bone, [True, False])


@pytest.mark.parametrize(
    "name, text, message",
    [
        ("a.json", "{not json", "is not valid JSON"),
        ("b.json", json.dumps({"handles": []}), "defines no handles"),
        ("c.json", json.dumps({"handles": [{"pt": [1, 2, 3]}]}), "handle 0 .* neither a point nor a bone"),
        ("d.json", json.dumps([[1, 2], [3, 4]]), "have 2 coordinates but the shape is 3D"),
        ("e.json", json.dumps([[1, 2, "x"]]), "coordinates that are not numbers"),
        ("f.tgf", "1 0 0 0\n#\n1 7\n", "undefined vertex 7"),
        ("g.tgf", "one two three\n", "not a valid .tgf"),
        ("h.yaml", "x", "unsupported extension"),
    ],
)
def test_malformed_handle_files(tmp_path, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(HandleError, match=message) as err:
        read_handles(path, 3)
    assert "\n" not in str(err.value) and "Fix:" in str(err.value)


def test_missing_handles_file():
    with pytest.raises(HandleError, match="does not exist"):
        read_handles("/nonexistent/h.json", 3)


def test_cache_hit_and_corrupt_entry(tmp_path):
    cache = Cache(tmp_path)
    calls = []

    def compute():
        calls.append(1)
        return {"a": np.arange(5.0)}

    key = digest("test", np.arange(3))
    first = cache.get_or_compute("thing", key, compute)
    second = cache.get_or_compute("thing", key, compute)
    assert len(calls) == 1 and cache.hits == 1 and cache.misses == 1
    np.testing.assert_array_equal(first["a"], second["a"])
    cache.path("thing", key).write_bytes(b"garbage, not an npz file")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        third = cache.get_or_compute("thing", key, compute)
    assert any("corrupt" in str(w.message) for w in caught)
    assert len(calls) == 2
    np.testing.assert_array_equal(third["a"], np.arange(5.0))
    # ...and the recomputed entry is good again.
    cache.get_or_compute("thing", key, compute)
    assert len(calls) == 2


def test_digest_depends_on_every_input():
    base = digest("x", np.arange(3), {"a": 1})
    assert base == digest("x", np.arange(3), {"a": 1})
    assert base != digest("x", np.arange(3), {"a": 2})
    assert base != digest("x", np.arange(3.0), {"a": 1})


def test_errors_are_one_line():
    err = SupportlessError("file\nis bad", "do\nthis")
    assert str(err) == "file is bad. Fix: do this"


def _cotangent_laplacian_and_voronoi_areas(V, T):
    """By hand, for a 2D triangle mesh with no obtuse angle: L (n, n) with
    L_ij = (cot a_ij + cot b_ij) / 2, and each vertex's Voronoi area."""
    import scipy.sparse as sp

    n = len(V)
    rows, cols, vals, area = [], [], [], np.zeros(n)

    def cot(o, p, q):  # cotangent of the angle at corner o of triangle (o, p, q)
        e1, e2 = V[p] - V[o], V[q] - V[o]
        return float(np.dot(e1, e2) / abs(e1[0] * e2[1] - e1[1] * e2[0]))

    for t in T:
        for k in range(3):
            i, j, o = t[k], t[(k + 1) % 3], t[(k + 2) % 3]
            c = 0.5 * cot(o, i, j)
            rows += [i, j, i, j]
            cols += [j, i, i, j]
            vals += [c, c, -c, -c]
            # Meyer et al.'s Voronoi area of corner i: |ij|^2 cot(o) + |io|^2 cot(j), over 8.
            area[i] += (np.sum((V[j] - V[i]) ** 2) * cot(o, i, j) + np.sum((V[o] - V[i]) ** 2) * cot(j, i, o)) / 8.0
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, n)), area


def test_bbw_weights_solve_the_bounded_biharmonic_problem():
    """igl.bbw against an independent solve of its problem: minimise w^T L M^-1 L w per
    handle with w in [0, 1] and w fixed on the handles (scipy's L-BFGS-B on a Laplacian
    and mass matrix written out here), then rows normalised as bbw_weights does. On this
    bar the unconstrained biharmonic solution overshoots [0, 1] by 0.018, so the bounds matter."""
    import scipy.sparse as sp
    from scipy.optimize import minimize

    g = np.linspace(0.0, 1.0, 13)
    P = np.array([(x, y) for x in g for y in g]) * [3.0, 1.0]
    solid = solid_from_elements(P, Delaunay(P).simplices)
    handles = Handles.from_points([[0.25, 0.5], [2.75, 0.5]])
    W = bbw_weights(solid, handles)
    L, area = _cotangent_laplacian_and_voronoi_areas(solid.vertices, solid.elements)
    Q = (L.T @ sp.diags(1.0 / area) @ L).tocsr()
    ids = handle_vertices(solid, handles)
    fixed = np.concatenate(ids)
    free = np.setdiff1d(np.arange(len(P)), fixed)
    reference = np.zeros_like(W)
    for j in range(2):
        known = np.repeat([1.0 if k == j else 0.0 for k in range(2)], [len(c) for c in ids])
        Qff, linear = Q[free][:, free], Q[free][:, fixed] @ known
        solution = minimize(
            lambda w: (0.5 * w @ (Qff @ w) + linear @ w, Qff @ w + linear), np.full(len(free), 0.5), jac=True,
            method="L-BFGS-B", bounds=[(0.0, 1.0)] * len(free), options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 10_000},
        )
        reference[free, j], reference[fixed, j] = solution.x, known
    reference /= reference.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(W, reference, atol=1e-5)
