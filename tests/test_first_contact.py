"""A new user's first runs on their own part: the short form, quoting, Windows text, the
print-direction notice and small separate parts.

The command-line cases run the real console script in subprocesses and, where
an error names a fix, run the fix exactly as printed and check that it works.
The cases that only need one run each are in tests/test_robustness.py (and in
docs/robustness.md's table); the helpers below are checked against
independent references (Hydra's own override parser, closed-form areas, a
least-squares affine fit).
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from supportless.experiments.print_direction import direction_notice, override_for
from supportless.experiments.shortcut import expand_run_arguments, hydra_quoted, path_override
from supportless.framework.geometry.plate_contact import axis_contact_areas, contact_area
from supportless.framework.plumbing.textio import ascii_ply, decode

from conftest import shared_mesh

# select.slicer_top_k=0: these tests are about input, not the final judge (tests/test_limits_app.py).
QUICK = ["budget=20", "output.renders=false", "output.metrics=false", "output.progress=log", "select.slicer_top_k=0"]


def supportless_command() -> list[str]:
    script = Path(sys.executable).with_name("supportless")
    return [str(script)] if script.exists() else [sys.executable, "-m", "supportless.experiments.cli"]


def app_environment() -> dict[str, str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.pop("HYDRA_FULL_ERROR", None)
    return env


def run(args: list[str], cwd: Path, run_dir: Path) -> subprocess.CompletedProcess:
    """``supportless run ARGS`` with a small budget; a first argument that is a file stays first."""
    head = args[:1] if args and not args[0].startswith("-") and (cwd / args[0]).is_file() else []
    return subprocess.run(
        [*supportless_command(), "run", *head, *QUICK, *args[len(head):], f"hydra.run.dir={run_dir}"],
        env=app_environment(), cwd=cwd, capture_output=True, text=True, timeout=900,
    )


def error_line(done: subprocess.CompletedProcess) -> tuple[str, str]:
    """(problem, fix) of a refused run's one stderr line."""
    assert done.returncode == 2, done.stderr + done.stdout[-2000:]
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and ". Fix: " in lines[0], done.stderr
    problem, fix = lines[0][len("error: "):].split(". Fix: ", 1)
    return problem, fix


def result_of(done: subprocess.CompletedProcess, run_dir: Path) -> dict:
    assert done.returncode == 0, done.stderr + done.stdout[-3000:]
    assert done.stderr.strip() == "" and "Traceback" not in done.stdout
    return json.loads((run_dir / "result.json").read_text())


def cube_obj(path: Path) -> Path:
    box = trimesh.creation.box((10.0, 10.0, 10.0))
    box.apply_translation((0.0, 0.0, 5.0))
    path.write_text(box.export(file_type="obj"))
    return path


# --------------------------------------------------------------------------- following a printed fix


def test_the_fix_for_mesh_path_beside_a_built_in_shape_runs_the_file(tmp_path):
    part = cube_obj(tmp_path / "part.obj")
    problem, fix = error_line(run(["mesh=arch", f"mesh.path={part}"], tmp_path, tmp_path / "refused"))
    assert "the file would be ignored" in problem
    # "select the file: supportless run mesh=file mesh.path=PART, or simply supportless run PART"
    commands = re.findall(r"supportless run (.+?)(?:, or simply |$)", fix)
    assert len(commands) == 2, fix
    for number, command in enumerate(commands):
        run_dir = tmp_path / f"fixed{number}"
        result = result_of(run(shlex.split(command), tmp_path, run_dir), run_dir)
        assert result["mesh"]["spec"] == str(part)


def test_the_quoting_fix_for_an_unreadable_path_runs_the_file(tmp_path):
    part = tmp_path / "my part ü.obj"
    problem, fix = error_line(run([f"mesh.path={part}"], tmp_path, tmp_path / "refused"))
    assert "token recognition error" in problem
    quoted = fix.split("in the shell: ", 1)[1]
    assert shlex.split(quoted) == [f'mesh.path="{part}"']
    cube_obj(part)  # the user creates (or finds) the file; the fix as printed then works
    run_dir = tmp_path / "fixed"
    result = result_of(run(shlex.split(quoted) + ["volume.edge_length=0.2"], tmp_path, run_dir), run_dir)
    assert result["mesh"]["spec"] == str(part) and result["mesh"]["name"] == "my part ü"


