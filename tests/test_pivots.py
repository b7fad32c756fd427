"""Where the handles turn (framework/rigging/pivots.py): the skeleton graph, its roots, and the
transforms about the joints, against hand-built skeletons and hand-computed points."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from supportless.framework.rigging import skinning
from supportless.framework.problems.energy import DeformationBatch, EnergyContext, Printer
from supportless.framework.errors import ConfigError
from supportless.framework.rigging.handles import Handles
from supportless.framework.rigging.pivots import joint_parents, joint_pivots, rotation_centres, skeleton_graph
from supportless.framework.rigging.rig import Rig

from solids import box_union
from test_experiments import app_env, run_app  # noqa: F401  (app_env is a fixture)


def moved(point, T, handle: int, dim: int) -> np.ndarray:
    """Where handle ``handle``'s transform (stacked transposed, from skinning.transforms) takes ``point``."""
    block = T[handle * (dim + 1) : (handle + 1) * (dim + 1)]
    return np.append(np.asarray(point, float), 1.0) @ block


def chain(dim: int) -> Handles:
    """A root bone standing on the plate and a child bone leaving its top sideways:
    (0,0,0)-(0,0,1) and (0,0,1)-(1,0,1) in 3D, (0,0)-(0,1) and (0,1)-(1,1) in 2D.
    The child is listed first and runs tip -> joint, so neither order nor direction gives the answer away."""
    if dim == 3:
        return Handles(np.array([[1.0, 0, 1], [0, 0, 0]]), np.array([[0.0, 0, 1], [0, 0, 1]]))
    return Handles(np.array([[1.0, 1], [0, 0]]), np.array([[0.0, 1], [0, 1]]))


@pytest.mark.parametrize("dim", [3, 2])
def test_the_child_bone_turns_about_its_joint(dim):
    handles = chain(dim)
    up = np.eye(dim)[-1]
    joint, tip = handles.ends[0], handles.starts[0]
    pivots = rotation_centres(handles, up, "joint")
    np.testing.assert_array_equal(pivots[0], joint)
    np.testing.assert_array_equal(pivots[1], np.zeros(dim))  # the root bone: its end on the plate
    # A quarter turn of the child about z (the 2D angle is about z too).
    x = np.zeros(2 * skinning.dofs_per_handle(dim))
    x[skinning.dofs_per_handle(dim) - 1] = math.pi / 2
    T = skinning.transforms(x, pivots)[0]
    np.testing.assert_allclose(moved(joint, T, 0, dim), joint, atol=1e-15)
    # Hand-computed: the tip (1, 0, 1) turns a quarter about the vertical line through (0, 0, 1).
    np.testing.assert_allclose(moved(tip, T, 0, dim), [0.0, 1.0, 1.0] if dim == 3 else [0.0, 2.0], atol=1e-15)
    # About the centroid (0.5, 0, 1) instead, the joint moves: to (0.5, -0.5, 1).
    T = skinning.transforms(x, rotation_centres(handles, up, "centroid"))[0]
    np.testing.assert_allclose(moved(joint, T, 0, dim), [0.5, -0.5, 1.0] if dim == 3 else [0.5, 0.5], atol=1e-15)


def test_a_hand_built_skeleton_has_its_components_roots_and_joints():
    # Skeleton A, a Y on a stem: stem (0,0,1)-(0,0,2) is lowest; arms (0,0,2)-(-1,0,3), (1,0,3)-(0,0,2),
    # a forearm (-1,0,3)-(-2,0,4). Skeleton B, a lone bone (5,0,3)-(5,0,0.5). A point handle (9,9,9).
    starts = [[-1, 0, 3], [0, 0, 2], [9, 9, 9], [1, 0, 3], [5, 0, 3], [-2, 0, 4]]
    ends = [[0, 0, 2], [0, 0, 1], [9, 9, 9], [0, 0, 2], [5, 0, 0.5], [-1, 0, 3]]
    handles = Handles(np.array(starts, float), np.array(ends, float))
    skeleton = skeleton_graph(handles, [0, 0, 1])
    assert skeleton.bones.tolist() == [0, 1, 3, 4, 5]
    assert skeleton.component.tolist() == [0, 0, 0, 1, 0]
    assert len(skeleton.joints) == 7  # the five ends of A's four bones and B's two
    np.testing.assert_array_equal(skeleton.joints[skeleton.root_joints], [[0, 0, 1], [5, 0, 0.5]])
    assert skeleton.bones[skeleton.roots].tolist() == [1, 4]
    expected = [[0, 0, 2], [0, 0, 1], [9, 9, 9], [0, 0, 2], [5, 0, 0.5], [-1, 0, 3]]
    np.testing.assert_array_equal(joint_pivots(handles, [0, 0, 1]), expected)
    # Printed upside down, the highest bone of A is its root: the forearm's top (-2,0,4).
    flipped = [[-1, 0, 3], [0, 0, 2], [9, 9, 9], [0, 0, 2], [5, 0, 3], [-2, 0, 4]]
    np.testing.assert_array_equal(joint_pivots(handles, [0, 0, -1]), flipped)


