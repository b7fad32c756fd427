"""Skeletons as handles: bones that share joints load at the default volume resolution.

The split of the vertices that several bones claim is checked against a
brute-force reference (distance to each segment by dense sampling, one vertex
and one bone at a time), not against the closed form the code uses.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from supportless.framework.plumbing.cache import Cache
from supportless.framework.errors import HandleError
from supportless.framework.rigging.handles import Handles, read_handles, write_handles
from supportless.framework.problems.pipeline import HandleSpec, build_solid, load_input
from supportless.framework.rigging.volume import VolumeOptions
from supportless.framework.rigging.weights import bbw_weights, handle_vertices

# The built-in figure (framework/meshes/shapes.py): torso x -10..10, y -6..6, z 24..50;
# left arm x -30..-10, z 40..46; left leg x -8..-2, z 0..24.
CHAIN = [  # hand -> shoulder -> chest -> pelvis: three bones, two joints
    [[-26.0, 0.0, 43.0], [-12.0, 0.0, 43.0]],
    [[-12.0, 0.0, 43.0], [0.0, 0.0, 40.0]],
    [[0.0, 0.0, 40.0], [0.0, 0.0, 28.0]],
]
NARROW_V = [  # two bones leaving one joint 11 degrees apart in the left arm, like a bunny's ears
    [[-4.0, 0.0, 43.0], [-27.0, 0.0, 41.0]],
    [[-4.0, 0.0, 43.0], [-27.0, 0.0, 45.5]],
]


@pytest.fixture(scope="module")
def figure_solid(tmp_path_factory):
    mesh, _, builtin = load_input("builtin:figure")
    solid, _ = build_solid(mesh, VolumeOptions(), Cache(tmp_path_factory.mktemp("cache")), builtin=builtin)
    return solid


def _bones(pairs) -> Handles:
    pairs = np.asarray(pairs, dtype=float)
    return Handles(pairs[:, 0].copy(), pairs[:, 1].copy())


def _brute_force_distance(point, start, end, samples=20001) -> float:
    along = start + np.linspace(0.0, 1.0, samples)[:, None] * (end - start)
    return float(np.min(np.linalg.norm(along - point, axis=1)))


@pytest.mark.parametrize("pairs", [CHAIN, NARROW_V], ids=["three-bone chain", "narrow V"])
def test_skeletons_load_at_the_default_resolution(figure_solid, pairs):
    handles = _bones(pairs)
    owned = handle_vertices(figure_solid, handles)
    V = figure_solid.vertices
    holders = np.bincount(np.concatenate(owned), minlength=len(V))
    spacing = np.linalg.norm(np.diff(V[figure_solid.elements[:, :2]], axis=1), axis=2).mean()
    for j, ids in enumerate(owned):
        assert (holders[ids] == 1).any(), f"bone {j} owns no vertex alone"
        for v in ids:
            # The owner is a nearest bone (to the sampling's resolution).
            mine = _brute_force_distance(V[v], handles.starts[j], handles.ends[j])
            others = [_brute_force_distance(V[v], handles.starts[k], handles.ends[k]) for k in range(len(handles)) if k != j]
            assert mine <= min(others) + 1e-3 * spacing
    W = bbw_weights(figure_solid, handles)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)
    assert W.min() >= 0.0
    for j, ids in enumerate(owned):
        np.testing.assert_allclose(W[ids, j], 1.0 / holders[ids])


def test_the_narrow_v_shares_only_vertices_equally_near_both_bones(figure_solid):
    handles = _bones(NARROW_V)
    left, right = handle_vertices(figure_solid, handles)
    shared = np.intersect1d(left, right)
    V = figure_solid.vertices
    for v in shared:
        a = _brute_force_distance(V[v], handles.starts[0], handles.ends[0])
        b = _brute_force_distance(V[v], handles.starts[1], handles.ends[1])
        assert abs(a - b) < 1e-3
    # Both bones' samples snap to the arm's middle row of vertices (z = 43) far from the
    # joint: the refusal "closer than the volume mesh resolution" before the split by distance.
    assert len(left) > len(shared) and len(right) > len(shared)


def test_two_point_handles_on_one_vertex_are_refused_with_a_fix(figure_solid):
    import re

    V = figure_solid.vertices
    vertex = V[np.argmin(np.linalg.norm(V - [0.0, 0.0, 40.0], axis=1))]
    nudge = np.array([0.01, 0.01, 0.01])
    with pytest.raises(HandleError, match=r"handles 0 and 1 are closer than the volume mesh resolution .*Fix: remove one of them, move them apart \(at least") as err:
        handle_vertices(figure_solid, Handles.from_points([vertex + nudge, vertex - nudge]))
    # The fix works: moved apart by the distance it names (along the torso), they load.
    apart = float(re.search(r"move them apart \(at least ([0-9.]+)\)", str(err.value)).group(1))
    handle_vertices(figure_solid, Handles.from_points([vertex, vertex - [0.0, 0.0, 1.01 * apart]]))


def test_a_point_handle_on_a_bone_is_refused(figure_solid):
    handles = Handles(np.array([[0.0, 0.0, 30.0], [0.0, 0.0, 35.0]]), np.array([[0.0, 0.0, 45.0], [0.0, 0.0, 35.0]]))
    with pytest.raises(HandleError, match="handles 0 and 1 are closer than the volume mesh resolution"):
        handle_vertices(figure_solid, handles)


@pytest.mark.parametrize("flip", [False, True])
def test_identical_bones_are_refused(figure_solid, flip):
    a, b = [0.0, 0.0, 30.0], [0.0, 0.0, 45.0]
    handles = Handles(np.array([a, b if flip else a]), np.array([b, a if flip else b]))
    with pytest.raises(HandleError, match=r"handles 0 and 1 are the same bone.*Fix: remove one of them"):
        handle_vertices(figure_solid, handles)


def test_a_bone_inside_another_keeps_no_vertex_and_is_refused(figure_solid):
    # Collinear from one joint: every vertex of the short bone is as near the long one.
    handles = _bones([[[0.0, 0.0, 28.0], [0.0, 0.0, 48.0]], [[0.0, 0.0, 28.0], [0.0, 0.0, 38.0]]])
    with pytest.raises(HandleError, match=r"handle 1 keeps no volume-mesh vertex of its own: handle\(s\) 0 "):
        handle_vertices(figure_solid, handles)


@pytest.mark.parametrize("suffix", [".json", ".tgf"])
def test_joint_sharing_round_trips_through_handle_files(tmp_path, suffix):
    handles = _bones(CHAIN + [[[0.0, 0.0, 28.0], [-5.0, 0.0, 3.0]], [[0.0, 0.0, 28.0], [5.0, 0.0, 3.0]]])
    path = tmp_path / f"skeleton{suffix}"
    write_handles(path, handles)
    back = read_handles(path, 3)
    np.testing.assert_array_equal(back.starts, handles.starts)
    np.testing.assert_array_equal(back.ends, handles.ends)
    # A joint is still one coordinate triple shared bit for bit (one vertex line in a .tgf).
    assert np.array_equal(back.ends[0], back.starts[1]) and np.array_equal(back.ends[1], back.starts[2])
    if suffix == ".tgf":
        vertex_lines = path.read_text().split("#")[0].strip().splitlines()
        assert len(vertex_lines) == 6  # hand, shoulder, chest, pelvis, two feet


def test_a_skeleton_file_runs_through_the_console_script(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    rig = tmp_path / "rig.json"
    rig.write_text(json.dumps({"handles": [{"bone": b} for b in CHAIN]}))
    script = Path(sys.executable).parent / "supportless"
    out = tmp_path / "run"
    env = {**os.environ, "SUPPORTLESS_CACHE_DIR": str(tmp_path / "cache")}
    result = subprocess.run(
        [str(script), "run", "mesh=figure", "handles=file", f"handles.path={rig}", "budget=60",
         "output.renders=false", "select.slicer_top_k=0", f"hydra.run.dir={out}"],
        capture_output=True, text=True, env=env, timeout=600,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    written = read_handles(out / "handles.json", 3)
    np.testing.assert_array_equal(written.starts, _bones(CHAIN).starts)
    np.testing.assert_array_equal(written.ends, _bones(CHAIN).ends)
