"""Centres of rotation of the handles: each bone's joint, or each handle's centroid.

The skinning transform of handle j rotates about its pivot c_j
(:func:`framework.rigging.skinning.transforms`). Two choices (``handles.pivot``):

``centroid``
    The point, or the bone's midpoint (:attr:`Handles.centroids`): the seed's
    choice, and the default.
``joint``
    A bone turns about the joint it hangs from, as a limb turns at its
    shoulder. The bones form a skeleton graph: joints are bone ends, and two
    bones are connected where they share an end (within
    ``JOINT_TOLERANCE`` times the handles' bounding-box diagonal; a skeleton
    written by the skeleton builder or read from one ``.tgf`` vertex shares
    the exact coordinates). Each connected component (there may be several
    skeletons) has a root: the bone nearest the plate, i.e. the bone whose
    lower end is lowest along the print direction (ties: the first such bone).
    Its root joint is that lower end (ties: the bone's start). A skeleton that
    rests on several ends (a figure on two feet: leaf joints within 3 % of its
    height of its lowest) is rooted where it rests as a whole instead: at the
    joint whose farthest resting end is the fewest bones away (where the legs
    meet), its lowest bone there being the root bone, so no one foot carries
    the whole body and a leg hangs from the hips as a person's does. Every bone of
    the component pivots about its end nearer the root joint, counted in
    bones along the skeleton (breadth-first search); the root bone itself
    therefore pivots about the root joint, the end nearest the plate, so
    turning it keeps its contact with the plate. Where both ends are equally
    far (a skeleton with a loop) the lower end is the pivot (ties: the
    start). Point handles are their own pivot.
``chain``
    As ``joint``, and each bone also carries the turn of the bone it hangs
    from (forward kinematics): bone j's transform is its parent's composed with
    its own turn about its joint, ``A_j = A_parent(j) o L_j``. Raising a
    shoulder then carries the whole arm, elbow and hand with it, where with
    ``joint`` every bone of the arm must be turned and moved to match. The
    parent of a bone is the bone on the root side of its pivot joint (the one
    reached first by the breadth-first search from the root joint); a root bone
    and a point handle have none.

The pivots depend on the handles and the print direction only, so they are
computed once per problem (:class:`framework.problems.energy.EnergyContext`), never
per evaluation.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from .handles import Handles

__all__ = ["PIVOTS", "JOINT_TOLERANCE", "Skeleton", "skeleton_graph", "joint_pivots", "joint_parents", "rotation_centres", "check_pivot"]

#: The pivot choices (``handles.pivot``), the default first.
PIVOTS = ("centroid", "joint", "chain")

#: Bone ends closer than this fraction of the handles' bounding-box diagonal are one joint.
JOINT_TOLERANCE = 1e-6


@dataclass(frozen=True, eq=False)
class Skeleton:
    """The joint graph of the bone handles.

    Attributes
    ----------
    bones : (b,) handle indices of the bones (point handles are not in the graph)
    joints : (k, d) joint positions (the first end seen of each cluster)
    bone_joints : (b, 2) joint index of each bone's start and end
    component : (b,) connected component of each bone, numbered from 0 in bone order
    roots : (c,) per component, the position in ``bones`` of its root bone
    root_joints : (c,) per component, its root joint
    """

    bones: np.ndarray
    joints: np.ndarray
    bone_joints: np.ndarray
    component: np.ndarray
    roots: np.ndarray
    root_joints: np.ndarray


def skeleton_graph(handles: Handles, up: np.ndarray) -> Skeleton:
    """The skeleton graph of ``handles``' bones with its roots for print direction ``up`` (module docstring)."""
    up = _unit(up, handles.dim)
    bones = np.flatnonzero(handles.is_bone)
    b = len(bones)
    if b == 0:
        empty = np.zeros(0, dtype=np.int64)
        return Skeleton(bones, np.zeros((0, handles.dim)), np.zeros((0, 2), dtype=np.int64), empty, empty, empty)
    ends = np.concatenate([handles.starts[bones], handles.ends[bones]])  # (2b, d): starts, then ends
    joint_of = _cluster(ends, np.concatenate([handles.starts, handles.ends]))
    bone_joints = np.stack([joint_of[:b], joint_of[b:]], axis=1)
    first = np.full(int(joint_of.max()) + 1, len(ends))
    np.minimum.at(first, joint_of, np.arange(len(ends)))
    joints = ends[first]
    # Components: the joints linked by bones.
    component = _in_order_of_appearance(_components(len(joints), bone_joints)[bone_joints[:, 0]])
    heights = joints @ up
    lowest = heights[bone_joints].min(axis=1)
    roots, root_joints = [], []
    for c in range(int(component.max()) + 1):
        members = np.flatnonzero(component == c)
        root = int(members[np.argmin(lowest[members])])  # argmin: the first of equals
        s, e = bone_joints[root]
        root_joint = int(e if heights[e] < heights[s] else s)
        hub = _resting_hub(joints, bone_joints, members, heights)
        if hub is not None:
            # Several ends rest on the plate (a figure on two feet): the root is where the
            # part rests as a whole, the joint between them; its lowest bone is the root bone.
            root_joint = hub
            touching = [k for k in members if hub in bone_joints[k]]
            root = int(min(touching, key=lambda k: (float(heights[bone_joints[k]].min()), k)))
        roots.append(root)
        root_joints.append(root_joint)
    return Skeleton(bones, joints, bone_joints, component, np.array(roots, dtype=np.int64), np.array(root_joints, dtype=np.int64))