def test_a_figure_on_two_feet_is_rooted_where_its_legs_meet():
    """A figure standing on two feet is rooted at the joint between them (the hips), not at one
    foot: each leg hangs from the hips, so no foot carries the whole body in a chain."""
    # Legs: feet (+-1,0,0) -> knees (+-1,0,1) -> hips (0,0,2); spine (0,0,2) -> (0,0,3); an arm (0,0,3) -> (1,0,3).
    starts = [[1, 0, 0], [1, 0, 1], [-1, 0, 0], [-1, 0, 1], [0, 0, 2], [0, 0, 3]]
    ends = [[1, 0, 1], [0, 0, 2], [-1, 0, 1], [0, 0, 2], [0, 0, 3], [1, 0, 3]]
    handles = Handles(np.array(starts, float), np.array(ends, float))
    skeleton = skeleton_graph(handles, [0, 0, 1])
    np.testing.assert_array_equal(skeleton.joints[skeleton.root_joints], [[0, 0, 2]])
    assert skeleton.bones[skeleton.roots].tolist() == [1]  # the lowest bone at the hips (ties: the first)
    # Every bone turns about its end nearer the hips: the thighs and the spine at the hips, the shins at the knees.
    expected = [[1, 0, 1], [0, 0, 2], [-1, 0, 1], [0, 0, 2], [0, 0, 2], [0, 0, 3]]
    np.testing.assert_array_equal(joint_pivots(handles, [0, 0, 1]), expected)
    parents, order = joint_parents(handles, [0, 0, 1])
    # The thighs and the spine hang from nothing; each shin from its own thigh, the arm from the spine.
    assert parents.tolist() == [1, -1, 3, -1, -1, 4]
    assert set(order[:3].tolist()) == {1, 3, 4}
    # One foot on the plate (the other lifted 10 % of the height): rooted at that foot, as before.
    lifted_starts = np.array(starts, float)
    lifted_starts[2, 2] = 0.3
    lifted = skeleton_graph(Handles(lifted_starts, np.array(ends, float)), [0, 0, 1])
    np.testing.assert_array_equal(lifted.joints[lifted.root_joints], [[1, 0, 0]])


def test_ends_within_the_tolerance_are_one_joint_and_farther_ones_are_not():
    near = Handles(np.array([[0.0, 0, 0], [0, 0, 1 + 1e-9]]), np.array([[0.0, 0, 1], [1, 0, 1]]))
    assert len(skeleton_graph(near, [0, 0, 1]).roots) == 1
    np.testing.assert_allclose(joint_pivots(near, [0, 0, 1])[1], [0, 0, 1 + 1e-9])
    far = Handles(np.array([[0.0, 0, 0], [0, 0, 1.001]]), np.array([[0.0, 0, 1], [1, 0, 1.001]]))
    assert len(skeleton_graph(far, [0, 0, 1]).roots) == 2
    # Alone, the horizontal bone is its own root: both ends are equally low, so its start.
    np.testing.assert_array_equal(joint_pivots(far, [0, 0, 1])[1], [0, 0, 1.001])


def test_a_loop_pivots_each_bone_about_its_end_nearer_the_root_or_the_lower_one():
    # A triangle standing on its corner r: the bone opposite r is one bone from r at either end,
    # so it turns about its lower end a.
    r, a, b = [0.0, 0, 0], [1.0, 0, 1], [-1.0, 0, 2]
    starts, ends = np.array([a, r, b]), np.array([r, b, a])
    np.testing.assert_array_equal(joint_pivots(Handles(starts, ends), [0, 0, 1]), [r, r, a])


