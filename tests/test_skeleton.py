"""Automatic skeletons (handles=skeleton), checked against what is known of the shapes.

The figure's limbs are the boxes of framework/meshes/shapes.py (written out here, not
read from the code), a cylinder's skeleton is its axis, and "inside" is
checked by trimesh's winding-number containment of the input surface, a
second library beside the volume mesh's point location the code uses (and,
for an open scan, by libigl's exact winding number of the full-resolution
surface, not the fast approximation of the decimated one the code uses).
Both entry points are checked: the skeleton of a volume mesh
(``skeleton_handles``) and of the input surface (``surface_skeleton_handles``,
issue 27: the same for every fTetWild draw of the surface).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from conftest import shared_mesh

from supportless.framework.plumbing.cache import Cache
from supportless.framework.rigging.handles import Handles, read_handles
from supportless.framework.problems.pipeline import HandleSpec, build_solid, choose_handles, load_input, prepare
from supportless.framework.rigging.skeleton import joint_chains, repaired_for, skeleton_handles, surface_skeleton_handles
from supportless.framework.rigging.volume import VolumeOptions, solid_from_elements, tetrahedralize

# framework/meshes/shapes.py's figure: (x, y, z) ranges of its boxes.
TORSO = ((-10.0, 10.0), (-6.0, 6.0), (24.0, 50.0))
LIMBS = {
    "left leg": ((-8.0, -2.0), (-4.0, 4.0), (0.0, 24.0)),
    "right leg": ((2.0, 8.0), (-4.0, 4.0), (0.0, 24.0)),
    "head": ((-6.0, 6.0), (-6.0, 6.0), (50.0, 60.0)),
    "left arm": ((-30.0, -10.0), (-4.0, 4.0), (40.0, 46.0)),
    "right arm": ((10.0, 30.0), (-4.0, 4.0), (40.0, 46.0)),
}


def _in_box(points, box) -> np.ndarray:
    return np.all([(points[:, c] >= lo) & (points[:, c] <= hi) for c, (lo, hi) in enumerate(box)], axis=0)


def _samples(handles: Handles, count: int = 33) -> np.ndarray:
    t = np.linspace(0.0, 1.0, count)[None, :, None]
    return handles.starts[:, None] * (1 - t) + handles.ends[:, None] * t  # (m, count, 3)


@pytest.fixture(scope="module", params=["volume mesh", "surface"])
def figure(tmp_path_factory, request):
    """The figure's skeleton from its (grid) volume mesh, or from its surface fitted to that volume mesh."""
    mesh, _, builtin = load_input("builtin:figure")
    solid, key = build_solid(mesh, VolumeOptions(), Cache(tmp_path_factory.mktemp("cache")), builtin=builtin)
    if request.param == "volume mesh":
        return mesh, solid, skeleton_handles(solid, 12)
    handles = surface_skeleton_handles(mesh.vertices, mesh.faces, 12, VolumeOptions().edge_length * mesh.diagonal)
    assert repaired_for(solid, handles) is handles  # nothing to fit on the figure's grid
    return mesh, solid, handles


def test_the_figure_has_a_bone_in_each_limb(figure):
    mesh, _, handles = figure
    assert handles.is_bone.all()
    samples = _samples(handles)
    for name, box in LIMBS.items():
        if "head" in name:
            # The head is short: a bone reaches into it from the chest.
            reaching = [_in_box(s, box).any() and _in_box(s, TORSO).any() for s in samples]
            tip_in_head = [_in_box(np.array([a, b]), box).any() for a, b in zip(handles.starts, handles.ends)]
            assert any(np.array(reaching) & np.array(tip_in_head)), name
        else:
            # A bone lies wholly in the limb, along it.
            wholly = [j for j, s in enumerate(samples) if _in_box(s, box).all()]
            assert wholly, f"no bone in the {name}"
            long_axis = np.argmax([hi - lo for lo, hi in box])
            j = max(wholly, key=lambda j: np.linalg.norm(handles.ends[j] - handles.starts[j]))
            direction = (handles.ends[j] - handles.starts[j]) / np.linalg.norm(handles.ends[j] - handles.starts[j])
            assert abs(direction[long_axis]) > 0.9, f"the {name}'s bone is not along it"
    # About the count asked for, and the figure's 12 bones fit in its 5 limbs and torso.
    assert 10 <= len(handles) <= 16