#: Bone ends within this fraction of their skeleton's height of its lowest end rest on the plate.
RESTING_TOLERANCE = 0.03


def _resting_hub(joints: np.ndarray, bone_joints: np.ndarray, members: np.ndarray, heights: np.ndarray) -> int | None:
    """The joint where a skeleton resting on several ends rests as a whole, or None when one end
    (or one bone) carries it.

    The resting ends are the leaf joints (one bone) within :data:`RESTING_TOLERANCE` of the
    skeleton's height of its lowest joint. The hub is the joint whose farthest resting end is
    the fewest bones away (ties: the smaller sum of bones to them, then the lower joint, then
    the first): for a figure on two feet, the joint where the legs meet.
    """
    used = np.unique(bone_joints[members])
    span = float(heights[used].max() - heights[used].min())
    if span <= 0:
        return None
    degree = np.bincount(bone_joints[members].ravel(), minlength=len(joints))
    low = float(heights[used].min())
    resting = [int(j) for j in used if degree[j] == 1 and heights[j] - low <= RESTING_TOLERANCE * span]
    if len(resting) < 2:
        return None
    neighbours: dict[int, list[int]] = {int(j): [] for j in used}
    for k in members:
        s, e = (int(v) for v in bone_joints[k])
        neighbours[s].append(e)
        neighbours[e].append(s)
    hops = {}
    for start in resting:
        seen = {start: 0}
        queue = deque([start])
        while queue:
            joint = queue.popleft()
            for other in neighbours[joint]:
                if other not in seen:
                    seen[other] = seen[joint] + 1
                    queue.append(other)
        hops[start] = seen
    return min(
        (int(j) for j in used),
        key=lambda j: (max(hops[r][j] for r in resting), sum(hops[r][j] for r in resting), float(heights[j]), j),
    )


def joint_pivots(handles: Handles, up: np.ndarray) -> np.ndarray:
    """(m, d) each bone's joint (the end nearer its skeleton's root) and each point handle's point."""
    skeleton = skeleton_graph(handles, up)
    up = _unit(up, handles.dim)
    pivots = np.array(handles.starts, dtype=float, copy=True)  # point handles: their point
    if not len(skeleton.bones):
        return pivots
    hops = _hops_from_roots(skeleton)
    heights = skeleton.joints @ up
    for k, handle in enumerate(skeleton.bones):
        s, e = skeleton.bone_joints[k]
        nearer_end = hops[e] < hops[s] or (hops[e] == hops[s] and heights[e] < heights[s])
        pivots[handle] = handles.ends[handle] if nearer_end else handles.starts[handle]
    return pivots


