"""Bad input through the real command line: one line, status 2, no traceback, no result.

Every case runs ``supportless run ...`` in its own subprocess, exactly as a user
would. The files are written here with trimesh or as raw bytes (never by the
code under test). All cases start at once in a few threads (the interpreter's
start-up dominates each); the preprocessing cache is the test session's one
(``tests/conftest.py`` sets ``SUPPORTLESS_CACHE_DIR``, the subprocesses inherit
it), so fTetWild runs only for the few cases that reach the geometry.

A refused case must

* exit with status 2,
* print exactly one line on stderr, ``error: <problem>. Fix: <fix>``, holding
  the case's key words (the problem and the fix),
* print no traceback on stdout or stderr,
* leave nothing that looks like a success in its run folder: no result.json,
  no deformed mesh. A run that got as far as its folder leaves an error.json
  with status ``failed`` and the same message, so a report lists it.

The cases that are repaired or handled (inverted normals, a planar mesh off
z = 0, an open surface, a huge or tiny coordinate range, separate bodies with
enough handles, a dense surface) must exit 0 and record their notice in
result.json (``notices``) and in the log. docs/robustness.md lists every case
with its message.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
import trimesh

ROOT = Path(__file__).resolve().parents[1]
# Small and fast everywhere: a tiny budget, no pictures, coarse metrics.
# select.slicer_top_k=0: these tests are about input, not the final judge (tests/test_limits_app.py).
QUICK = ["budget=20", "output.renders=false", "output.metrics_resolution=32", "output.progress=log", "select.slicer_top_k=0"]
WORKERS = 3


def supportless_command() -> list[str]:
    script = Path(sys.executable).with_name("supportless")
    return [str(script)] if script.exists() else [sys.executable, "-m", "supportless.experiments.cli"]


def app_environment() -> dict[str, str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.pop("HYDRA_FULL_ERROR", None)  # the app sets it itself; a user's own value must not matter
    return env


# --------------------------------------------------------------------------- input files


def _write(folder: Path, name: str, data: bytes | str) -> Path:
    path = folder / name
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


def _stl(mesh: trimesh.Trimesh) -> bytes:
    return mesh.export(file_type="stl")


def _box(size=(10.0, 10.0, 10.0), offset=(0.0, 0.0, 5.0)) -> trimesh.Trimesh:
    box = trimesh.creation.box(size)
    box.apply_translation(offset)
    return box


ASCII_STL_NAN = """solid broken
facet normal 0 0 1
outer loop
vertex nan 0 0
vertex 1 0 0
vertex 0 1 0
endloop
endfacet
facet normal 0 -1 0
outer loop
vertex 0 0 0
vertex 1 0 0
vertex 0 0 1
endloop
endfacet
endsolid broken
"""


def _overlapping_grids() -> str:
    """Two 4 x 4 grids of triangles on unit squares, the second shifted by (0.5, 0.3): an OBJ
    whose triangles cover part of the plane twice, which is not a valid 2D mesh."""
    lines, faces = [], []
    for dx, dy in ((0.0, 0.0), (0.5, 0.3)):
        base = len(lines)
        lines += [f"v {dx + i / 4} {dy + j / 4} 0" for i in range(5) for j in range(5)]
        for i in range(4):
            for j in range(4):
                a = base + 5 * i + j + 1
                faces += [f"f {a} {a + 5} {a + 6}", f"f {a} {a + 6} {a + 1}"]
    return "\n".join(lines + faces) + "\n"


def make_files(folder: Path) -> dict[str, Path]:
    """Every input file of the cases, written without the code under test."""
    rng = np.random.default_rng(0)
    garbage = bytes(rng.integers(0, 256, 700, dtype=np.uint8))
    files = {
        "empty": _write(folder, "empty.stl", b""),
        "blank": _write(folder, "blank.obj", "  \n\n\t \n"),
        "text_stl": _write(folder, "notes.stl", "shopping list\neggs\nmilk\n"),
        "text_obj": _write(folder, "notes.obj", "hello\nworld\n"),
        "text_off": _write(folder, "notes.off", "hello\n"),
        "garbage_stl": _write(folder, "junk.stl", garbage),
        "garbage_ply": _write(folder, "junk.ply", garbage),
        "garbage_obj": _write(folder, "junk.obj", b"\x00" + garbage),
        "nan_stl": _write(folder, "nan.stl", ASCII_STL_NAN),
        "inf_obj": _write(folder, "inf.obj", "v 0 0 0\nv inf 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n"),
        "points": _write(folder, "points.obj", "v 0 0 0\nv 1 0 0\nv 0 1 1\n"),
        "triangle": _write(folder, "triangle.stl", _stl(trimesh.Trimesh([[0, 0, 0], [1, 0, 1], [0, 1, 0]], [[0, 1, 2]]))),
        "degenerate": _write(folder, "line.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 3 2 1\n"),
        "bad_index": _write(folder, "index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n"),
        "step": _write(folder, "part.step", "ISO-10303-21;\n"),
        "truncated": _write(folder, "cut.stl", _stl(trimesh.creation.box())[:300]),
        "medit_truncated": _write(folder, "cut.mesh", "MeshVersionFormatted 1\nDimension 3\nVertices 4\n0 0 0 0\n1 0 0 0\n"),
        "bad_tgf": _write(folder, "bad.tgf", "1 a b c\n#\n1 2\n"),
        "tgf_undefined": _write(folder, "bone.tgf", "1 10 10 0\n2 20 10 0\n#\n1 3\n"),
        "bad_json": _write(folder, "bad.json", "{not json"),
        "empty_json": _write(folder, "empty.json", json.dumps({"handles": []})),
        "handles_txt": _write(folder, "rig.txt", "1 0 0\n"),
        "outside_2d": _write(folder, "outside.json", json.dumps({"handles": [{"point": [1000.0, 1000.0]}, {"point": [2.0, 2.0]}]})),
        "z_handles_2d": _write(folder, "z.json", json.dumps({"handles": [[2.0, 2.0, 5.0]]})),
        "same_vertex_2d": _write(folder, "twins.json", json.dumps({"handles": [[2.0, 2.0], [2.0, 2.0]]})),
        "tgf_repeated": _write(folder, "twice.tgf", "1 2 2 0\n2 10 2 0\n1 20 2 0\n#\n1 2\n"),
        "json_strings": _write(folder, "strings.json", json.dumps({"handles": [["2", "2"]]})),
        "json_booleans": _write(folder, "booleans.json", json.dumps({"handles": [[True, False]]})),
        "json_point_and_bone": _write(folder, "both.json", json.dumps({"handles": [{"point": [2, 2], "bone": [[2, 2], [8, 2]]}]})),
        "overlap_2d": _write(folder, "overlap.obj", _overlapping_grids()),
        "checkpoint": _write(folder, "checkpoint.pkl", b"this is not a pickle"),
    }
    # A user's config folder whose energy YAML misspells a term's name.
    (folder / "user_conf" / "energy").mkdir(parents=True)
    files["user_conf"] = folder / "user_conf"
    _write(folder / "user_conf" / "energy", "typo.yaml", "defaults:\n  - default\n  - _self_\nterms:\n  overhangg:\n    weight: 1.0\n")
    # Six separate 4 mm cubes, 6 mm apart.
    cubes = trimesh.util.concatenate([_box((4, 4, 4), (6.0 * i, 0.0, 2.0)) for i in range(6)])
    files["bodies"] = _write(folder, "bodies.stl", _stl(cubes))
    # Twelve 2 mm cubes in a row, 6 mm apart: fTetWild's coarsening drops most of them at a coarse edge length.
    row = trimesh.util.concatenate([_box((2, 2, 2), (6.0 * i, 0.0, 1.0)) for i in range(12)])
    files["row"] = _write(folder, "row.stl", _stl(row))
    files["one_handle_for_bodies"] = _write(folder, "first.json", json.dumps({"handles": [{"point": [0.0, 0.0, 2.0]}]}))
    inverted = _box()
    inverted.invert()
    files["inverted"] = _write(folder, "inside_out.stl", _stl(inverted))
    open_top = _box((10, 10, 10), (0, 0, 5))
    open_top = trimesh.Trimesh(open_top.vertices, open_top.faces[np.abs(open_top.face_normals[:, 2] - 1) > 1e-9])
    files["open"] = _write(folder, "open_top.stl", _stl(open_top))
    huge = _box()
    huge.apply_scale(1e12)
    files["huge"] = _write(folder, "huge.stl", _stl(huge))
    tiny = _box()
    tiny.apply_scale(1e-6)
    files["tiny"] = _write(folder, "tiny.stl", _stl(tiny))
    # A planar L-shaped plate at z = 5: a 2D shape not in the z = 0 plane.
    plate = np.array([[0, 0, 5], [10, 0, 5], [10, 3, 5], [3, 3, 5], [3, 10, 5], [0, 10, 5]], float)
    files["planar"] = _write(folder, "plate.obj", trimesh.Trimesh(plate, [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]]).export(file_type="obj"))
    # Two triangles folded along an edge: an open, non-planar sheet enclosing nothing.
    files["folded"] = _write(folder, "folded.obj", "v 0 0 0\nv 10 0 0\nv 10 10 0\nv 0 10 0\nv 0 0 10\nv 10 0 10\nf 1 2 3\nf 1 3 4\nf 1 2 6\nf 1 6 5\n")
    files["dense"] = _write(folder, "dense.stl", _stl(trimesh.creation.icosphere(subdivisions=4, radius=10.0)))
    # A 20 mm box with a closed 8 mm cavity, both shells wound outward as some exporters do.
    hollow = trimesh.util.concatenate([_box((20, 20, 20), (0, 0, 10)), _box((8, 8, 8), (0, 0, 10))])
    files["hollow"] = _write(folder, "hollow.stl", _stl(hollow))
    files.update(windows_files(folder))
    # A plate modelled +y up: a prism 10 deep in z whose cross-section is a trapezoid, 10 wide at
    # y = 0 and 4 at y = 1. Its base rests 100 mm2 for +y, 40 for -y, and its 7 mm2 end for +z.
    section = [(-5, 0), (5, 0), (2, 1), (-2, 1)]
    prism = trimesh.Trimesh([(x, y, z) for x, y in section for z in (-5.0, 5.0)]).convex_hull
    files["plate_y_up"] = _write(folder, "plate_y_up.stl", _stl(prism))
    # A user's file whose name Hydra cannot read unquoted: a space, a non-ASCII letter, '=' and ','.
    files["odd_name"] = _write(folder, "my part ü=1,2 (copy).STL", _stl(_box()))
    files["spaced_name"] = _write(folder, "my part ü.obj", _box().export(file_type="obj"))
    return files


BOM = b"\xef\xbb\xbf"
# A unit cube with quad faces, as OBJ, ASCII STL, ASCII PLY, OFF and MEDIT text (outward, counter-clockwise).
CUBE_CORNERS = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
CUBE_QUADS = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
CUBE_TRIANGLES = [t for a, b, c, d in CUBE_QUADS for t in ((a, b, c), (a, c, d))]


def windows_text(text: str) -> bytes:
    """Text as several Windows tools write it: a UTF-8 byte-order mark and CRLF line ends."""
    return BOM + text.replace("\n", "\r\n").encode()


def windows_files(folder: Path) -> dict[str, Path]:
    """The cube in every text mesh format, and 2D handles files, each with a BOM and CRLF."""
    vertex_lines = "".join(f"{x} {y} {z}\n" for x, y, z in CUBE_CORNERS)
    obj = "".join(f"v {x} {y} {z}\n" for x, y, z in CUBE_CORNERS) + "".join(
        "f " + " ".join(str(i + 1) for i in quad) + "\n" for quad in CUBE_QUADS
    )
    stl = "solid cube\n" + "".join(
        "facet normal 0 0 0\nouter loop\n" + "".join(f"vertex {x} {y} {z}\n" for x, y, z in (CUBE_CORNERS[i] for i in t))
        + "endloop\nendfacet\n" for t in CUBE_TRIANGLES
    ) + "endsolid cube\n"
    ply = (
        f"ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face 6\nproperty list uchar int vertex_indices\nend_header\n{vertex_lines}"
        + "".join("4 " + " ".join(map(str, quad)) + "\n" for quad in CUBE_QUADS)
    )
    off = "OFF\n8 6 0\n" + vertex_lines + "".join("4 " + " ".join(map(str, quad)) + "\n" for quad in CUBE_QUADS)
    tets = [(0, 1, 3, 4), (1, 2, 3, 6), (1, 4, 5, 6), (3, 4, 6, 7), (1, 3, 4, 6)]
    medit = (
        "MeshVersionFormatted 1\nDimension 3\nVertices\n8\n" + "".join(f"{x} {y} {z} 0\n" for x, y, z in CUBE_CORNERS)
        + "Tetrahedra\n5\n" + "".join(" ".join(str(i + 1) for i in t) + " 0\n" for t in tets) + "End\n"
    )
    return {
        "windows_obj": _write(folder, "windows_cube.obj", windows_text(obj)),
        "windows_stl": _write(folder, "windows_cube.stl", windows_text(stl)),
        "windows_ply": _write(folder, "windows_cube.ply", windows_text(ply)),
        "windows_off": _write(folder, "windows_cube.off", windows_text(off)),
        "windows_medit": _write(folder, "windows_cube.mesh", windows_text(medit)),
        "windows_tgf": _write(folder, "windows_rig.tgf", windows_text("1 6 3 0\n2 6 36 0\n3 41 36 0\n#\n1 2\n")),
        "windows_json": _write(folder, "windows_rig.json", windows_text(json.dumps({"handles": [{"point": [6, 3]}, {"point": [41, 36]}]}, indent=1))),
    }


# --------------------------------------------------------------------------- cases


@dataclass(frozen=True)
class Case:
    """One command line and what its one error line must say (lowercase key words)."""

    name: str
    args: Callable[[dict[str, Path]], list[str]]
    words: tuple[str, ...]


def mesh_file(key: str, *extra: str) -> Callable[[dict[str, Path]], list[str]]:
    return lambda f: ["mesh=file", f"mesh.path={f[key]}", *extra]


def handles_file(key: str, *extra: str) -> Callable[[dict[str, Path]], list[str]]:
    return lambda f: ["mesh=cantilever2d", "handles=file", f"handles.path={f[key]}", *extra]


def fixed(*args: str) -> Callable[[dict[str, Path]], list[str]]:
    return lambda f: list(args)


REFUSED = [
    # --- mesh files
    Case("missing mesh file", fixed("mesh=file", "mesh.path=/nonexistent/part.stl"), ("does not exist", "mesh.path")),
    Case("mesh path is a directory", lambda f: ["mesh=file", f"mesh.path={f['empty'].parent}"], ("is a directory", "inside it")),
    Case("mesh=file without a path", fixed("mesh=file"), ("mesh.path is not set", "mesh.path=")),
    Case("empty file", mesh_file("empty"), ("is empty", "export the mesh again")),
    Case("blank file", mesh_file("blank"), ("is empty", "export")),
    Case("text file named .stl", mesh_file("text_stl"), ("is not an stl file", "export the mesh again as stl")),
    Case("text file named .obj", mesh_file("text_obj"), ("contains no facets", "triangle surface")),
    Case("text file named .off", mesh_file("text_off"), ("cannot parse notes.off as off", "valid off")),
    Case("binary garbage .stl", mesh_file("garbage_stl"), ("not a valid stl", "truncated")),
    Case("binary garbage .ply", mesh_file("garbage_ply"), ("cannot parse junk.ply as ply", "export it again")),
    Case("binary garbage .obj", mesh_file("garbage_obj"), ("holds binary data", "export the mesh again as obj")),
    Case("truncated binary stl", mesh_file("truncated"), ("size does not match its facet count", "truncated")),
    Case("stl with nan coordinates", mesh_file("nan_stl"), ("1 vertices with nan or infinite coordinates", "re-export")),
    Case("obj with an infinite coordinate", mesh_file("inf_obj"), ("nan or infinite", "re-export")),
    Case("mesh with no facets", mesh_file("points"), ("contains no facets", "triangle surface")),
    Case("single flat triangle in 3d", mesh_file("triangle"), ("has no volume", "one plane", "closed")),
    Case("only zero-area facets", mesh_file("degenerate"), ("no facets with non-zero area", "encloses a volume")),
    Case("facet index out of range", mesh_file("bad_index"), ("cannot parse index.obj as obj", "export it again")),
    Case("unsupported format", mesh_file("step"), ("unsupported mesh format '.step'", ".stl")),
    Case("truncated medit file", mesh_file("medit_truncated"), ("announces 4 entries but holds 2", "truncated")),
    Case("unknown built-in shape", fixed("mesh.spec=builtin:teacup"), ("unknown built-in shape", "mushroom")),
    Case("mesh.path beside a built-in shape", lambda f: ["mesh=arch", f"mesh.path={f['windows_obj']}"],
         ("is set but the mesh config builtin:arch does not read it", "supportless run mesh=file mesh.path=")),
    Case("missing file named with a space and a non-ascii letter", lambda f: [f"mesh.path={f['windows_obj'].parent}/no such part ü.obj"],
         ("token recognition error", "quote the value", "'mesh.path=\"", "no such part ü.obj\"'")),
    # --- separate bodies
    Case("fewer automatic handles than bodies", mesh_file("bodies", "handles=auto", "handles.count=4"),
         ("6 separate parts", "handles.count >= 6")),
    Case("a handles file that misses bodies", lambda f: ["mesh=file", f"mesh.path={f['bodies']}", "handles=file",
                                                          f"handles.path={f['one_handle_for_bodies']}"],
         ("5 of the 6 separate parts", "have no handle", "every part")),
    # --- limits
    Case("volume mesh too fine for the limit", fixed("mesh=cantilever", "volume.edge_length=0.001"),
         ("volume.max_elements = 200000", "larger volume.edge_length")),
    Case("2d mesh above the element limit", fixed("mesh=cantilever2d", "volume.max_elements=100"),
         ("above the limit volume.max_elements = 100", "coarser mesh")),
    # --- handles
    Case("zero handles", fixed("handles=auto", "handles.count=0"), ("handles.count = 0", "at least one handle")),
    Case("more handles than vertices", fixed("mesh=cantilever2d", "handles=auto", "handles.count=100000"),
         ("100000 handles requested", "vertices", "fewer handles")),
    Case("handle outside the solid", handles_file("outside_2d"), ("handle 0", "lies outside the solid", "handles=auto")),
    Case("two handles on one vertex", handles_file("same_vertex_2d"), ("closer than the volume mesh resolution", "move them apart")),
    Case("3d handles for a 2d shape", handles_file("z_handles_2d"), ("non-zero z for a 2d shape", "z = 0")),
    Case("malformed tgf", handles_file("bad_tgf"), ("is not a valid .tgf file", "'#' line")),
    Case("tgf bone with an undefined vertex", handles_file("tgf_undefined"), ("undefined vertex 3", "'#' line")),
    Case("malformed handles json", handles_file("bad_json"), ("is not valid json", "line 1", '{"handles"')),
    Case("tgf vertex index used twice", handles_file("tgf_repeated"), ("defines vertex 1 twice", "its own index")),
    Case("handle coordinates as strings", handles_file("json_strings"), ("are not numbers", '["2", "2"]')),
    Case("handle coordinates as booleans", handles_file("json_booleans"), ("are not numbers", "[true, false]")),
    Case("handle with a point and a bone", handles_file("json_point_and_bone"), ("both a 'point' and a 'bone'", "one of them")),
    Case("overlapping triangles in a 2d mesh", mesh_file("overlap_2d", "handles=auto", "handles.count=2"),
         ("overlapping or crossing triangles", "meet only at shared edges")),
    Case("handles json without handles", handles_file("empty_json"), ("defines no handles", "automatic handles")),
    Case("handles file of another format", handles_file("handles_txt"), ("neither .json nor .tgf", ".tgf")),
    Case("missing handles file", fixed("mesh=cantilever2d", "handles=file", "handles.path=/nonexistent/rig.tgf"),
         ("does not exist", "handles=auto")),
    Case("handles=file without a path", fixed("handles=file"), ("handles.path is not set", "handles=auto")),
    # --- config values
    Case("negative weight", fixed("energy.terms.arap.weight=-1"), ("energy.terms.arap.weight = -1", "weight >= 0")),
    Case("nan weight", fixed("energy.terms.overhang.weight=nan"), ("not a finite number", "weight >= 0")),
    Case("alpha_max above 90", fixed("printer.alpha_max=95"), ("printer.alpha_max = 95 is outside (0, 90)", "between 0 and 90")),
    Case("alpha_max of 90", fixed("printer.alpha_max=90"), ("printer.alpha_max = 90 is outside (0, 90)", "between 0 and 90")),
    Case("alpha_max of 0", fixed("printer.alpha_max=0"), ("printer.alpha_max = 0 is outside (0, 90)", "between 0 and 90")),
    Case("negative alpha_max", fixed("printer.alpha_max=-10"), ("printer.alpha_max = -10", "between 0 and 90")),
    Case("zero budget", fixed("budget=0"), ("budget = 0", "number of objective evaluations")),
    Case("negative budget", fixed("budget=-5"), ("budget = -5", "number of objective evaluations")),
    Case("budget of the wrong type", fixed("budget=abc"), ("'abc'", "budget", "type integer")),
    Case("typo in a key", fixed("budgett=3"), ("budgett", "did you mean budget")),
    Case("typo in a nested key", fixed("printer.alpha_maxx=30"), ("alpha_maxx", "did you mean printer.alpha_max")),
    Case("negative seed", fixed("seed=-1"), ("seed = -1", "non-negative integer")),
    Case("zero max_seconds", fixed("max_seconds=0"), ("max_seconds = 0", "max_seconds > 0")),
    Case("negative rotation bound", fixed("bounds.max_angle_deg=-3"), ("bounds.max_angle_deg = -3", "[0, 180]")),
    Case("bounds allowing no motion", fixed("bounds.max_angle_deg=0", "bounds.max_translation=0"), ("no motion", "> 0")),
    Case("every energy term disabled", fixed("energy.terms.arap.enabled=false", "energy.terms.overhang.enabled=false",
                                             "energy.terms.intersection.enabled=false"), ("every energy term is disabled", "arap")),
    Case("unknown energy parameter", fixed("energy.terms.arap.params.clusterz=3"), ("clusterz", "energy.terms.arap.params")),
    Case("unknown energy", lambda f: [f"hydra.searchpath=[file://{f['user_conf']}]", "energy=typo"],
         ("unknown energy 'overhangg'", "arap", "intersection", "overhang")),
    Case("unknown optimizer", fixed("optimizer.name=foo"), ("unknown optimizer 'foo'", "nlopt", "pso")),
    Case("unknown optimizer config", fixed("optimizer=nope"), ("optimizer/nope", "bobyqa", "pso", "sbplx")),
    Case("unknown energy config", fixed("energy=nope"), ("energy/nope", "default", "no_arap")),
    Case("unknown optimizer option", fixed("optimizer.options.swarm_siz=3"), ("swarm_siz", "optimizer.options")),
    Case("invalid optimizer option value", fixed("optimizer.options.swarm_size=0"), ("swarm_size", ">= 2")),
    Case("invalid optimizer choice", fixed("optimizer.options.inertia=bogus"), ("invalid inertia 'bogus'", "constriction")),
    Case("invalid progress mode", fixed("output.progress=bogus"), ("'bogus'", "auto, bar, log, off")),
    Case("zero print direction", fixed("printer.direction=[0,0,0]"), ("print direction", "non-zero", "[0, 0, 1]")),
    Case("print direction of the wrong size", fixed("printer.direction=[0,1]"), ("has 2 components", "is 3d", "3 components")),
    Case("edge length above 1", fixed("volume.edge_length=2"), ("edge_length = 2", "fraction of the bounding-box diagonal")),
    Case("negative fTetWild envelope", fixed("volume.epsilon=-1"), ("volume.epsilon = -1", "0.001")),
    Case("negative fTetWild iterations", fixed("volume.optimize_iterations=-1"), ("volume.optimize_iterations = -1", "integer >= 0")),
    Case("missing checkpoint", fixed("resume=/nonexistent/checkpoint.pkl"), ("does not exist", "checkpoint")),
    Case("corrupt checkpoint", lambda f: [f"resume={f['checkpoint']}"], ("not readable", "checkpoint.pkl")),
    # --- output
    Case("output directory under a file", fixed("hydra.run.dir=/etc/hostname/sub"), ("cannot write /etc/hostname/sub", "writable output directory")),
    Case("output directory in /proc", fixed("hydra.run.dir=/proc/forbidden"), ("cannot write /proc/forbidden", "hydra.run.dir=")),
]


@dataclass(frozen=True)
class Handled:
    """A case that works: exit 0, with a notice holding ``words`` (None: no notice is required)."""

    name: str
    args: Callable[[dict[str, Path]], list[str]]
    words: tuple[str, ...] | None


HANDLED = [
    Handled("inverted normals are repaired", mesh_file("inverted", "volume.edge_length=0.2", "handles=auto", "handles.count=3"),
            ("normals pointed inward", "inverted all facets")),
    Handled("2d mesh off the z = 0 plane", mesh_file("planar", "handles=auto", "handles.count=3"),
            ("planar mesh lies at z = 5", "(x, y)")),
    Handled("open surface is closed by fTetWild", mesh_file("open", "volume.edge_length=0.2", "handles=auto", "handles.count=3"),
            ("the surface is open (4 edges", "check the result")),
    Handled("folded open sheet is closed by fTetWild", mesh_file("folded", "handles=auto", "handles.count=2"),
            ("the surface is open (6 edges", "check the result")),
    Handled("cavity wound outward is kept hollow", mesh_file("hollow", "volume.edge_length=0.1", "handles=auto", "handles.count=3"),
            ("1 closed pieces lie inside others", "kept as cavities")),
    Handled("separate bodies with a handle each", mesh_file("bodies", "handles=auto", "handles.count=8"),
            ("6 separate parts", "its own handles")),
    Handled("dense surface is decimated first", mesh_file("dense", "volume.max_input_facets=1000", "handles=auto", "handles.count=3"),
            ("5120 facets", "decimated to 1000", "full resolution")),
    Handled("small parts lost by a coarse volume mesh are carried", mesh_file("row", "volume.edge_length=0.1", "handles=auto", "handles.count=12"),
            ("of the 12 separate parts", "lost by the volume mesh", "moves as one piece")),
    Handled("mesh.path alone selects the file", lambda f: [f"mesh.path={f['windows_obj']}"], None),
    Handled("a mesh file as the first argument", lambda f: [str(f["odd_name"]), "volume.edge_length=0.2"], None),
    Handled("mesh.path with a space and a non-ascii letter", lambda f: [f"mesh.path={f['spaced_name']}", "volume.edge_length=0.2"], None),
    Handled("obj with a byte-order mark, crlf and quads", lambda f: [str(f["windows_obj"])], None),
    Handled("ascii stl with a byte-order mark and crlf", lambda f: [str(f["windows_stl"])], None),
    Handled("ascii ply with a byte-order mark, crlf and quads", lambda f: [str(f["windows_ply"])], None),
    Handled("off with a byte-order mark, crlf and quads", lambda f: [str(f["windows_off"])], None),
    Handled("medit with a byte-order mark and crlf", lambda f: [str(f["windows_medit"]), "handles=auto", "handles.count=2"], None),
    Handled("tgf handles with a byte-order mark and crlf", handles_file("windows_tgf"), None),
    Handled("handles json with a byte-order mark and crlf", handles_file("windows_json"), None),
    Handled("a part modelled +y up", lambda f: [str(f["plate_y_up"]), "volume.edge_length=0.2"],
            ("print direction +z rests", "+y up would rest", "add printer=y_up", "this run keeps +z")),
    Handled("unwritable cache directory", fixed("mesh=cantilever2d", "cache.dir=/etc/hostname/cache"), None),
    Handled("coordinates of 1e12", mesh_file("huge", "volume.edge_length=0.2", "handles=auto", "handles.count=3"), None),
    Handled("coordinates of 1e-6", mesh_file("tiny", "volume.edge_length=0.2", "handles=auto", "handles.count=3"), None),
]


# --------------------------------------------------------------------------- running them


@dataclass
class Outcome:
    args: list[str]
    status: int
    stdout: str
    stderr: str
    run_dir: Path


def run_case(name: str, args: list[str], root: Path) -> Outcome:
    run_dir = root / "runs" / "".join(c if c.isalnum() else "_" for c in name)  # no '=' in an override's value
    if not any(a.startswith("hydra.run.dir=") for a in args):
        args = [*args, f"hydra.run.dir={run_dir}"]
    # A first argument that is not an override (the short form `supportless run PART ...`) stays first.
    head = args[:1] if args and Path(args[0]).is_file() else []
    done = subprocess.run(
        [*supportless_command(), "run", *head, *QUICK, *args[len(head):]],
        env=app_environment(), cwd=root, capture_output=True, text=True, timeout=600,
    )
    return Outcome(args, done.returncode, done.stdout, done.stderr, run_dir)


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory) -> dict[str, Outcome]:
    """Every case of this module, run in parallel subprocesses (once)."""
    root = tmp_path_factory.mktemp("robustness")
    files = make_files(root)
    jobs = {case.name: case.args(files) for case in [*REFUSED, *HANDLED]}
    with ThreadPoolExecutor(WORKERS) as pool:
        futures = {name: pool.submit(run_case, name, args, root) for name, args in jobs.items()}
        found = {name: future.result() for name, future in futures.items()}
    table = os.environ.get("SUPPORTLESS_ROBUSTNESS_TABLE")
    if table:  # docs/robustness.md's table: SUPPORTLESS_ROBUSTNESS_TABLE=/tmp/table.md pytest tests/test_robustness.py
        write_table(Path(table), found, root)
    return found


def write_table(path: Path, found: dict[str, Outcome], root: Path) -> None:
    """A markdown table of every case: the command line's overrides, the status, the message or notice."""
    rows = ["| case | overrides | status | message (stderr) or notice (result.json) |", "|---|---|---|---|"]
    for case in [*REFUSED, *HANDLED]:
        outcome = found[case.name]
        args = " ".join(a for a in outcome.args if not a.startswith("hydra.run.dir=") or "runs/" not in a)
        args = args.replace(str(root), "DIR")
        if outcome.status == 0:
            notices = json.loads((outcome.run_dir / "result.json").read_text()).get("notices") or []
            text = "; ".join(notices) or "(runs; no notice)"
        else:
            text = outcome.stderr.strip().replace(str(root), "DIR")
        cell = text.replace("|", "\\|")
        rows.append(f"| {case.name} | `{args}` | {outcome.status} | {cell} |")
    path.write_text("\n".join(rows) + "\n")


