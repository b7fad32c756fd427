"""2D outlines: an OBJ of polylines becomes a triangulated planar solid."""

import numpy as np
import pytest

from framework.errors import MeshError
from framework.mesh import load_mesh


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