def test_the_handles_count_fix_for_separate_bodies_runs(tmp_path):
    cubes = []
    for i in range(6):
        cube = trimesh.creation.box((4.0, 4.0, 4.0))
        cube.apply_translation((6.0 * i, 0.0, 2.0))
        cubes.append(cube)
    part = tmp_path / "bodies.stl"
    part.write_bytes(trimesh.util.concatenate(cubes).export(file_type="stl"))
    problem, fix = error_line(run([str(part), "handles=auto", "handles.count=4"], tmp_path, tmp_path / "refused"))
    count = int(re.search(r"handles\.count >= (\d+)", fix).group(1))
    assert count == 6 and "6 separate parts" in problem
    run_dir = tmp_path / "fixed"
    result = result_of(run([str(part), "handles=auto", f"handles.count={count}"], tmp_path, run_dir), run_dir)
    assert result["mesh"]["handles"] == 6


def test_the_ogre_runs_with_its_small_parts_carried(tmp_path):
    """124,008 facets, 44 surface parts (teeth and claws about 2 % of the diagonal): it runs,
    says what it did, and every carried part moves as one (affine) piece."""
    ogre = shared_mesh("ogre.obj")
    run_dir = tmp_path / "ogre"
    done = run([str(ogre), "mode=deform", "budget=600"], tmp_path, run_dir)  # one optimisation, long enough for the best point to move off the rest pose
    result = result_of(done, run_dir)
    assert result["mesh"]["spec"] == str(ogre) and result["mesh"]["output_faces"] == 124004
    notice = next(n for n in result["notices"] if "separate parts of the surface are too small" in n)
    carried, parts = map(int, re.match(r"(\d+) of the (\d+) separate parts", notice).groups())
    assert parts == 42 and carried >= 30  # 41 material parts besides the body, most of them tiny
    assert notice in done.stdout
    assert result["status"] == "max_evaluations" and result["objective"]["after"] < result["objective"]["before"]

    # Each small material part of the output moved by one affine map (a least-squares fit leaves
    # no residual), checked from the written meshes (facet by facet, same order), not from the weights.
    rest = trimesh.load(run_dir / "rest.stl", force="mesh", process=False).triangles.reshape(-1, 3)
    moved = trimesh.load(run_dir / "deformed.stl", force="mesh", process=False).triangles.reshape(-1, 3)
    assert rest.shape == moved.shape
    corners, first, index = np.unique(rest, axis=0, return_index=True, return_inverse=True)
    surface = trimesh.Trimesh(corners, index.reshape(-1, 3), process=False)
    pieces = trimesh.graph.connected_component_labels(surface.face_adjacency, node_count=len(surface.faces))
    diagonal = float(np.linalg.norm(np.ptp(corners, axis=0)))
    assert np.linalg.norm(moved - rest, axis=1).max() > 1e-4 * diagonal  # the deformation did something
    def affine_residual(ids):
        before, after = corners[ids], moved[first[ids]]
        homogeneous = np.column_stack([before, np.ones(len(before))])
        fit, *_ = np.linalg.lstsq(homogeneous, after, rcond=None)
        return np.abs(homogeneous @ fit - after).max()

    # The check can fail: the body, which bends, is far from one affine map.
    body = np.argmax(np.bincount(pieces))
    assert affine_residual(np.unique(surface.faces[pieces == body])) > 1e-3 * diagonal
    checked = 0
    for piece in np.unique(pieces):
        part = surface.submesh([np.flatnonzero(pieces == piece)], append=True)
        ids = np.unique(surface.faces[pieces == piece])
        # Large parts deform; a cavity's shell (negative volume) follows the volume around it.
        if np.linalg.norm(np.ptp(corners[ids], axis=0)) > 0.02 * diagonal or len(ids) < 20 or part.volume <= 0:
            continue
        residual = affine_residual(ids)
        assert residual < 1e-5 * diagonal, (piece, residual)
        checked += 1
    assert checked >= 20


# --------------------------------------------------------------------------- the helpers


WEIRD_NAMES = [
    "my part ü.obj", "a=b,c.stl", "it's.obj", 'say "hi".ply', "back\\slash\\.off", "trailing\\", "${oops}.obj",
    "[brackets] {braces}.stl", "tab\tand  spaces.obj", "日本語.obj", "plain/part_1.stl", "~/a+b%c^d@e:f.stl", "-dash.obj",
]