def test_there_are_at_least_thirty_refused_cases():
    assert len({c.name for c in REFUSED}) == len(REFUSED) >= 30


@pytest.mark.parametrize("case", REFUSED, ids=[c.name for c in REFUSED])
def test_bad_input_is_refused_in_one_line(case, outcomes):
    outcome = outcomes[case.name]
    report = f"{' '.join(outcome.args)}\nstatus {outcome.status}\nstderr:\n{outcome.stderr}\nstdout:\n{outcome.stdout[-2000:]}"
    assert outcome.status == 2, report
    lines = outcome.stderr.strip().splitlines()
    assert len(lines) == 1, report
    line = lines[0]
    assert line.startswith("error: ") and ". Fix: " in line, report
    problem, fix = line[len("error: "):].split(". Fix: ", 1)
    assert problem.strip() and fix.strip(), report
    for word in case.words:
        assert word.lower() in line.lower(), f"{word!r} not in: {line}"
    assert "Traceback" not in outcome.stdout + outcome.stderr, report
    # Nothing looks like a success: no result, no deformed mesh.
    for name in ("result.json", "deformed.stl", "deformed.obj", "after.png", "rest.stl", "history.jsonl", "checkpoint.pkl"):
        assert not (outcome.run_dir / name).exists(), f"{name} written for a refused run"
    error_file = outcome.run_dir / "error.json"
    if error_file.exists():
        error = json.loads(error_file.read_text())
        assert error["status"] == "failed"
        assert error["error"] in line
        assert error["traceback"] is None  # bad input, not a bug