def test_skeleton_bones_are_inside_by_winding_number(figure):
    mesh, _, handles = figure
    surface = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    assert surface.is_watertight
    points = _samples(handles).reshape(-1, 3)
    # Joints on a limb's axis lie strictly inside: contains (a ray-parity test over the
    # closed surface) and the distance to the surface both agree.
    assert surface.contains(points).all()
    assert (trimesh.proximity.signed_distance(surface, points) > 0).all()


def test_joints_are_shared_exactly(figure):
    _, _, handles = figure
    ends = np.vstack([handles.starts, handles.ends])
    unique, counts = np.unique(ends, axis=0, return_counts=True)
    # A tree of m bones in one piece has m + 1 distinct joints: every bone end
    # that meets another bone meets it at bit-identical coordinates.
    assert len(unique) == len(handles) + 1
    # The five limbs' chains end in five leaves and meet at branch points
    # (one chest joint for the volume mesh's skeleton; chest and pelvis for the surface's).
    assert (counts == 1).sum() == 5
    assert counts.max() >= 4


def test_the_skeleton_passes_the_handle_checks_and_solves(figure):
    from supportless.framework.rigging.weights import bbw_weights, handle_vertices

    _, solid, handles = figure
    owned = handle_vertices(solid, handles)
    holders = np.bincount(np.concatenate(owned), minlength=len(solid.vertices))
    assert all((holders[ids] == 1).any() for ids in owned)
    W = bbw_weights(solid, handles)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)


def _cylinder_solid(tmp_path):
    surface = trimesh.creation.cylinder(radius=5.0, height=60.0, sections=32)  # axis z, centred at 0
    solid = tetrahedralize(np.asarray(surface.vertices), np.asarray(surface.faces), VolumeOptions())
    return solid_from_elements(solid.vertices, solid.elements)


def test_a_cylinder_is_one_chain_along_its_axis(tmp_path):
    solid = _cylinder_solid(tmp_path)
    handles = skeleton_handles(solid, 6)
    ends = np.vstack([handles.starts, handles.ends])
    unique, index = np.unique(ends, axis=0, return_inverse=True)
    index = index.ravel()
    edges = np.stack([index[: len(handles)], index[len(handles) :]], axis=1)
    degree = np.bincount(edges.ravel(), minlength=len(unique))
    assert degree.max() <= 2 and (degree == 1).sum() == 2, "not one chain"
    assert len(joint_chains(len(unique), edges)) == 1
    # Along the axis: near it, and spanning most of the height.
    radial = np.linalg.norm(ends[:, :2], axis=1)
    assert radial.max() < 2.0
    assert unique[:, 2].max() - unique[:, 2].min() > 30.0
    for s, e in zip(handles.starts, handles.ends):
        direction = (e - s) / np.linalg.norm(e - s)
        assert abs(direction[2]) > 0.9
    assert 4 <= len(handles) <= 8


def test_the_skeleton_is_deterministic_and_cached(tmp_path):
    mesh, defaults, builtin = load_input("builtin:figure")
    cache = Cache(tmp_path / "cache")
    solid, key = build_solid(mesh, VolumeOptions(), cache, builtin=builtin)
    first = choose_handles(HandleSpec("skeleton", 12), solid, defaults, cache, key)
    assert cache.misses >= 1 and list((tmp_path / "cache").glob("skeleton-*.npz"))
    hits = cache.hits
    again = choose_handles(HandleSpec("skeleton", 12), solid, defaults, cache, key)
    assert cache.hits == hits + 1
    fresh = skeleton_handles(solid, 12)  # computed again, without the cache
    for other in (again, fresh):
        np.testing.assert_array_equal(other.starts, first.starts)
        np.testing.assert_array_equal(other.ends, first.ends)


