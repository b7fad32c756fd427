"""Mesh input: formats, MEDIT, planar detection, repairs, refusals, atomic saving."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import trimesh

from supportless.framework.meshes import mesh_formats
from supportless.framework.errors import MeshError, SupportlessError
from supportless.framework.meshes.mesh import InputMesh, load_mesh, parse_builtin_spec
from supportless.framework.meshes.mesh_formats import save_mesh
from supportless.framework.meshes.mesh_repair import orient_outward

from conftest import ROOT, shared_mesh

# A unit cube written out by hand: 8 corners, 12 outward (counter-clockwise seen from outside) triangles.
CUBE_VERTICES = np.array(
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=float
)
CUBE_FACES = np.array(
    [
        [0, 2, 1], [0, 3, 2],  # bottom, normal -z
        [4, 5, 6], [4, 6, 7],  # top, +z
        [0, 1, 5], [0, 5, 4],  # front, -y
        [2, 3, 7], [2, 7, 6],  # back, +y
        [1, 2, 6], [1, 6, 5],  # right, +x
        [3, 0, 4], [3, 4, 7],  # left, -x
    ]
)


def write_obj(path: Path, vertices, faces, extra: str = "") -> Path:
    lines = [extra] if extra else []
    lines += [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in np.asarray(vertices, dtype=float)]
    lines += ["f " + " ".join(str(i + 1) for i in face) for face in np.asarray(faces)]
    path.write_text("\n".join(lines) + "\n")
    return path


def signed_volume(vertices, faces) -> float:
    """Divergence-theorem volume, written independently of the code under test."""
    corners = np.asarray(vertices, dtype=float)[np.asarray(faces)]
    return float(np.einsum("ij,ij->i", corners[:, 0], np.cross(corners[:, 1], corners[:, 2])).sum() / 6.0)


def same_point_set(a, b) -> bool:
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return a.shape == b.shape and np.allclose(a[np.lexsort(a.T[::-1])], b[np.lexsort(b.T[::-1])])


def test_cube_reference_is_outward():
    # Guards the hand-written fixture that the repair tests rely on.
    assert signed_volume(CUBE_VERTICES, CUBE_FACES) == pytest.approx(1.0)
    assert trimesh.Trimesh(CUBE_VERTICES, CUBE_FACES, process=False).is_winding_consistent


# ----------------------------------------------------------------------------- formats


@pytest.mark.parametrize(
    "suffix, options",
    [(".obj", {}), (".stl", {}), (".stl", {"file_type": "stl_ascii"}), (".ply", {}), (".ply", {"encoding": "ascii"}), (".off", {})],
)
def test_each_format_round_trips_through_trimesh_export(tmp_path, suffix, options):
    cow = trimesh.load(shared_mesh("cow.obj"), force="mesh", process=False)
    path = tmp_path / f"cow{suffix}"
    file_type = options.pop("file_type", suffix[1:])
    data = cow.export(file_type=file_type, **options)
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    mesh = load_mesh(path)
    assert mesh.dim == 3 and not mesh.is_volume and mesh.name == path.name
    assert mesh.repairs == ()
    assert len(mesh.faces) == len(cow.faces)
    assert same_point_set(mesh.vertices, np.unique(np.asarray(cow.vertices), axis=0))
    assert signed_volume(mesh.vertices, mesh.faces) == pytest.approx(cow.volume, rel=1e-6)


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply", ".off", ".mesh"])
def test_save_mesh_round_trips(tmp_path, suffix):
    path = save_mesh(tmp_path / "sub" / f"cube{suffix}", CUBE_VERTICES, CUBE_FACES)
    mesh = load_mesh(path)
    assert mesh.repairs == ()
    assert same_point_set(mesh.vertices, CUBE_VERTICES)
    assert signed_volume(mesh.vertices, mesh.faces) == pytest.approx(1.0)
    assert sorted(os.listdir(path.parent)) == [path.name]  # no temporary file left behind


def test_save_mesh_writes_2d_vertices_at_z0_and_reloads_as_2d(tmp_path):
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    triangles = np.array([[0, 1, 2], [0, 2, 3]])
    path = save_mesh(tmp_path / "square.obj", square, triangles)
    raw = trimesh.load(path, force="mesh", process=False)
    assert np.all(np.asarray(raw.vertices)[:, 2] == 0.0)
    mesh = load_mesh(path)
    assert mesh.dim == 2 and same_point_set(mesh.vertices, square)


def test_save_mesh_is_atomic_when_the_rename_fails(tmp_path, monkeypatch):
    path = tmp_path / "cube.stl"
    path.write_bytes(b"previous content")

    def failing_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        save_mesh(path, CUBE_VERTICES, CUBE_FACES)
    assert path.read_bytes() == b"previous content"
    assert os.listdir(tmp_path) == ["cube.stl"]


def test_save_mesh_refuses_an_unknown_format(tmp_path):
    with pytest.raises(MeshError, match=r"cannot write mesh format '\.step'.*\.stl"):
        save_mesh(tmp_path / "x.step", CUBE_VERTICES, CUBE_FACES)


def test_shared_cow_loads_as_clean_3d():
    mesh = load_mesh(shared_mesh("cow.obj"))
    assert mesh.dim == 3 and mesh.vertices.shape == (2903, 3) and mesh.faces.shape == (5804, 3)
    assert mesh.repairs == ()
    assert signed_volume(mesh.vertices, mesh.faces) > 0


# ----------------------------------------------------------------------------- OBJ materials


TEXTURED_OBJ_HEADER = "mtllib textured.mtl\nusemtl painted\n"


def write_textured_obj(folder: Path) -> Path:
    """A cube whose OBJ names a material with a texture image that does not exist, with UVs and normals."""
    (folder / "textured.mtl").write_text("newmtl painted\nKd 1 1 1\nmap_Kd missing_texture.png\n")
    lines = [TEXTURED_OBJ_HEADER.strip()]
    lines += [f"v {x} {y} {z}" for x, y, z in CUBE_VERTICES]
    lines += ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1", "vn 0 0 1"]
    for k, face in enumerate(CUBE_FACES):
        lines.append("f " + " ".join(f"{i + 1}/{(k + j) % 4 + 1}/1" for j, i in enumerate(face)))
    path = folder / "textured.obj"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_obj_with_materials_textures_and_uvs_loads_as_plain_geometry(tmp_path):
    mesh = load_mesh(write_textured_obj(tmp_path))
    # UVs would have split the 8 corners into one copy per (position, uv) pair.
    assert mesh.vertices.shape == (8, 3) and mesh.repairs == ()
    assert signed_volume(mesh.vertices, mesh.faces) == pytest.approx(1.0)


def test_obj_with_missing_mtl_file_loads(tmp_path):
    path = write_obj(tmp_path / "cube.obj", CUBE_VERTICES, CUBE_FACES, extra="mtllib nowhere.mtl\nusemtl gone")
    assert load_mesh(path).vertices.shape == (8, 3)


def test_obj_loads_without_pillow(tmp_path):
    path = write_textured_obj(tmp_path)
    script = textwrap.dedent(
        f"""
        import sys
        sys.modules["PIL"] = None  # any "import PIL" now raises ImportError
        from supportless.framework.meshes.mesh import load_mesh
        mesh = load_mesh({str(path)!r})
        assert mesh.vertices.shape == (8, 3), mesh.vertices.shape
        try:
            import PIL
        except ImportError:
            print("no-pillow-ok")
        """
    )
    result = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "no-pillow-ok" in result.stdout


# ----------------------------------------------------------------------------- MEDIT


MEDIT_TWO_TETS = """\
# two tetrahedra sharing the face (1, 2, 3); the second is written inside out
MeshVersionFormatted
1
Dimension
3
Vertices
5
0 0 0 1
1 0 0 1
0 1 0 1
0 0 1 1
0 0 -1 1
Edges
1
1 2 0
Triangles
1
1 2 3 7
Tetrahedra
2
1 2 3 4 1
1 2 3 5 1
End
"""


def test_medit_tetrahedra_are_read_oriented_and_bounded(tmp_path):
    path = tmp_path / "two.mesh"
    path.write_text(MEDIT_TWO_TETS)
    mesh = load_mesh(path)
    assert mesh.is_volume and mesh.dim == 3
    assert np.array_equal(mesh.vertices, np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, -1]], float))
    assert sorted(map(sorted, mesh.tets.tolist())) == [[0, 1, 2, 3], [0, 1, 2, 4]]
    corners = mesh.vertices[mesh.tets]
    assert np.all(np.linalg.det(corners[:, 1:] - corners[:, :1]) > 0)  # positively oriented
    assert any("reoriented 1 of 2" in notice for notice in mesh.repairs)
    # The boundary is the 6 outer triangles (the shared face is interior), outward: volume 2 * 1/6.
    assert mesh.faces.shape == (6, 3)
    assert signed_volume(mesh.vertices, mesh.faces) == pytest.approx(1 / 3)


def test_medit_2d_triangles(tmp_path):
    path = tmp_path / "square.mesh"
    path.write_text(
        "MeshVersionFormatted 2\nDimension 2\nVertices 4\n0 0 0\n2 0 0\n2 1 0\n0 1 0\n"
        "Triangles 2\n1 3 2 0\n1 4 3 0\nEnd\n"  # both clockwise
    )
    mesh = load_mesh(path)
    assert mesh.dim == 2 and not mesh.is_volume and mesh.vertices.shape == (4, 2)
    corners = mesh.vertices[mesh.faces]
    edges = corners[:, 1:] - corners[:, :1]
    areas = 0.5 * (edges[:, 0, 0] * edges[:, 1, 1] - edges[:, 0, 1] * edges[:, 1, 0])
    assert np.allclose(areas, [1.0, 1.0])
    assert any("clockwise" in notice for notice in mesh.repairs)


def test_medit_surface_only_is_a_surface(tmp_path):
    path = save_mesh(tmp_path / "cube.mesh", CUBE_VERTICES, CUBE_FACES)
    mesh = load_mesh(path)
    assert not mesh.is_volume and mesh.faces.shape == (12, 3)


def test_medit_round_trip_with_tetrahedra(tmp_path):
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    path = save_mesh(tmp_path / "tet.mesh", vertices, np.zeros((0, 3), int), tets=np.array([[0, 1, 2, 3]]))
    mesh = load_mesh(path)
    assert np.array_equal(mesh.vertices, vertices) and np.array_equal(mesh.tets, [[0, 1, 2, 3]])
    assert mesh.repairs == () and signed_volume(mesh.vertices, mesh.faces) == pytest.approx(1 / 6)


# ----------------------------------------------------------------------------- planar detection


def test_woody_is_detected_as_2d():
    mesh = load_mesh(shared_mesh("woody.obj"))
    assert mesh.dim == 2 and mesh.vertices.shape == (694, 2) and mesh.faces.shape == (1267, 3)
    raw = trimesh.load(shared_mesh("woody.obj"), force="mesh", process=False)
    assert same_point_set(mesh.vertices, np.asarray(raw.vertices)[:, :2])
    corners = mesh.vertices[mesh.faces]
    edges = corners[:, 1:] - corners[:, :1]
    assert np.all(edges[:, 0, 0] * edges[:, 1, 1] - edges[:, 0, 1] * edges[:, 1, 0] > 0)


def test_planar_mesh_off_z0_drops_z_with_a_notice(tmp_path):
    square = np.array([[0, 0, 5.0], [1, 0, 5.0], [1, 1, 5.0], [0, 1, 5.0]])
    mesh = load_mesh(write_obj(tmp_path / "high.obj", square, [[0, 1, 2], [0, 2, 3]]))
    assert mesh.dim == 2 and np.array_equal(mesh.vertices, square[:, :2])
    assert any("z = 5" in notice for notice in mesh.repairs)


def test_clockwise_2d_triangles_are_reversed(tmp_path):
    woody = trimesh.load(shared_mesh("woody.obj"), force="mesh", process=False)
    faces = np.asarray(woody.faces).copy()
    faces[:100] = faces[:100, ::-1]
    mesh = load_mesh(write_obj(tmp_path / "woody_cw.obj", woody.vertices, faces))
    assert any("100 of 1267 triangles were clockwise" in notice for notice in mesh.repairs)
    corners = mesh.vertices[mesh.faces]
    edges = corners[:, 1:] - corners[:, :1]
    assert np.all(edges[:, 0, 0] * edges[:, 1, 1] - edges[:, 0, 1] * edges[:, 1, 0] > 0)


def test_forced_3d_keeps_a_solid_and_forced_2d_keeps_a_plane(tmp_path):
    assert load_mesh(shared_mesh("cow.obj"), dim=3).dim == 3
    assert load_mesh(shared_mesh("woody.obj"), dim=2).dim == 2


# ----------------------------------------------------------------------------- repairs


def test_duplicate_vertices_are_merged(tmp_path):
    # Every triangle with its own three corners, as a "triangle soup" exporter writes them.
    soup = CUBE_VERTICES[CUBE_FACES].reshape(-1, 3)
    mesh = load_mesh(write_obj(tmp_path / "soup.obj", soup, np.arange(36).reshape(12, 3)))
    assert "merged 28 duplicate vertices" in mesh.repairs
    assert same_point_set(mesh.vertices, CUBE_VERTICES)
    assert signed_volume(mesh.vertices, mesh.faces) == pytest.approx(1.0)


def test_degenerate_and_duplicate_facets_and_unused_vertices_are_removed(tmp_path):
    vertices = np.vstack([CUBE_VERTICES, [[0.5, 0.0, 0.0]], [[9.0, 9.0, 9.0]]])  # 8: on an edge, 9: unused
    faces = np.vstack([CUBE_FACES, [[0, 8, 1]], [[0, 1, 1]], CUBE_FACES[[3]], CUBE_FACES[[5]][:, [1, 2, 0]]])
    mesh = load_mesh(write_obj(tmp_path / "dirty.obj", vertices, faces))
    assert "removed 1 vertices not used by any facet" in mesh.repairs
    assert "removed 2 degenerate (zero-area) facets" in mesh.repairs
    assert "removed 2 duplicate facets" in mesh.repairs
    assert "removed 1 vertices left unused by the removed facets" in mesh.repairs
    assert same_point_set(mesh.vertices, CUBE_VERTICES) and len(mesh.faces) == 12
    assert signed_volume(mesh.vertices, mesh.faces) == pytest.approx(1.0)


def test_one_flipped_facet_is_fixed_as_winding(tmp_path):
    for flipped in (0, 7):  # also the first facet, where a traversal starts
        faces = CUBE_FACES.copy()
        faces[flipped] = faces[flipped, ::-1]
        mesh = load_mesh(write_obj(tmp_path / f"flip{flipped}.obj", CUBE_VERTICES, faces))
        assert mesh.repairs == ("fixed inconsistent winding: flipped 1 of 12 facets to match their neighbours",)
        assert np.array_equal(mesh.faces, CUBE_FACES)


def test_flipped_facets_of_the_cow_are_restored(tmp_path):
    cow = trimesh.load(shared_mesh("cow.obj"), force="mesh", process=False)
    rng = np.random.default_rng(3)
    chosen = rng.choice(len(cow.faces), size=40, replace=False)
    faces = np.asarray(cow.faces).copy()
    faces[chosen] = faces[chosen, ::-1]
    mesh = load_mesh(write_obj(tmp_path / "cow_flipped.obj", cow.vertices, faces))
    assert any("winding: flipped 40 of 5804" in notice for notice in mesh.repairs)
    assert np.array_equal(mesh.faces, cow.faces)
    assert trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).is_winding_consistent


def test_inside_out_mesh_is_inverted(tmp_path):
    cow = trimesh.load(shared_mesh("cow.obj"), force="mesh", process=False)
    path = write_obj(tmp_path / "cow_inverted.obj", cow.vertices, np.asarray(cow.faces)[:, ::-1])
    mesh = load_mesh(path)
    assert mesh.repairs == ("normals pointed inward (negative enclosed volume): inverted all facets",)
    assert np.array_equal(mesh.faces, cow.faces)
    assert signed_volume(mesh.vertices, mesh.faces) == pytest.approx(cow.volume) and cow.volume > 0


def test_inverted_piece_of_a_two_body_mesh_is_inverted_alone():
    shifted = CUBE_VERTICES + [3.0, 0.0, 0.0]
    vertices = np.vstack([CUBE_VERTICES, shifted])
    faces = np.vstack([CUBE_FACES, CUBE_FACES[:, ::-1] + 8])
    oriented, notices = orient_outward(vertices, faces)
    assert notices == ["normals pointed inward (negative enclosed volume): inverted 12 facets in 1 pieces"]
    assert np.array_equal(oriented, np.vstack([CUBE_FACES, CUBE_FACES + 8]))


def nested_cubes(*levels):
    """Concentric cubes of sides 4, 2, 1 (one per level), each wound +1 (outward) or -1."""
    vertices, faces = [], []
    for k, sign in enumerate(levels):
        side = 4.0 / 2**k
        vertices.append((CUBE_VERTICES - 0.5) * side)
        faces.append((CUBE_FACES if sign > 0 else CUBE_FACES[:, ::-1]) + 8 * k)
    return np.vstack(vertices), np.vstack(faces)


@pytest.mark.parametrize(
    "levels, expected_volume",
    [
        ((+1, -1), 64.0 - 8.0),  # a hollow box, already right: left alone
        ((+1, +1), 64.0 - 8.0),  # its cavity wound outward: turned into a cavity
        ((-1, +1), 64.0 - 8.0),  # everything inside out
        ((+1, -1, +1), 64.0 - 8.0 + 1.0),  # a solid cube inside the cavity: an outer shell again
        ((-1, -1, -1), 64.0 - 8.0 + 1.0),
    ],
)
def test_a_cavity_stays_a_cavity(levels, expected_volume):
    vertices, faces = nested_cubes(*levels)
    oriented, notices = orient_outward(vertices, faces)
    assert signed_volume(vertices, oriented) == pytest.approx(expected_volume)
    assert any("kept as cavities" in notice for notice in notices)
    # Each shell's sign by hand: outer +, cavity -, inner solid +.
    for k, sign in enumerate((+1, -1, +1)[: len(levels)]):
        assert np.sign(signed_volume(vertices, oriented[12 * k: 12 * (k + 1)])) == sign


def test_nesting_depths_of_many_boxes_equal_box_containment():
    """Closed axis-aligned boxes, nested, disjoint and with overlapping bounding boxes
    that do not contain each other's probe: a piece's depth is the number of other boxes
    around its probe (the first corner of its first facet), by a box test."""
    from supportless.framework.meshes.mesh_repair import _nesting_depths

    rng = np.random.default_rng(7)
    lows, sides = [], []
    for _ in range(25):
        low = rng.uniform(0.0, 10.0, size=3)
        lows.append(low)
        sides.append(rng.uniform(0.5, 6.0, size=3))
    lows.append(np.array([-1.0, -1.0, -1.0]))  # one box around everything
    sides.append(np.array([20.0, 20.0, 20.0]))
    vertices = np.vstack([low + CUBE_VERTICES * side for low, side in zip(lows, sides)])
    faces = np.vstack([CUBE_FACES + 8 * k for k in range(len(lows))])
    piece = np.repeat(np.arange(len(lows)), 12)
    closed = np.arange(len(lows))
    depths = _nesting_depths(vertices, faces, piece, closed)
    probes = vertices[faces[12 * closed, 0]]
    expected = [
        sum(1 for k in closed if k != j and np.all(probes[j] > lows[k]) and np.all(probes[j] < lows[k] + sides[k]))
        for j in closed
    ]
    assert expected[-1] == 0 and max(expected) >= 2  # the outer box, and some nesting
    np.testing.assert_array_equal(depths, expected)


def test_open_surface_is_kept_and_oriented(tmp_path):
    # The cube without its top: open, not planar, allowed (the tetrahedralizer closes it later).
    faces = CUBE_FACES[[0, 1, 4, 5, 6, 7, 8, 9, 10, 11]][:, ::-1]
    mesh = load_mesh(write_obj(tmp_path / "box.obj", CUBE_VERTICES, faces))
    assert mesh.dim == 3 and len(mesh.faces) == 10
    assert any("inward" in notice for notice in mesh.repairs)
    assert np.array_equal(mesh.faces, CUBE_FACES[[0, 1, 4, 5, 6, 7, 8, 9, 10, 11]])


# ----------------------------------------------------------------------------- refusals


def _bytes(tmp_path: Path, name: str, data: bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


GARBAGE = bytes(np.random.default_rng(0).integers(0, 256, 700, dtype=np.uint8))


BAD_INPUTS = {
    "missing file": (lambda d: d / "nowhere.obj", "does not exist"),
    "directory": (lambda d: (d / "folder.obj").mkdir() or d / "folder.obj", "is a directory"),
    "unsupported extension": (lambda d: _bytes(d, "part.step", b"ISO-10303-21;"), r"unsupported mesh format '\.step'.*\.obj, \.stl, \.ply, \.off, \.mesh"),
    "no extension": (lambda d: _bytes(d, "mesh", b"v 0 0 0"), "unsupported mesh format"),
    "empty file": (lambda d: _bytes(d, "empty.stl", b""), "is empty"),
    "blank file": (lambda d: _bytes(d, "blank.obj", b"  \n\n \t\n"), "is empty"),
    "text as STL": (lambda d: _bytes(d, "notes.stl", b"shopping list\neggs\n"), "is not an STL file"),
    "binary junk as OBJ": (lambda d: _bytes(d, "junk.obj", b"\x00" + GARBAGE), "holds binary data"),
    "binary junk as PLY": (lambda d: _bytes(d, "junk.ply", GARBAGE), "cannot parse junk.ply as PLY"),
    "text as OFF": (lambda d: _bytes(d, "text.off", b"hello\n"), "cannot parse text.off as OFF"),
    "text as OBJ": (lambda d: _bytes(d, "text.obj", b"hello\nworld\n"), "contains no facets"),
    "point cloud": (lambda d: _bytes(d, "points.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 1\n"), "contains no facets"),
    "bad facet index": (lambda d: _bytes(d, "index.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n"), "cannot parse index.obj as OBJ"),
    "NaN coordinate": (lambda d: _bytes(d, "nan.obj", b"v nan 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n"), "1 vertices with NaN or infinite"),
    "infinite coordinate": (lambda d: _bytes(d, "inf.obj", b"v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n"), "NaN or infinite"),
    "all facets degenerate": (lambda d: _bytes(d, "line.obj", b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 3 2 1\n"), "no facets with non-zero area"),
    "tilted triangle": (lambda d: _bytes(d, "tri.obj", b"v 0 0 0\nv 1 0 1\nv 0 1 0\nf 1 2 3\n"), "has no volume: all its vertices lie in one plane"),
    "MEDIT without header": (lambda d: _bytes(d, "x.mesh", b"Vertices 1\n0 0 0 0\n"), "is not a MEDIT mesh"),
    "MEDIT truncated": (lambda d: _bytes(d, "t.mesh", b"MeshVersionFormatted 1\nDimension 3\nVertices 4\n0 0 0 0\n1 0 0 0\n"), "announces 4 entries but holds 2"),
    "MEDIT bad index": (lambda d: _bytes(d, "i.mesh", b"MeshVersionFormatted 1\nDimension 3\nVertices 3\n0 0 0 0\n1 0 0 0\n0 1 0 0\nTetrahedra 1\n1 2 3 9 0\nEnd\n"), r"outside 1\.\.3"),
    "MEDIT flat tets": (lambda d: _bytes(d, "f.mesh", b"MeshVersionFormatted 1\nDimension 3\nVertices 4\n0 0 0 0\n1 0 0 0\n0 1 0 0\n1 1 0 0\nTetrahedra 1\n1 2 3 4 0\nEnd\n"), "every tetrahedron is flat"),
    "MEDIT dimension 4": (lambda d: _bytes(d, "d.mesh", b"MeshVersionFormatted 1\nDimension 4\nVertices 0\nEnd\n"), "Dimension 4 is not supported"),
    "truncated binary STL": (lambda d: _bytes(d, "cut.stl", trimesh.creation.box().export(file_type="stl")[:300]), "size does not match its facet count"),
    "vertical plane": (lambda d: _bytes(d, "wall.obj", b"v 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nf 1 2 3\nf 1 3 4\n"), "has no volume"),
    "MEDIT fractional index": (lambda d: _bytes(d, "r.mesh", b"MeshVersionFormatted 1\nDimension 3\nVertices 4\n0 0 0 0\n1 0 0 0\n0 1 0 0\n0 0 1 0\nTetrahedra 1\n1 2 3.5 4 0\nEnd\n"), "not integers"),
    "unknown builtin": (lambda d: "builtin:teacup", r"unknown built-in shape 'teacup'.*arch, cantilever, figure, mushroom"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_is_refused_with_one_clear_line(tmp_path, case):
    make, expected = BAD_INPUTS[case]
    with pytest.raises(MeshError, match=expected) as caught:
        load_mesh(make(tmp_path))
    message = str(caught.value)
    assert isinstance(caught.value, SupportlessError)
    assert "\n" not in message and "Fix: " in message  # one line: the problem, then the fix
    assert "Traceback" not in message


def test_planar_mesh_forced_to_3d_has_no_volume():
    with pytest.raises(MeshError, match="woody.obj has no volume"):
        load_mesh(shared_mesh("woody.obj"), dim=3)


def test_solid_forced_to_2d_is_not_planar():
    with pytest.raises(MeshError, match=r"cow.obj is not planar \(z spans"):
        load_mesh(shared_mesh("cow.obj"), dim=2)


def test_tetrahedra_forced_to_2d_are_refused(tmp_path):
    path = _bytes(tmp_path, "two.mesh", MEDIT_TWO_TETS.encode())
    with pytest.raises(MeshError, match="tetrahedral .3D. mesh but a 2D mesh was asked"):
        load_mesh(path, dim=2)


def test_unsupported_dimension_argument():
    with pytest.raises(MeshError, match="dimension 4 is not supported"):
        load_mesh(shared_mesh("cow.obj"), dim=4)


# ----------------------------------------------------------------------------- built-in specs


def test_builtin_specs_parse():
    assert parse_builtin_spec("builtin:mushroom") == ("mushroom", 3)
    assert parse_builtin_spec("builtin:Arch2D") == ("arch", 2)
    assert parse_builtin_spec("meshes/builtin.obj") is None


def test_builtin_specs_load():
    three = load_mesh("builtin:cantilever")
    two = load_mesh("builtin:cantilever2d")
    assert isinstance(three, InputMesh) and three.dim == 3 and three.name == "builtin:cantilever"
    assert two.dim == 2 and two.name == "builtin:cantilever2d"
    assert load_mesh("builtin:cantilever", dim=2).dim == 2
    with pytest.raises(MeshError, match="is a 2D shape but dim=3"):
        load_mesh("builtin:cantilever2d", dim=3)


def test_atomic_files_get_the_usual_permissions(tmp_path):
    # mkstemp creates 0600 files; an atomic write must look like an ordinary one.
    from supportless.framework.plumbing.atomic import atomic_write_text

    atomic_write_text(tmp_path / "atomic.txt", "x")
    (tmp_path / "plain.txt").write_text("x")
    assert (tmp_path / "atomic.txt").stat().st_mode & 0o777 == (tmp_path / "plain.txt").stat().st_mode & 0o777


def test_every_file_writer_gives_the_usual_permissions(tmp_path):
    """Meshes (every format) and checkpoints go through the one atomic writer: save_mesh
    had its own, which left files 0600 (unreadable to colleagues on a shared disk)."""
    from supportless.optimizers import ParticleSwarm, Termination, save_checkpoint

    (tmp_path / "plain.txt").write_text("x")
    usual = (tmp_path / "plain.txt").stat().st_mode & 0o777
    written = [save_mesh(tmp_path / f"cube{suffix}", CUBE_VERTICES, CUBE_FACES) for suffix in (".stl", ".obj", ".ply", ".off", ".mesh")]
    result = ParticleSwarm(swarm_size=4).minimize(
        lambda X: (X**2).sum(axis=1), -np.ones(2), np.ones(2), termination=Termination(max_evaluations=8), seed=0
    )
    written.append(save_checkpoint(result.checkpoint, tmp_path / "run.pkl"))
    assert {path.name: path.stat().st_mode & 0o777 for path in written} == {path.name: usual for path in written}
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([p.name for p in written] + ["plain.txt"])  # no temporaries


# --------------------------------------------------------------------------- writers (moved from test_experiments_outputs)
# Files are read back with trimesh, an independent reader; the tetrahedron's
# facet normals are known in closed form.

WRITER_TET_V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
WRITER_TET_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])  # outward


def test_stl_round_trip_with_closed_form_normals(tmp_path):
    import trimesh

    mesh_formats.write_stl(tmp_path / "t.stl", WRITER_TET_V, WRITER_TET_F)
    assert (tmp_path / "t.stl").stat().st_size == 84 + 50 * 4
    mesh = trimesh.load(tmp_path / "t.stl", force="mesh")
    assert mesh.is_watertight and mesh.volume == pytest.approx(1 / 6)
    raw = np.frombuffer((tmp_path / "t.stl").read_bytes()[84:], dtype=mesh_formats._STL_FACET)
    s = 1 / math.sqrt(3)
    np.testing.assert_allclose(raw["normal"], [[0, 0, -1], [0, -1, 0], [-1, 0, 0], [s, s, s]], atol=1e-6)


def test_obj_keeps_vertex_order_and_2d_lies_in_z0(tmp_path):
    import trimesh

    mesh_formats.write_obj(tmp_path / "t.obj", WRITER_TET_V, WRITER_TET_F)
    mesh = trimesh.load(tmp_path / "t.obj", process=False, force="mesh")
    np.testing.assert_allclose(mesh.vertices, WRITER_TET_V)
    np.testing.assert_array_equal(mesh.faces, WRITER_TET_F)
    square = np.array([[0.0, 0], [2, 0], [2, 1], [0, 1]])
    mesh_formats.write_obj(tmp_path / "s.obj", square, np.array([[0, 1, 2], [0, 2, 3]]))
    flat = trimesh.load(tmp_path / "s.obj", process=False, force="mesh")
    assert flat.area == pytest.approx(2.0) and np.all(flat.vertices[:, 2] == 0)
    # Full float64 precision: the coordinates read back bit for bit.
    precise = WRITER_TET_V * 123.456789 + np.pi
    mesh_formats.write_obj(tmp_path / "p.obj", precise, WRITER_TET_F)
    np.testing.assert_array_equal(trimesh.load(tmp_path / "p.obj", process=False, force="mesh").vertices, precise)