@pytest.mark.parametrize("case", HANDLED, ids=[c.name for c in HANDLED])
def test_repairable_input_runs_with_a_notice(case, outcomes):
    outcome = outcomes[case.name]
    report = f"{' '.join(outcome.args)}\nstatus {outcome.status}\nstderr:\n{outcome.stderr}\nstdout:\n{outcome.stdout[-2000:]}"
    assert outcome.status == 0, report
    assert "Traceback" not in outcome.stdout + outcome.stderr, report
    result = json.loads((outcome.run_dir / "result.json").read_text())
    assert result["status"] == "max_evaluations" and result["evaluations"] == 20
    assert np.isfinite(result["objective"]["before"]) and np.isfinite(result["objective"]["after"])
    assert (outcome.run_dir / "deformed.stl").is_file()
    # The repaired mesh was written whole: every facet the result reports.
    written = trimesh.load(outcome.run_dir / "deformed.stl", process=False, force="mesh")
    assert len(written.faces) == result["mesh"]["output_faces"] > 0, report
    if case.words is not None:
        notices = [n for n in result["notices"] if all(w.lower() in n.lower() for w in case.words)]
        assert notices, f"no notice with {case.words} in {result['notices']}"
        # The notice is also a warning in the log (stdout and supportless.log).
        assert notices[0] in outcome.stdout and "WARNING" in outcome.stdout


