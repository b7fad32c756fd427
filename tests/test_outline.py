"""2D outlines: an OBJ of polylines becomes a triangulated planar solid."""

import numpy as np
import pytest

from supportless.framework.errors import MeshError
from supportless.framework.meshes.mesh import load_mesh


def write_outline(path, points, closed=True):
    lines = [f"v {x} {y} 0" for x, y in points]
    ids = list(range(1, len(points) + 1)) + ([1] if closed else [])
    lines.append("l " + " ".join(map(str, ids)))
    path.write_text("\n".join(lines) + "\n")


def test_l_shaped_outline_is_triangulated_with_its_area(tmp_path):
    # An L: 4 x 1 foot plus a 1 x 3 column; area 4 + 3 = 7, by hand.
    points = [(0, 0), (4, 0), (4, 1), (1, 1), (1, 4), (0, 4)]
    write_outline(tmp_path / "l.obj", points)
    mesh = load_mesh(tmp_path / "l.obj")
    assert mesh.dim == 2
    corners = mesh.vertices[mesh.faces]
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    signed = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    assert (signed > 0).all()  # counter-clockwise
    np.testing.assert_allclose(signed.sum(), 7.0, rtol=1e-12)
    assert len(mesh.vertices) > len(points)  # interior vertices for the weights
    assert any("triangulated a 2D outline" in r for r in mesh.repairs)


def test_open_outline_is_refused(tmp_path):
    write_outline(tmp_path / "open.obj", [(0, 0), (1, 0), (1, 1), (0, 1)], closed=False)
    with pytest.raises(MeshError, match="outline is not closed"):
        load_mesh(tmp_path / "open.obj")


def test_non_planar_outline_is_refused(tmp_path):
    (tmp_path / "bent.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 1\nl 1 2 3 1\n")
    with pytest.raises(MeshError, match="not planar"):
        load_mesh(tmp_path / "bent.obj")


def write_loops(path, loops):
    """Several closed polylines in one OBJ."""
    lines, first = [], 1
    for loop in loops:
        lines += [f"v {x} {y} 0" for x, y in loop]
        lines.append("l " + " ".join(str(first + i) for i in range(len(loop))) + f" {first}")
        first += len(loop)
    path.write_text("\n".join(lines) + "\n")


def test_an_inner_loop_is_a_hole_and_a_loop_inside_it_an_island(tmp_path):
    square = lambda lo, hi: [(lo, lo), (hi, lo), (hi, hi), (lo, hi)]
    # By hand: 10 x 10 frame with a 6 x 6 hole: 100 - 36 = 64; a 2 x 2 island in the hole: + 4.
    for loops, area in (([square(0, 10), square(2, 8)], 64.0), ([square(0, 10), square(2, 8), square(4, 6)], 68.0)):
        write_loops(tmp_path / "frame.obj", loops)
        mesh = load_mesh(tmp_path / "frame.obj")
        corners = mesh.vertices[mesh.faces]
        e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
        np.testing.assert_allclose((0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])).sum(), area, rtol=1e-12)
        centroids = corners.mean(axis=1)
        in_hole = (np.abs(centroids - 5.0).max(axis=1) < 3.0) & (np.abs(centroids - 5.0).max(axis=1) > 1.0)
        assert not in_hole.any()
        assert len(np.unique(mesh.faces)) == len(mesh.vertices)  # no vertex left behind in the hole


def test_negative_indices_count_back_from_the_vertices_read_so_far(tmp_path):
    # Two squares, each closed with relative indices right after its own vertices (OBJ's rule):
    # counting from the end of the file would join the first loop to the second square's corners.
    loop = "l -4 -3 -2 -1 -4\n"
    text = "v 0 0 0\nv 10 0 0\nv 10 10 0\nv 0 10 0\n" + loop + "v 20 0 0\nv 24 0 0\nv 24 4 0\nv 20 4 0\n" + loop
    (tmp_path / "relative.obj").write_text(text)
    mesh = load_mesh(tmp_path / "relative.obj")
    corners = mesh.vertices[mesh.faces]
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    np.testing.assert_allclose((0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])).sum(), 100.0 + 16.0, rtol=1e-12)
