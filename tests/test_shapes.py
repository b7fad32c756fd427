"""Built-in shapes: closed manifold outward surfaces, exact volumes, handles inside, tetrahedralizable."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from supportless.framework.errors import MeshError
from supportless.framework.meshes.mesh import load_mesh
from supportless.framework.meshes.mesh_formats import save_mesh
from supportless.framework.meshes.shapes import BuiltinShape, builtin_names, builtin_shape

NAMES = ["arch", "cantilever", "figure", "mushroom"]

# Volumes (3D, mm^3) and areas (2D, mm^2) worked out by hand from the documented dimensions.
ARCH_AREA = 50 * 30 - 0.5 * np.pi * 15 * 20  # rectangle minus the half-elliptic opening
EXPECTED_VOLUME = {
    "mushroom": 12 * 12 * 30 + 40 * 40 * 8,
    "cantilever": 12 * 12 * 40 + 32 * 12 * 8,
    "figure": 2 * 6 * 8 * 24 + 20 * 12 * 26 + 12 * 12 * 10 + 2 * 20 * 8 * 6,
    "arch": ARCH_AREA * 12,
}
EXPECTED_AREA = {
    "mushroom": 12 * 30 + 40 * 8,
    "cantilever": 12 * 40 + 32 * 8,
    "figure": 2 * 6 * 24 + 20 * 26 + 12 * 10 + 2 * 20 * 6,
    "arch": ARCH_AREA,
}
# The arch's underside is a polygon inscribed in the ellipse: slightly more material.
TOLERANCE = {"arch": 3e-3}


def test_names():
    assert builtin_names() == NAMES


@pytest.mark.parametrize("name", NAMES)
def test_3d_shape_is_a_closed_outward_manifold_of_the_right_volume(name):
    shape = builtin_shape(name)
    assert isinstance(shape, BuiltinShape) and shape.dim == 3
    vertices, faces = shape.mesh.vertices, shape.mesh.faces
    assert vertices.dtype == np.float64 and faces.dtype == np.int64
    assert 200 <= len(faces) <= 4000
    # Oriented closed manifold, checked directly: every directed edge occurs once and its reverse once.
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    assert len(np.unique(directed, axis=0)) == len(directed)
    assert len(np.unique(np.sort(directed, axis=1), axis=0)) * 2 == len(directed)
    # One ball-like body (no non-manifold vertices would keep V - E + F at 2).
    edges = len(directed) // 2
    assert len(vertices) - edges + len(faces) == 2
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent and len(mesh.split(only_watertight=False)) == 1
    assert mesh.volume == pytest.approx(EXPECTED_VOLUME[name], rel=TOLERANCE.get(name, 1e-12))
    assert vertices[:, 2].min() == 0.0  # stands on the build plate, build direction +z


@pytest.mark.parametrize("name", NAMES)
def test_3d_default_handles_are_strictly_inside(name):
    shape = builtin_shape(name)
    starts, ends = shape.handle_starts, shape.handle_ends
    assert starts.shape == ends.shape and starts.shape[1] == 3 and 6 <= len(starts) <= 12
    assert len(np.unique(starts, axis=0)) == len(starts)
    mesh = trimesh.Trimesh(shape.mesh.vertices, shape.mesh.faces, process=False)
    assert mesh.contains(starts).all() and mesh.contains(ends).all()
    _, distance, _ = trimesh.proximity.closest_point(mesh, starts)
    assert distance.min() >= 1.0  # at least 1 mm from the surface


def triangle_areas(vertices, faces):
    corners = vertices[faces]
    edges = corners[:, 1:] - corners[:, :1]
    return 0.5 * (edges[:, 0, 0] * edges[:, 1, 1] - edges[:, 0, 1] * edges[:, 1, 0])


@pytest.mark.parametrize("name", NAMES)
def test_2d_shape_is_a_conforming_counter_clockwise_mesh_of_the_right_area(name):
    shape = builtin_shape(name, dim=2)
    vertices, faces = shape.mesh.vertices, shape.mesh.faces
    assert shape.dim == 2 and vertices.shape[1] == 2 and shape.mesh.name == f"builtin:{name}2d"
    assert 100 <= len(faces) <= 2000
    areas = triangle_areas(vertices, faces)
    assert areas.min() > 0
    assert areas.sum() == pytest.approx(EXPECTED_AREA[name], rel=TOLERANCE.get(name, 1e-12))
    # Conforming: an interior edge is used twice in opposite directions, a boundary edge once,
    # and the boundary is one closed loop (each boundary vertex has two boundary edges).
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    assert len(np.unique(directed, axis=0)) == len(directed)
    _, uses = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
    assert set(uses) == {1, 2}
    reversed_present = {tuple(e) for e in directed}
    boundary = np.array([e for e in directed if (e[1], e[0]) not in reversed_present])
    assert np.all(np.bincount(boundary.ravel())[np.unique(boundary)] == 2)
    assert len(vertices) - (len(directed) + len(boundary)) // 2 + len(faces) == 1  # a disc
    assert vertices[:, 1].min() == 0.0  # stands on the plate, build direction +y


def point_in_triangles(points, vertices, faces):
    """(p,) bool: each point lies in (or on) at least one triangle, by barycentric coordinates."""
    a, b, c = (vertices[faces[:, k]][None] for k in range(3))  # (1, f, 2)
    p = points[:, None]  # (p, 1, 2)

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    total = cross(b - a, c - a)
    l_a = cross(b - p, c - p) / total
    l_b = cross(c - p, a - p) / total
    return np.any((l_a >= 0) & (l_b >= 0) & (1 - l_a - l_b >= 0), axis=1)


def boundary_distance(points, vertices, faces):
    """(p,) distance from each point to the nearest boundary edge of a 2D triangle mesh."""
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    present = {tuple(e) for e in directed}
    boundary = np.array([e for e in directed if (e[1], e[0]) not in present])
    start, end = vertices[boundary[:, 0]], vertices[boundary[:, 1]]
    along = end - start
    t = np.clip(np.einsum("pek,ek->pe", points[:, None] - start, along) / np.einsum("ek,ek->e", along, along), 0, 1)
    nearest = start + t[..., None] * along
    return np.linalg.norm(points[:, None] - nearest, axis=2).min(axis=1)


@pytest.mark.parametrize("name", NAMES)
def test_2d_default_handles_are_strictly_inside(name):
    shape = builtin_shape(name, dim=2)
    starts = shape.handle_starts
    assert starts.shape[1] == 2 and 6 <= len(starts) <= 12 and np.array_equal(starts, shape.handle_ends)
    assert len(np.unique(starts, axis=0)) == len(starts)
    vertices, faces = shape.mesh.vertices, shape.mesh.faces
    assert point_in_triangles(starts, vertices, faces).all()
    assert boundary_distance(starts, vertices, faces).min() >= 1.0


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("dim", [2, 3])
def test_shapes_pass_the_loader_without_repairs(tmp_path, name, dim):
    shape = builtin_shape(name, dim)
    path = save_mesh(tmp_path / f"{name}.obj", shape.mesh.vertices, shape.mesh.faces)
    loaded = load_mesh(path)
    assert loaded.repairs == () and loaded.dim == dim
    assert np.array_equal(loaded.faces, shape.mesh.faces)
    assert np.allclose(loaded.vertices, shape.mesh.vertices)


def test_finer_cell_gives_more_facets_and_the_same_volume():
    coarse = builtin_shape("mushroom", cell=4.0).mesh
    fine = builtin_shape("mushroom", cell=1.0).mesh
    assert len(fine.faces) > 4 * len(coarse.faces)
    for mesh in (coarse, fine):
        assert trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).volume == pytest.approx(EXPECTED_VOLUME["mushroom"])


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(MeshError, match=r"unknown built-in shape 'bunny'.*arch, cantilever, figure, mushroom"):
        builtin_shape("bunny")


def test_bad_dimension_and_cell():
    with pytest.raises(MeshError, match="not in 4D"):
        builtin_shape("arch", dim=4)
    with pytest.raises(MeshError, match="cell size must be positive"):
        builtin_shape("arch", cell=0)


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_3d_shape_tetrahedralizes(name):
    pytetwild = pytest.importorskip("pytetwild")
    mesh = builtin_shape(name).mesh
    from supportless.framework.rigging.volume import scratch_directory

    with scratch_directory():  # fTetWild drops a debug file into the working directory
        vertices, tets = pytetwild.tetrahedralize(mesh.vertices, mesh.faces.astype(np.int32), edge_length_fac=0.1)
    # No bound on the count: fTetWild's is not repeatable (383 to 557 for the figure
    # over 20 runs here, and CI once saw it coarsen a box eightfold); the volume is.
    assert len(tets) > 0
    corners = vertices[tets]
    volumes = np.linalg.det(corners[:, 1:] - corners[:, :1]) / 6
    # fTetWild keeps the surface within its envelope (1e-3 of the diagonal): the volume matches closely.
    assert abs(volumes).sum() == pytest.approx(EXPECTED_VOLUME[name], rel=0.02)


def test_2d_inside_helpers_reject_points_outside():
    # Guards the helpers above: under the mushroom's cap, beside its column, is outside.
    shape = builtin_shape("mushroom", dim=2)
    vertices, faces = shape.mesh.vertices, shape.mesh.faces
    outside = np.array([[15.0, 10.0], [0.0, 40.0], [-21.0, 34.0]])
    assert not point_in_triangles(outside, vertices, faces).any()
    assert np.allclose(boundary_distance(outside, vertices, faces), [9.0, 2.0, 1.0])


@pytest.mark.parametrize("name", ["mushroom", "cantilever", "arch", "figure"])
def test_structured_volume_fills_the_surface(name):
    """The grid tet mesh of a built-in shape has the surface's volume and is conforming."""
    import trimesh

    from supportless.framework.meshes.shapes import builtin_volume
    from supportless.framework.geometry.solid import boundary_facets
    from supportless.framework.rigging.volume import solid_from_elements

    vertices, tets = builtin_volume(name, 4.0)
    solid = solid_from_elements(vertices, tets)
    surface = builtin_shape(name).mesh
    expected = trimesh.Trimesh(surface.vertices, surface.faces, process=False).volume
    # Exact for box unions; the arch's curved underside is a chord approximation at either resolution.
    np.testing.assert_allclose(solid.volume, expected, rtol=0.005 if name == "arch" else 1e-12)
    # Conforming: every interior face is shared by exactly two tets, so the
    # boundary is a closed 2-manifold (each edge used twice).
    faces = boundary_facets(solid.elements)
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert (counts == 2).all()