def test_huge_and_tiny_coordinates_keep_their_scale(outcomes):
    """Repairs use tolerances relative to the size: nothing is merged away, units are kept."""
    for name, scale in (("coordinates of 1e12", 1e12), ("coordinates of 1e-6", 1e-6)):
        run_dir = outcomes[name].run_dir
        rest = trimesh.load(run_dir / "rest.stl", force="mesh", process=False)  # trimesh's own merge overflows at 1e12
        assert len(rest.faces) == 12
        np.testing.assert_allclose(np.ptp(rest.vertices, axis=0), [10 * scale] * 3, rtol=1e-6)
        result = json.loads((run_dir / "result.json").read_text())
        assert result["mesh"]["output_vertices"] == 8 and result["mesh"]["volume_elements"] > 0


def test_separate_bodies_each_get_an_automatic_handle(outcomes):
    run_dir = outcomes["separate bodies with a handle each"].run_dir
    handles = json.loads((run_dir / "handles.json").read_text())["handles"]
    points = np.array([h["point"] for h in handles])
    # Cube i spans x in [6 i - 2, 6 i + 2]: every cube holds at least one handle.
    cube_of_handle = np.round(points[:, 0] / 6.0).astype(int)
    assert set(cube_of_handle) == set(range(6))


def test_an_unwritable_cache_is_a_warning_in_the_log_not_on_stderr(outcomes):
    outcome = outcomes["unwritable cache directory"]
    assert outcome.stderr.strip() == ""
    assert "cache directory /etc/hostname/cache is not writable" in outcome.stdout
    assert "computing without cache" in (outcome.run_dir / "supportless.log").read_text()