@pytest.mark.parametrize("name", WEIRD_NAMES)
def test_hydra_reads_the_quoted_path_back_as_it_was(name):
    """Checked with Hydra's own override parser and OmegaConf's resolution (as mesh.spec's ${.path} does)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf

    override = OverridesParser.create().parse_override(path_override("mesh.path", name))
    config = OmegaConf.create({"mesh": {"path": override.value(), "spec": "${.path}"}})
    assert OmegaConf.to_container(config, resolve=True)["mesh"] == {"path": name, "spec": name}


def test_plain_paths_stay_unquoted_and_quoted_ones_are_quoted():
    assert path_override("mesh.path", "/data/part-1.stl") == "mesh.path=/data/part-1.stl"
    assert hydra_quoted("my part ü.obj") == '"my part ü.obj"'


def test_the_short_form_expands_to_mesh_file(tmp_path):
    part = cube_obj(tmp_path / "a part.obj")
    assert expand_run_arguments([str(part), "budget=5"]) == ["mesh=file", f'mesh.path="{part}"', "budget=5"]
    assert expand_run_arguments([str(part), "-m", "seed=0,1"]) == ["-m", "mesh=file", f'mesh.path="{part}"', "seed=0,1"]
    assert expand_run_arguments([str(part), "--cfg", "job"]) == ["--cfg", "job", "mesh=file", f'mesh.path="{part}"']
    assert expand_run_arguments(["handles.path=rig.tgf"]) == ["handles=file", "handles.path=rig.tgf"]
    # mesh.path alone selects mesh=file; a mesh choice of the user's own is left alone.
    assert expand_run_arguments(["budget=5", "mesh.path=x.stl"]) == ["budget=5", "mesh=file", "mesh.path=x.stl"]
    assert expand_run_arguments(["mesh=arch", "mesh.path=x.stl"]) == ["mesh=arch", "mesh.path=x.stl"]
    # Not a mesh file (missing, a directory, another extension): untouched.
    assert expand_run_arguments(["missing.stl", "x=1"]) == ["missing.stl", "x=1"]
    assert expand_run_arguments([str(tmp_path), "mesh=arch"]) == [str(tmp_path), "mesh=arch"]
    assert expand_run_arguments(["--cfg", "job"]) == ["--cfg", "job"]


def test_text_is_decoded_without_its_byte_order_mark_and_crlf():
    assert decode(b"\xef\xbb\xbfv 0 0 0\r\nv 1 0 0\rf 1 2 3\r\n") == "v 0 0 0\nv 1 0 0\nf 1 2 3\n"
    assert decode("\ufeffsolid x\r\n".encode("utf-16")) == "solid x\n"
    assert decode(b"plain\n") == "plain\n"
    # A binary PLY's payload is never touched (only the mark before it is dropped).
    binary = b"ply\nformat binary_little_endian 1.0\nend_header\n\r\n\x00\r"
    assert ascii_ply(b"\xef\xbb\xbf" + binary) == binary
    assert ascii_ply(b"ply\r\nformat ascii 1.0\r\nend_header\r\n1 2 3\r\n") == b"ply\nformat ascii 1.0\nend_header\n1 2 3\n"


def test_contact_area_of_a_box_is_its_face_area():
    box = trimesh.creation.box((2.0, 3.0, 5.0))  # x y z extents
    areas = axis_contact_areas(box.vertices, box.faces)
    expected = {"+x": 15.0, "-x": 15.0, "+y": 10.0, "-y": 10.0, "+z": 6.0, "-z": 6.0}
    assert areas == pytest.approx(expected, rel=1e-12)
    # Turned 40 degrees about x, the box stands on an edge for +z: no facet lies on the plate.
    turned = box.copy()
    turned.apply_transform(trimesh.transformations.rotation_matrix(np.radians(40), [1, 0, 0]))
    assert contact_area(turned.vertices, turned.faces, (0, 0, 1)) == 0.0
    # ... and along its own tilted axis it rests on its 2 x 3 face again.
    axis = trimesh.transformations.rotation_matrix(np.radians(40), [1, 0, 0])[:3, 2]
    assert contact_area(turned.vertices, turned.faces, axis) == pytest.approx(6.0)


def test_contact_area_counts_only_facets_that_face_down_near_the_lowest_point():
    # A 1 x 1 base at z = 0 under a pyramid: the base only; the slanted sides touch z = 0 along edges.
    apex = np.array([[0.5, 0.5, 1.0]])
    base = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    pyramid = trimesh.Trimesh(np.vstack([base, apex])).convex_hull
    assert contact_area(pyramid.vertices, pyramid.faces, (0, 0, 1)) == pytest.approx(1.0)
    assert contact_area(pyramid.vertices, pyramid.faces, (0, 0, -1)) == 0.0  # it would rest on its apex


def test_the_notice_names_the_override_and_needs_five_times_the_area():
    slab = trimesh.creation.box((10.0, 10.0, 10.0 / 4.5))  # z faces 100, sides 22.2: 4.5 times
    assert direction_notice(slab.vertices, slab.faces, (1, 0, 0)) is None
    thin = trimesh.creation.box((10.0, 10.0, 10.0 / 6))  # 6 times
    notice = direction_notice(thin.vertices, thin.faces, (1, 0, 0))
    assert notice is not None and "+z up would rest 100" in notice and "printer.direction=null" in notice
    assert override_for("+y") == "printer=y_up" and override_for("-x") == "'printer.direction=[-1,0,0]'"


def _cube(size: float, offset) -> trimesh.Trimesh:
    cube = trimesh.creation.box((size, size, size))
    cube.apply_translation(offset)
    return cube


def _five_tets(cube: trimesh.Trimesh):
    """The 5-tetrahedron split of a box: four corner tetrahedra (at corners 0, 3, 5, 6) and one inside."""
    from supportless.framework.rigging.volume import solid_from_elements

    lo, hi = cube.bounds
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    # Corner index = 4 x + 2 y + z; the inner tet joins the four corners with an odd number of 1 bits.
    tets = np.array([[0, 1, 2, 4], [3, 1, 2, 7], [5, 1, 4, 7], [6, 2, 4, 7], [1, 2, 4, 7]])
    return solid_from_elements(corners, tets)


def test_a_part_the_volume_lost_moves_with_the_weights_at_its_centre():
    from supportless.framework.rigging.small_parts import plan
    from supportless.framework.rigging.volume import interpolate_weights

    body, tooth = _cube(10.0, (0, 0, 5)), _cube(0.3, (5.5, 0, 5))  # the tooth has no tetrahedra
    surface = trimesh.util.concatenate([body, tooth])
    solid = _five_tets(body)
    carried = plan(surface.vertices, surface.faces, solid, 0.06, automatic_handles=False)
    assert len(carried.groups) == 1 and set(carried.groups[0]) == set(range(8, 16))
    assert "1 of the 2 separate parts" in carried.notice and "1 lost by the volume mesh" in carried.notice
    rng = np.random.default_rng(0)
    weights = rng.random((len(solid.vertices), 3))
    weights /= weights.sum(axis=1, keepdims=True)
    smooth = interpolate_weights(solid, weights, surface.vertices)
    moved = carried.carry(weights, smooth)
    centre = interpolate_weights(solid, weights, tooth.vertices.mean(axis=0, keepdims=True))[0]
    np.testing.assert_allclose(moved[8:], np.tile(centre, (8, 1)), atol=1e-12)
    np.testing.assert_array_equal(moved[:8], smooth[:8])  # the body keeps its own weights


def test_only_parts_much_smaller_than_the_largest_count_as_small():
    from supportless.framework.rigging.small_parts import plan
    from supportless.framework.geometry.solid import Solid

    # Two equal cubes, each with its own tetrahedra: neither is small, nothing is carried.
    cubes = [_cube(1.0, (3.0 * i, 0, 0.5)) for i in range(2)]
    surface = trimesh.util.concatenate(cubes)
    parts = [_five_tets(c) for c in cubes]
    vertices = np.vstack([p.vertices for p in parts])
    elements = np.vstack([parts[0].elements, parts[1].elements + len(parts[0].vertices)])
    from supportless.framework.rigging.volume import solid_from_elements

    solid = solid_from_elements(vertices, elements)
    assert plan(surface.vertices, surface.faces, solid, 0.5, automatic_handles=True).groups == ()
    # A 0.1 cube beside a 10 cube, with tetrahedra of its own: small (under one tet edge of 0.06 x
    # the diagonal and a quarter of the body); with automatic handles it is carried and its
    # tetrahedra dropped, with a handles file it is kept.
    body, tooth = _cube(10.0, (0, 0, 5)), _cube(0.1, (5.5, 0, 5))
    surface = trimesh.util.concatenate([body, tooth])
    a, b = _five_tets(body), _five_tets(tooth)
    solid = solid_from_elements(np.vstack([a.vertices, b.vertices]), np.vstack([a.elements, b.elements + 8]))
    automatic = plan(surface.vertices, surface.faces, solid, 0.06, automatic_handles=True)
    assert len(automatic.groups) == 1 and automatic.removed_elements == 5 and len(automatic.solid.elements) == 5
    assert isinstance(automatic.solid, Solid) and "1 less than one tet edge across" in automatic.notice
    from_file = plan(surface.vertices, surface.faces, solid, 0.06, automatic_handles=False)
    assert from_file.groups == () and from_file.solid is solid
