"""Automatic skeletons (handles=skeleton), checked against what is known of the shapes.

The figure's limbs are the boxes of framework/shapes.py (written out here, not
read from the code), a cylinder's skeleton is its axis, and "inside" is
checked by trimesh's winding-number containment of the input surface, a
second library beside the volume mesh's point location the code uses.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from supportless.framework.cache import Cache
from supportless.framework.handles import Handles, read_handles
from supportless.framework.pipeline import HandleSpec, build_solid, choose_handles, load_input, prepare
from supportless.framework.skeleton import joint_chains, skeleton_handles
from supportless.framework.volume import VolumeOptions, solid_from_elements, tetrahedralize

# framework/shapes.py's figure: (x, y, z) ranges of its boxes.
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


@pytest.fixture(scope="module")
def figure(tmp_path_factory):
    mesh, _, builtin = load_input("builtin:figure")
    solid, key = build_solid(mesh, VolumeOptions(), Cache(tmp_path_factory.mktemp("cache")), builtin=builtin)
    return mesh, solid, skeleton_handles(solid, 12)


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
    # The branch point (chest) joins the five limbs' chains.
    assert counts.max() >= 5


def test_the_skeleton_passes_the_handle_checks_and_solves(figure):
    from supportless.framework.weights import bbw_weights, handle_vertices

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