# The user's own file: the run processed it (result.json names it), whatever its name or line ends.
USERS_FILE = {
    "mesh.path alone selects the file": "windows_obj",
    "a mesh file as the first argument": "odd_name",
    "mesh.path with a space and a non-ascii letter": "spaced_name",
    "obj with a byte-order mark, crlf and quads": "windows_obj",
    "ascii stl with a byte-order mark and crlf": "windows_stl",
    "ascii ply with a byte-order mark, crlf and quads": "windows_ply",
    "off with a byte-order mark, crlf and quads": "windows_off",
    "medit with a byte-order mark and crlf": "windows_medit",
    "a part modelled +y up": "plate_y_up",
}


@pytest.mark.parametrize("name", list(USERS_FILE))
def test_the_run_processed_the_users_file(name, outcomes):
    outcome = outcomes[name]
    assert outcome.status == 0, outcome.stderr
    assert outcome.stderr.strip() == ""  # no error line, no warning on stderr
    result = json.loads((outcome.run_dir / "result.json").read_text())
    folder = outcome.run_dir.parents[1]
    expected = folder / make_files_names()[USERS_FILE[name]]
    assert result["mesh"]["spec"] == str(expected)
    assert result["mesh"]["name"] == expected.stem
    if USERS_FILE[name].startswith("windows_"):
        # The cube, all of it: 8 corners and 12 triangles (the quads split in two).
        assert (result["mesh"]["output_vertices"], result["mesh"]["output_faces"]) == (8, 12)
        rest = trimesh.load(outcome.run_dir / "rest.stl", force="mesh")
        np.testing.assert_allclose(rest.bounds, [[0, 0, 0], [1, 1, 1]], atol=1e-9)
        assert abs(rest.volume - 1.0) < 1e-9