def test_handles_skeleton_runs_and_its_handles_json_reloads_with_handles_file(tmp_path):
    script = Path(sys.executable).with_name("supportless")
    command = [str(script)] if script.exists() else [sys.executable, "-m", "supportless.experiments.cli"]
    env = {**os.environ, "SUPPORTLESS_CACHE_DIR": str(tmp_path / "cache")}
    common = ["budget=30", "output.renders=false", "select.slicer_top_k=0"]
    first = subprocess.run(
        [*command, "run", "mesh=figure", "handles=skeleton", *common, f"hydra.run.dir={tmp_path / 'a'}"],
        capture_output=True, text=True, env=env, timeout=600,
    )
    assert first.returncode == 0, first.stderr[-2000:]
    written = read_handles(tmp_path / "a" / "handles.json", 3)
    assert written.is_bone.all() and len(written) >= 10
    second = subprocess.run(
        [*command, "run", "mesh=figure", "handles=file", f"handles.path={tmp_path / 'a' / 'handles.json'}", *common,
         f"hydra.run.dir={tmp_path / 'b'}"],
        capture_output=True, text=True, env=env, timeout=600,
    )
    assert second.returncode == 0, second.stderr[-2000:]
    again = read_handles(tmp_path / "b" / "handles.json", 3)
    np.testing.assert_array_equal(again.starts, written.starts)
    np.testing.assert_array_equal(again.ends, written.ends)
    # The same handles give the same prepared rig as the skeleton run.
    direct = prepare("builtin:figure", handles=HandleSpec(str(tmp_path / "a" / "handles.json")), cache=Cache(tmp_path / "cache"))
    np.testing.assert_array_equal(direct.rig.handles.starts, written.starts)


# ---------------------------------------------------------------- the input surface's skeleton (issue 27)

def _cylinder_surface():
    surface = trimesh.creation.cylinder(radius=5.0, height=60.0, sections=32)  # axis z, centred at 0
    return np.asarray(surface.vertices, dtype=float), np.asarray(surface.faces, dtype=np.int64)


def _same(a: Handles, b: Handles) -> bool:
    return np.array_equal(a.starts, b.starts) and np.array_equal(a.ends, b.ends)


def test_the_surface_skeleton_is_identical_for_two_volume_meshes_of_the_same_surface():
    vertices, faces = _cylinder_surface()
    options = VolumeOptions()
    first, second = tetrahedralize(vertices, faces, options), tetrahedralize(vertices, faces, options)
    # fTetWild draws a different volume mesh each time ...
    assert first.vertices.shape != second.vertices.shape or not np.array_equal(first.vertices, second.vertices)
    # ... so the volume mesh's skeleton differs (issue 27) ...
    assert not _same(skeleton_handles(first, 6), skeleton_handles(second, 6))
    # ... and the surface's, fitted to each (as the pipeline does), is bit for bit the same.
    spacing = options.edge_length * float(np.linalg.norm(vertices.max(0) - vertices.min(0)))
    on_first = repaired_for(first, surface_skeleton_handles(vertices, faces, 6, spacing))
    on_second = repaired_for(second, surface_skeleton_handles(vertices, faces, 6, spacing))
    np.testing.assert_array_equal(on_first.starts, on_second.starts)
    np.testing.assert_array_equal(on_first.ends, on_second.ends)
    assert 4 <= len(on_first) <= 8 and on_first.is_bone.all()
    # Along the axis, inside the cylinder, through both volume meshes' handle checks.
    ends = np.vstack([on_first.starts, on_first.ends])
    assert np.linalg.norm(ends[:, :2], axis=1).max() < 2.0 and np.ptp(ends[:, 2]) > 30.0
    from supportless.framework.rigging.weights import handle_vertices

    for solid in (first, second):
        handle_vertices(solid, on_first)