def test_point_handles_and_centroids_are_unchanged():
    points = Handles.from_points(np.array([[0.0, 0, 0], [1, 2, 3]]))
    np.testing.assert_array_equal(rotation_centres(points, [0, 0, 1], "joint"), points.starts)
    bones = chain(3)
    np.testing.assert_array_equal(rotation_centres(bones, [0, 0, 1], "centroid"), bones.centroids)
    with pytest.raises(ConfigError, match="handles.pivot = 'elbow' is not a pivot choice"):
        rotation_centres(bones, [0, 0, 1], "elbow")
    with pytest.raises(ConfigError, match="use one of centroid, joint"):
        EnergyContext(Rig(box_union([((0, 0, 0), (1, 1, 1))]), bones, np.full((8, 2), 0.5)), Printer((0, 0, 1)), "elbow")


def test_each_bone_hangs_from_the_bone_on_its_root_side():
    # The Y on a stem of the test above: the stem is A's root, both arms hang from it, the
    # forearm from the first arm; B's lone bone and the point handle hang from nothing.
    starts = [[-1, 0, 3], [0, 0, 2], [9, 9, 9], [1, 0, 3], [5, 0, 3], [-2, 0, 4]]
    ends = [[0, 0, 2], [0, 0, 1], [9, 9, 9], [0, 0, 2], [5, 0, 0.5], [-1, 0, 3]]
    handles = Handles(np.array(starts, float), np.array(ends, float))
    parents, order = joint_parents(handles, [0, 0, 1])
    assert parents.tolist() == [1, -1, -1, 1, -1, 0]
    assert sorted(order.tolist()) == list(range(6))
    position = {h: i for i, h in enumerate(order.tolist())}
    assert all(position[p] < position[j] for j, p in enumerate(parents.tolist()) if p >= 0)


def test_a_flat_loop_of_two_bones_gets_no_cycle_of_parents():
    # A stem (0,0,0)-(0,0,1), two arms up to A = (1,0,2) and B = (-1,0,2), and two bones A->B
    # and B->A listed first: A and B are as far from the root and as high, so each loop bone
    # turns about its start and, by bone order, would hang from the other.
    A, B, J = [1, 0, 2], [-1, 0, 2], [0, 0, 1]
    starts = [A, B, [0, 0, 0], J, J]
    ends = [B, A, J, A, B]
    handles = Handles(np.array(starts, float), np.array(ends, float))
    parents, order = joint_parents(handles, [0, 0, 1])
    assert parents[2] == -1 and parents[3] == 2 and parents[4] == 2
    assert -1 in parents[:2].tolist()  # the loop is cut once
    position = {h: i for i, h in enumerate(order.tolist())}
    for j in range(5):  # every walk up ends at a root, each parent placed before its child
        seen = 0
        while parents[j] >= 0 and seen < 5:
            assert position[parents[j]] < position[j]
            j, seen = parents[j], seen + 1
        assert parents[j] == -1


@pytest.mark.parametrize("dim", [3, 2])
def test_a_chain_carries_the_child_with_its_parent(dim):
    """pivot=chain: the root bone's quarter turn about its plate end carries the child bone, whose own
    quarter turn about its (moved) joint then adds to it; every point hand-computed."""
    handles = chain(dim)  # child (tip (1,0,1) -> joint (0,0,1)) first, the root (0,0,0)-(0,0,1) second
    up = np.eye(dim)[-1]
    per = skinning.dofs_per_handle(dim)
    pivots = rotation_centres(handles, up, "chain")
    links = joint_parents(handles, up)
    assert links[0].tolist() == [1, -1]
    x = np.zeros(2 * per)
    if dim == 3:
        x[per + 3] = math.pi / 2  # the root turns a quarter about x (through the origin)
        T = skinning.transforms(x, pivots, links)[0]
        # (0,0,1) -> (0,-1,0) and (1,0,1) -> (1,-1,0): the child goes along, rigidly.
        np.testing.assert_allclose(moved([0, 0, 1], T, 1, dim), [0, -1, 0], atol=1e-15)
        np.testing.assert_allclose(moved([0, 0, 1], T, 0, dim), [0, -1, 0], atol=1e-15)
        np.testing.assert_allclose(moved([1, 0, 1], T, 0, dim), [1, -1, 0], atol=1e-15)
        x[per - 1] = math.pi / 2  # and the child turns a quarter about z, about its own joint
        T = skinning.transforms(x, pivots, links)[0]
        # The child's own turn takes its tip (1,0,1) to (0,1,1), the root's quarter about x then to (0,-1,1).
        np.testing.assert_allclose(moved([1, 0, 1], T, 0, dim), [0, -1, 1], atol=1e-15)
        np.testing.assert_allclose(moved([0, 0, 1], T, 0, dim), [0, -1, 0], atol=1e-15)  # the joint stays on the root's top
        # Without the chain, the child ignores its parent's turn.
        T = skinning.transforms(x, pivots)[0]
        np.testing.assert_allclose(moved([1, 0, 1], T, 0, dim), [0, 1, 1], atol=1e-15)
    else:
        x[per + 2] = math.pi / 2  # the root turns a quarter about its plate end (0,0)
        x[per - 1] = math.pi / 2  # and the child a quarter about its joint (0,1)
        T = skinning.transforms(x, pivots, links)[0]
        # Child alone: tip (1,1) -> (0,2); then the root's turn: (0,2) -> (-2,0), joint (0,1) -> (-1,0).
        np.testing.assert_allclose(moved([1, 1], T, 0, dim), [-2, 0], atol=1e-15)
        np.testing.assert_allclose(moved([0, 1], T, 0, dim), [-1, 0], atol=1e-15)