def make_files_names() -> dict[str, str]:
    """The file names make_files writes, by key (written into a throwaway folder)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        return {key: path.name for key, path in make_files(Path(tmp)).items()}


@pytest.mark.parametrize("name, points", [
    ("tgf handles with a byte-order mark and crlf", [[6, 3], [6, 36], [41, 36]]),
    ("handles json with a byte-order mark and crlf", [[6, 3], [41, 36]]),
])
def test_handles_files_with_a_byte_order_mark_are_read(name, points, outcomes):
    outcome = outcomes[name]
    assert outcome.status == 0 and outcome.stderr.strip() == "", outcome.stderr
    handles = json.loads((outcome.run_dir / "handles.json").read_text())["handles"]
    corners = [tuple(c) for h in handles for c in (h["bone"] if "bone" in h else [h["point"]])]
    assert sorted(corners) == sorted(map(tuple, map(lambda p: [float(v) for v in p], points)))


def test_the_print_direction_notice_leaves_the_run_as_it_was(outcomes):
    outcome = outcomes["a part modelled +y up"]
    result = json.loads((outcome.run_dir / "result.json").read_text())
    assert result["printer"]["direction"] == [0.0, 0.0, 1.0]
    # 100 mm2 of base for +y against the 7 mm2 end it stands on for +z.
    notice = next(n for n in result["notices"] if n.startswith("print direction"))
    assert "rests an area of 7 on the plate" in notice and "would rest 100" in notice and "(14 times)" in notice
    # Built-in shapes, and a file already printed along its best axis, get no notice.
    for name in ("obj with a byte-order mark, crlf and quads", "separate bodies with a handle each"):
        notices = json.loads((outcomes[name].run_dir / "result.json").read_text())["notices"]
        assert not any(n.startswith("print direction") for n in notices), notices