def test_the_surface_skeleton_is_the_same_in_a_fresh_process():
    mesh, _, _ = load_input("builtin:figure")
    spacing = VolumeOptions().edge_length * mesh.diagonal
    here = surface_skeleton_handles(mesh.vertices, mesh.faces, 12, spacing)
    code = (
        "import sys, numpy as np\n"
        "from supportless.framework.problems.pipeline import load_input\n"
        "from supportless.framework.rigging.skeleton import surface_skeleton_handles\n"
        "mesh, _, _ = load_input('builtin:figure')\n"
        f"h = surface_skeleton_handles(mesh.vertices, mesh.faces, 12, {spacing!r})\n"
        "np.save(sys.stdout.buffer, np.stack([h.starts, h.ends]))\n"
    )
    import io

    out = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=300, check=True).stdout
    there = np.load(io.BytesIO(out))
    np.testing.assert_array_equal(there[0], here.starts)
    np.testing.assert_array_equal(there[1], here.ends)


def test_an_open_scan_gets_a_surface_skeleton_inside_it():
    import igl

    mesh, _, _ = load_input(str(shared_mesh("stanford-bunny.obj")))
    assert not trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).is_watertight  # holes in the base
    handles = surface_skeleton_handles(mesh.vertices, mesh.faces, 12, VolumeOptions().edge_length * mesh.diagonal)
    assert handles.is_bone.all() and 8 <= len(handles) <= 16
    # One tree, joints shared exactly.
    assert len(np.unique(np.vstack([handles.starts, handles.ends]), axis=0)) == len(handles) + 1
    # Inside by the exact winding number of the full 69k-facet scan.
    points = _samples(handles, 9).reshape(-1, 3)
    winding = igl.winding_number(np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int64), points)
    assert (winding > 0.5).all()
    # The ears (above y = 0.15 in the scan's frame) have bones of their own.
    assert (np.maximum(handles.starts[:, 1], handles.ends[:, 1]) > 0.15).sum() >= 2


def test_repaired_for_returns_the_same_handles_when_the_checks_pass(figure):
    _, solid, handles = figure
    assert repaired_for(solid, handles) is handles


@pytest.fixture(scope="module")
def figure_solid(tmp_path_factory):
    mesh, _, builtin = load_input("builtin:figure")
    return build_solid(mesh, VolumeOptions(), Cache(tmp_path_factory.mktemp("cache")), builtin=builtin)[0]


def test_repaired_for_fits_a_skeleton_the_handle_checks_refuse(figure_solid):
    """A bone end outside, a bone inside another (no vertex of its own), a point handle
    outside and a second part without a handle: all fixed, and the weights solve."""
    from supportless.framework.errors import HandleError
    from supportless.framework.rigging.weights import bbw_weights, handle_vertices

    solid = figure_solid
    shift = np.array([100.0, 0.0, 0.0])
    two = solid_from_elements(np.vstack([solid.vertices, solid.vertices + shift]), np.vstack([solid.elements, solid.elements + len(solid.vertices)]))
    joints = np.array([[-26.0, 0.0, 43.0], [-12.0, 0.0, 43.0], [0.0, 0.0, 40.0], [0.0, 0.0, 28.0], [-5.0, 0.0, -3.0], [0.0, 0.0, 34.0]])
    # hand-shoulder, shoulder-chest, chest-pelvis, pelvis-(below the foot: outside), chest-(mid torso: inside chest-pelvis)
    pairs = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [2, 5]])
    handles = Handles(np.vstack([joints[pairs[:, 0]], [[0.0, 0.0, 200.0]]]), np.vstack([joints[pairs[:, 1]], [[0.0, 0.0, 200.0]]]))
    with pytest.raises(HandleError):
        handle_vertices(two, handles)
    fitted = repaired_for(two, handles)
    handle_vertices(two, fitted)
    W = bbw_weights(two, fitted)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)
    bones, points = fitted.is_bone, ~fitted.is_bone
    assert bones.sum() == 4  # the bone inside another merged with or dropped for its neighbour
    assert points.sum() == 1 and fitted.starts[points][0, 0] > 50.0  # the second figure's handle
    # The untouched bones keep their exact coordinates.
    np.testing.assert_array_equal(fitted.starts[0], joints[0])
    np.testing.assert_array_equal(fitted.ends[0], joints[1])