def joint_parents(handles: Handles, up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bone each handle hangs from, for ``chain`` (module docstring).

    Returns
    -------
    parents : (m,) int, the parent handle of each handle, -1 for a root bone and a point handle
    order : (m,) int, every handle once, each parent before its children
    """
    skeleton = skeleton_graph(handles, up)
    m = len(handles)
    parents = np.full(m, -1, dtype=np.int64)
    if not len(skeleton.bones):
        return parents, np.arange(m, dtype=np.int64)
    hops = _hops_from_roots(skeleton)
    pivots = joint_pivots(handles, up)
    # The joint each bone turns about, and the one it reaches away from the root.
    pivot_joint, far_joint = [], []
    for k, handle in enumerate(skeleton.bones):
        s, e = skeleton.bone_joints[k]
        at_end = np.array_equal(pivots[handle], handles.ends[handle])
        pivot_joint.append(int(e if at_end else s))
        far_joint.append(int(s if at_end else e))
    # A bone's parent: the bone whose far joint is its pivot joint, the first found
    # in breadth-first order (fewest hops to the root, then bone order).
    reaching: dict[int, int] = {}
    for k in sorted(range(len(skeleton.bones)), key=lambda k: (hops[far_joint[k]], k)):
        reaching.setdefault(far_joint[k], k)
    for k, handle in enumerate(skeleton.bones):
        parent = reaching.get(pivot_joint[k])
        if parent is not None and parent != k:
            parents[handle] = skeleton.bones[parent]
    # Parents first: by depth in the parent forest. A parent's far joint is a hop nearer
    # the root, or as near and lower; only two bones of a loop at one height and one
    # distance can name each other, and the later one then hangs from nothing.
    for j in range(m):
        node, path = j, {j}
        while parents[node] >= 0:
            if parents[node] in path:
                parents[node] = -1
                break
            node = int(parents[node])
            path.add(node)
    depth = np.array([_depth(parents, j) for j in range(m)], dtype=np.int64)
    return parents, np.argsort(depth, kind="stable").astype(np.int64)


def _depth(parents: np.ndarray, j: int) -> int:
    """Links from handle j up to its root in an acyclic parent array."""
    count = 0
    while parents[j] >= 0:
        j, count = int(parents[j]), count + 1
    return count


def rotation_centres(handles: Handles, up: np.ndarray, pivot: str = "centroid") -> np.ndarray:
    """(m, d) the centre of rotation of each handle for the ``pivot`` choice (module docstring)."""
    if pivot == "centroid":
        return np.asarray(handles.centroids, dtype=float)
    check_pivot(pivot)
    return joint_pivots(handles, up)  # joint and chain turn about the same joints


def check_pivot(pivot: str) -> None:
    """Refuse a pivot choice that is not one of ``PIVOTS``, in one line."""
    if pivot not in PIVOTS:
        from ..errors import ConfigError

        raise ConfigError(f"handles.pivot = {pivot!r} is not a pivot choice", f"use one of {', '.join(PIVOTS)}")


# --------------------------------------------------------------------------- helpers


def _unit(up: np.ndarray, dim: int) -> np.ndarray:
    up = np.asarray(up, dtype=float)
    norm = float(np.linalg.norm(up))
    if up.shape != (dim,) or not norm > 0:
        raise ValueError(f"the print direction must be a non-zero {dim}-vector, got {up.tolist()}")
    return up / norm


def _cluster(points: np.ndarray, everything: np.ndarray) -> np.ndarray:
    """(len(points),) a cluster label per point: points within the joint tolerance
    (of the diagonal of ``everything``'s bounding box) share one, numbered from 0
    in order of first appearance."""
    if not len(points):
        return np.zeros(0, dtype=np.int64)
    from scipy.spatial import cKDTree

    diagonal = float(np.linalg.norm(np.ptp(everything, axis=0)))
    tolerance = JOINT_TOLERANCE * max(diagonal, np.finfo(float).tiny)
    pairs = cKDTree(points).query_pairs(tolerance, output_type="ndarray")
    return _in_order_of_appearance(_components(len(points), pairs))


def _components(count: int, links: np.ndarray) -> np.ndarray:
    """(count,) connected-component label of each of ``count`` nodes joined by ``links`` (l, 2)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    links = np.asarray(links, dtype=np.int64).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(links)), (links[:, 0], links[:, 1])), shape=(count, count))
    return connected_components(graph, directed=False)[1]


def _in_order_of_appearance(labels: np.ndarray) -> np.ndarray:
    """The same partition as ``labels``, renumbered 0, 1, ... in order of first appearance."""
    if not len(labels):
        return np.zeros(0, dtype=np.int64)
    _, first_seen, inverse = np.unique(labels, return_index=True, return_inverse=True)
    return np.argsort(np.argsort(first_seen))[inverse].astype(np.int64)


def _hops_from_roots(skeleton: Skeleton) -> np.ndarray:
    """(k,) bones between each joint and its component's root joint (breadth-first search)."""
    neighbours: list[list[int]] = [[] for _ in range(len(skeleton.joints))]
    for s, e in skeleton.bone_joints:
        neighbours[s].append(int(e))
        neighbours[e].append(int(s))
    hops = np.full(len(skeleton.joints), -1, dtype=np.int64)
    for root in skeleton.root_joints:
        hops[root] = 0
        queue = deque([int(root)])
        while queue:
            joint = queue.popleft()
            for other in neighbours[joint]:
                if hops[other] < 0:
                    hops[other] = hops[joint] + 1
                    queue.append(other)
    return hops