def test_a_batch_skins_about_the_context_pivots():
    """DeformationBatch (the energies' and limits' skinning) reads the context's pivots: a vertex
    wholly owned by the child bone, at the child's tip, lands where the hand computation says."""
    solid = box_union([((0, 0, 0), (1, 1, 1))])
    handles = chain(3)
    weights = np.zeros((len(solid.vertices), 2))
    weights[:, 0] = 1.0  # every vertex follows the child
    rig = Rig(solid, handles, weights)
    x = np.zeros((1, 12))
    x[0, 5] = math.pi / 2
    for pivot, centre in (("joint", [0, 0, 1]), ("centroid", [0.5, 0, 1])):
        context = EnergyContext(rig, Printer((0.0, 0.0, 1.0)), pivot)
        deformed = DeformationBatch(context, x).volume_vertices[0]
        # A quarter turn about z through `centre`: (x, y) -> (cx - (y - cy), cy + (x - cx)).
        c = np.array(centre, float)
        v = solid.vertices
        expected = np.stack([c[0] - (v[:, 1] - c[1]), c[1] + (v[:, 0] - c[0]), v[:, 2]], axis=1)
        np.testing.assert_allclose(deformed, expected, atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("pivot", ["joint", "chain"])
def test_the_app_turns_bones_about_their_joints(tmp_path, app_env, monkeypatch, pivot):
    """``supportless run handles.pivot=joint`` (or ``chain``) writes the surface that the joint pivots
    (and, for chain, the parent's turn) give, not the centroids'."""
    from supportless.framework.problems.pipeline import HandleSpec, build_problem, prepare
    from supportless.framework.rigging.volume import VolumeOptions

    rig = tmp_path / "rig.tgf"
    rig.write_text("1 6 0 3\n2 6 0 36\n3 41 0 36\n#\n1 2\n2 3\n")  # the cantilever's column and its arm, one joint
    out = tmp_path / "run"
    done = run_app(
        [
            "run", "mesh=cantilever", "mode=deform", "handles=file", f"handles.path={rig}", f"handles.pivot={pivot}", "budget=60",
            "volume.edge_length=0.1", "output.metrics_resolution=64", "select.slicer_top_k=0", "output.renders=false",
            "limits.hausdorff=null", "limits.stretch=null", f"hydra.run.dir={out}",
        ],
        app_env,
        tmp_path,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads((out / "result.json").read_text())
    assert result["config"]["handles"]["pivot"] == pivot
    x = np.array(result["x"])
    assert np.abs(x).max() > 1e-3  # a deformation, so the pivots matter
    lines = (out / "deformed.obj").read_text().splitlines()
    written = np.array([[float(v) for v in line.split()[1:]] for line in lines if line.startswith("v ")])
    monkeypatch.setenv("SUPPORTLESS_CACHE_DIR", app_env["SUPPORTLESS_CACHE_DIR"])  # the run's weights
    prepared = prepare("builtin:cantilever", handles=HandleSpec(str(rig)), volume=VolumeOptions(edge_length=0.1))
    np.testing.assert_array_equal(rotation_centres(prepared.rig.handles, [0, 0, 1], "joint"), [[6, 0, 3], [6, 0, 36]])
    about_joints = build_problem(prepared, pivot=pivot).deform(x)[0]
    np.testing.assert_allclose(written, about_joints, atol=1e-9)
    for other in {"centroid", "joint", "chain"} - {pivot}:
        # mm: the other choices would have written another shape
        assert np.abs(written - build_problem(prepared, pivot=other).deform(x)[0]).max() > 0.1
