"""Automatic skeletons (``handles=skeleton``): a curve skeleton cut down to about ``count`` bones.

The curve skeleton is pygel3d's local-separator skeleton (Bærentzen and
Rotenberg, "Skeletonization via local separators", ACM TOG 2021) of the volume
mesh's boundary: that surface is closed for every input (fTetWild's proxy of an
open scan, or a built-in's grid), and it is the solid the handles are checked
against. docs/bench/skeleton.md compares it with skeletor's methods.

The skeleton graph is then simplified:

1. cycles are cut (a minimum spanning tree by edge length: skeletons are trees);
2. leaf chains shorter than :data:`SPUR_FRACTION` of the diagonal are dropped,
   and then the shortest leaf chains until there are at most ``count`` chains;
3. every chain of degree-2 nodes between two joints (branch points and leaves)
   becomes a polyline and one bone; a bone that leaves the solid is split at
   its polyline's node farthest from it (Douglas-Peucker, with "inside" as the
   tolerance); then the longest bone is halved along its polyline until there
   are ``count`` bones (so chains get bones in proportion to their length);
4. a joint outside the solid moves to the nearest element centroid; a bone
   that keeps no volume-mesh vertex of its own (the handle check would refuse
   it) is merged with its neighbour along the chain, or dropped.

Bones that meet at a joint share the exact same end coordinates (one joint
array, indexed), the convention of .tgf skeletons and of handles.json.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys

import numpy as np

from .errors import HandleError
from .handles import Handles
from .solid import Solid

log = logging.getLogger(__name__)

#: Bump when the skeleton made for the same mesh and count changes (it is cached).
SKELETON_VERSION = 1
#: Leaf chains shorter than this fraction of the diagonal are dropped (a corner's spur).
SPUR_FRACTION = 0.05
#: Bones are at least this many volume-mesh edges long, so that each keeps vertices of its own.
MIN_BONE_EDGES = 2.0
#: Samples along each bone checked to lie inside the solid.
INSIDE_SAMPLES = 9


def skeleton_handles(solid: Solid, count: int) -> Handles:
    """About ``count`` bones along the curve skeleton of ``solid``, each inside it."""
    if solid.dim != 3:
        raise HandleError("handles=skeleton needs a 3D solid", "use handles=auto for 2D shapes")
    if count < 1:
        raise HandleError(f"handles.count = {count} is below 1", "ask for at least one bone")
    vertices, faces = _boundary_surface(solid)
    nodes, edges = curve_skeleton(vertices, faces)
    nodes = pulled_inside(solid, nodes)
    edges = spanning_forest(nodes, edges)
    edges = without_spurs(nodes, edges, SPUR_FRACTION * solid.diagonal, most_chains=count)
    chains = joint_chains(len(nodes), edges)
    if not chains:
        raise HandleError(
            "the curve skeleton of the shape has no bones (the solid is too thin or too round for one)",
            "use handles=auto (point handles), or give a skeleton with handles=file",
        )
    spacing = _mean_edge_length(solid)
    joints, bones, polylines = split_chains(nodes, chains, [1] * len(chains))
    joints = pulled_inside(solid, joints)
    joints, bones, polylines = _split_until_inside(solid, joints, bones, polylines)
    joints, bones, polylines = _split_longest(solid, joints, bones, polylines, count, MIN_BONE_EDGES * spacing)
    joints, bones = _without_outside_bones(solid, joints, bones)
    joints, bones = _each_with_vertices_of_its_own(solid, joints, bones)
    return _with_a_handle_in_every_part(solid, Handles(joints[bones[:, 0]], joints[bones[:, 1]]))


# ---------------------------------------------------------------- the curve skeleton

def curve_skeleton(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """pygel3d's local-separator skeleton of a closed triangle surface.

    ``sampling=False`` tries every vertex as a separator's seed: the sampled
    search draws seeds at random (its node count changed run to run in our
    measurements); this one gives the same skeleton every time.

    Returns
    -------
    nodes : (k, 3) float array, edges : (e, 2) int array
    """
    from pygel3d import graph, hmesh

    manifold = hmesh.Manifold.from_triangles(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int32))
    with _quiet_stdout():  # GEL prints its timings from C++
        skeleton = graph.LS_skeleton(graph.from_mesh(manifold), sampling=False)
    ids = np.array(list(skeleton.nodes()), dtype=np.int64)
    if len(ids) == 0:
        return np.zeros((0, 3)), np.zeros((0, 2), dtype=np.int64)
    positions = np.array(skeleton.positions())[ids]
    index = np.full(int(ids.max()) + 1, -1, dtype=np.int64)
    index[ids] = np.arange(len(ids))
    pairs = {(min(a, b), max(a, b)) for n in ids.tolist() for a, b in [(n, k) for k in skeleton.neighbors(n)] if a != b}
    edges = np.array(sorted((index[a], index[b]) for a, b in pairs), dtype=np.int64).reshape(-1, 2)
    return positions, edges


@contextlib.contextmanager
def _quiet_stdout():
    """Send file descriptor 1 (C and C++ printf) to /dev/null for the duration."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        fd = 1
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _boundary_surface(solid: Solid) -> tuple[np.ndarray, np.ndarray]:
    """The volume mesh's boundary triangles over their own vertices."""
    faces = np.asarray(solid.boundary, dtype=np.int64)
    used, compact = np.unique(faces, return_inverse=True)
    return np.asarray(solid.vertices[used], dtype=float), compact.reshape(faces.shape)


# ---------------------------------------------------------------- simplification

def spanning_forest(nodes: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """The edges of a minimum spanning forest by length (a skeleton's loops cut at their longest edge)."""
    import scipy.sparse
    from scipy.sparse.csgraph import minimum_spanning_tree

    if len(edges) == 0:
        return edges
    # +tiny: an edge of length 0 would vanish from the sparse matrix.
    length = np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1) + 1e-12
    graph = scipy.sparse.coo_matrix((length, (edges[:, 0], edges[:, 1])), shape=(len(nodes),) * 2).tocsr()
    tree = minimum_spanning_tree(graph).tocoo()
    kept = np.stack([np.minimum(tree.row, tree.col), np.maximum(tree.row, tree.col)], axis=1).astype(np.int64)
    return kept[np.lexsort((kept[:, 1], kept[:, 0]))]


def joint_chains(node_count: int, edges: np.ndarray) -> list[list[int]]:
    """The chains of a forest between joints (nodes of degree != 2), each a list of node ids.

    A component that is a closed loop has no joint; a forest has none. Chains
    come in a fixed order (by their first node, then the second).
    """
    degree = np.bincount(edges.ravel(), minlength=node_count)
    neighbours: list[list[int]] = [[] for _ in range(node_count)]
    for a, b in edges.tolist():
        neighbours[a].append(b)
        neighbours[b].append(a)
    for n in neighbours:
        n.sort()
    seen: set[tuple[int, int]] = set()
    chains = []
    for start in range(node_count):
        if degree[start] == 0 or degree[start] == 2:
            continue
        for first in neighbours[start]:
            if (start, first) in seen:
                continue
            chain = [start, first]
            while degree[chain[-1]] == 2:
                chain.append(next(k for k in neighbours[chain[-1]] if k != chain[-2]))
            seen.add((chain[0], chain[1]))
            seen.add((chain[-1], chain[-2]))
            chains.append(chain)
    return chains


def chain_length(nodes: np.ndarray, chain: list[int]) -> float:
    return float(np.linalg.norm(np.diff(nodes[chain], axis=0), axis=1).sum())


def without_spurs(nodes: np.ndarray, edges: np.ndarray, shortest: float, most_chains: int | None = None) -> np.ndarray:
    """Drop leaf chains, shortest first, while one is shorter than ``shortest`` or
    there are more than ``most_chains`` chains (each chain needs a bone of its own).

    A chain joining two leaves (a component that is one chain) is kept, however short.
    """
    edges = edges.copy()
    while True:
        chains = joint_chains(len(nodes), edges)
        degree = np.bincount(edges.ravel(), minlength=len(nodes))
        too_many = most_chains is not None and len(chains) > most_chains
        spurs = [
            (chain_length(nodes, c), i)
            for i, c in enumerate(chains)
            if (degree[c[0]] == 1) != (degree[c[-1]] == 1) and (too_many or chain_length(nodes, c) < shortest)
        ]
        if not spurs:
            return edges
        chain = chains[min(spurs)[1]]
        drop = {(min(a, b), max(a, b)) for a, b in zip(chain[:-1], chain[1:])}
        edges = np.array([e for e in edges.tolist() if tuple(e) not in drop], dtype=np.int64).reshape(-1, 2)


def split_chains(nodes: np.ndarray, chains: list[list[int]], pieces: list[int]) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Joints and bones: each chain cut into ``pieces`` bones of equal arc length.

    Returns
    -------
    joints : (j, 3) float array; bones : (m, 2) int array into ``joints``.
        A skeleton node that ends several chains is one joint.
    polylines : for each bone, the stretch of its chain it stands for (its ends included).
    """
    joint_of_node: dict[int, int] = {}
    joints: list[np.ndarray] = []

    def joint_at_node(n: int) -> int:
        if n not in joint_of_node:
            joint_of_node[n] = len(joints)
            joints.append(nodes[n])
        return joint_of_node[n]

    bones, polylines = [], []
    for chain, k in zip(chains, pieces):
        points = nodes[chain]
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
        cuts = arc[-1] * np.arange(k + 1) / k
        ids = [joint_at_node(chain[0])]
        for target in cuts[1:-1]:
            ids.append(len(joints))
            joints.append(np.array([np.interp(target, arc, points[:, c]) for c in range(points.shape[1])]))
        ids.append(joint_at_node(chain[-1]))
        for j in range(k):
            between = points[(arc > cuts[j]) & (arc < cuts[j + 1])]
            polylines.append(np.vstack([joints[ids[j]], between, joints[ids[j + 1]]]))
        bones.extend(zip(ids[:-1], ids[1:]))
    return np.asarray(joints, dtype=float), np.asarray(bones, dtype=np.int64).reshape(-1, 2), polylines


# ---------------------------------------------------------------- inside the solid

def pulled_inside(solid: Solid, points: np.ndarray) -> np.ndarray:
    """``points`` with each one outside the solid moved to the nearest element centroid."""
    from scipy.spatial import cKDTree

    from .volume import containing_element

    points = np.array(points, dtype=float)
    if len(points) == 0:
        return points
    outside = containing_element(solid, np.ascontiguousarray(points)) < 0
    if outside.any():
        centroids = solid.vertices[solid.elements].mean(axis=1)
        points[outside] = centroids[cKDTree(centroids).query(points[outside])[1]]
    return points


def bones_inside(solid: Solid, handles: Handles, samples: int = INSIDE_SAMPLES) -> np.ndarray:
    """(m,) bool: every one of ``samples`` points along the handle lies in an element of the solid."""
    from .volume import containing_element

    t = np.linspace(0.0, 1.0, samples)[None, :, None]
    points = handles.starts[:, None, :] * (1.0 - t) + handles.ends[:, None, :] * t
    inside = containing_element(solid, np.ascontiguousarray(points.reshape(-1, handles.dim))) >= 0
    return inside.reshape(len(handles), samples).all(axis=1)


def _split_until_inside(solid: Solid, joints, bones, polylines):
    """Split each bone that leaves the solid at its polyline's node farthest from it,
    until every bone is inside or stands for one skeleton edge."""
    from .weights import point_segment_distance

    for _ in range(64):
        inside = bones_inside(solid, Handles(joints[bones[:, 0]], joints[bones[:, 1]]))
        splittable = [i for i in np.flatnonzero(~inside) if len(polylines[i]) > 2]
        if not splittable:
            break
        for i in sorted(splittable, reverse=True):
            line = polylines[i]
            interior = line[1:-1]
            a, b = np.broadcast_to(joints[bones[i, 0]], interior.shape), np.broadcast_to(joints[bones[i, 1]], interior.shape)
            cut = 1 + int(np.argmax(point_segment_distance(interior, a, b)))
            joints, bones, polylines = _split_bone(joints, bones, polylines, i, line[cut], cut)
    return joints, bones, polylines


def _split_bone(joints, bones, polylines, i, point, cut=None):
    """Bone i cut in two at ``point`` (its polyline's node ``cut``, or a new point on it)."""
    line = polylines[i]
    if cut is None:
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
        cut = int(np.searchsorted(arc, 0.5 * arc[-1]))
        line = np.vstack([line[:cut], point, line[cut:]])
    new = len(joints)
    joints = np.vstack([joints, point])
    bones = np.vstack([bones[:i], [[bones[i, 0], new], [new, bones[i, 1]]], bones[i + 1 :]])
    polylines = polylines[:i] + [line[: cut + 1], line[cut:]] + polylines[i + 1 :]
    return joints, bones, polylines


def _split_longest(solid: Solid, joints, bones, polylines, count: int, shortest: float):
    """Halve the longest bone along its polyline until there are ``count`` bones
    (a half that would leave the solid, or be shorter than ``shortest``, is not made)."""
    blocked: set[tuple[float, ...]] = set()
    while len(bones) < count:
        lengths = np.array([float(np.linalg.norm(np.diff(line, axis=0), axis=1).sum()) for line in polylines])
        order = [i for i in np.argsort(-lengths, kind="stable") if lengths[i] >= 2 * shortest and tuple(polylines[i][0]) + tuple(polylines[i][-1]) not in blocked]
        if not order:
            break
        i = int(order[0])
        line = polylines[i]
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
        middle = np.array([np.interp(0.5 * arc[-1], arc, line[:, c]) for c in range(line.shape[1])])
        trial = _split_bone(joints, bones, polylines, i, middle)
        halves = Handles(trial[0][trial[1][i : i + 2, 0]], trial[0][trial[1][i : i + 2, 1]])
        if bones_inside(solid, halves).all():
            joints, bones, polylines = trial
        else:
            blocked.add(tuple(line[0]) + tuple(line[-1]))
    return joints, bones, polylines


def _without_outside_bones(solid: Solid, joints, bones):
    """Drop the bones that still leave the solid (one skeleton edge cutting a corner)."""
    outside = ~bones_inside(solid, Handles(joints[bones[:, 0]], joints[bones[:, 1]]))
    if outside.any():
        log.info("%d skeleton bones leave the solid and are dropped", int(outside.sum()))
        bones = bones[~outside]
    if len(bones) == 0:
        raise HandleError(
            "no bone of the shape's curve skeleton lies inside its volume mesh",
            "use handles=auto (point handles), or give a skeleton with handles=file",
        )
    return _compacted(joints, bones)


def _each_with_vertices_of_its_own(solid: Solid, joints, bones):
    """Merge a bone the vertex split leaves empty with its neighbour through a joint
    only they share (if the merged bone is inside), else drop it."""
    from .weights import handles_without_vertices

    while True:
        orphans = handles_without_vertices(solid, Handles(joints[bones[:, 0]], joints[bones[:, 1]]))
        if not orphans:
            return _compacted(joints, bones)
        i = orphans[0]
        degree = np.bincount(bones.ravel(), minlength=len(joints))
        merged = False
        for end, other_end in ((0, 1), (1, 0)):
            joint = bones[i, end]
            if degree[joint] != 2:
                continue
            k = int(next(k for k in np.flatnonzero((bones == joint).any(axis=1)) if k != i))
            far = bones[k, 1] if bones[k, 0] == joint else bones[k, 0]
            candidate = np.array([[bones[i, other_end], far]]) if end == 1 else np.array([[far, bones[i, other_end]]])
            if bones_inside(solid, Handles(joints[candidate[:, 0]], joints[candidate[:, 1]])).all():
                bones = np.vstack([bones[: min(i, k)], candidate, bones[min(i, k) + 1 :]])
                bones = np.delete(bones, max(i, k), axis=0)
                merged = True
                break
        if not merged:
            bones = np.delete(bones, i, axis=0)
        if len(bones) == 0:
            raise HandleError(
                "the shape's curve skeleton is too small for its volume mesh (no bone keeps vertices of its own)",
                "use handles=auto, or a finer volume mesh (smaller volume.edge_length)",
            )


def _compacted(joints, bones):
    used = np.unique(bones)
    remap = np.full(len(joints), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return joints[used], remap[bones]


def _with_a_handle_in_every_part(solid: Solid, handles: Handles) -> Handles:
    """Add a point handle at the centre of each connected part of the solid that no bone reaches."""
    from .volume import containing_element
    from .weights import connected_parts

    labels, count = connected_parts(solid)
    if count == 1:
        return handles
    element_part = labels[solid.elements[:, 0]]
    mids = np.ascontiguousarray(handles.centroids)
    reached = set(element_part[e] for e in containing_element(solid, mids).tolist() if e >= 0)
    extra = []
    centroids = solid.vertices[solid.elements].mean(axis=1)
    for part in range(count):
        if part in reached:
            continue
        mine = np.flatnonzero(element_part == part)
        centre = solid.vertices[labels == part].mean(axis=0)
        extra.append(centroids[mine[np.argmin(np.linalg.norm(centroids[mine] - centre, axis=1))]])
    if not extra:
        return handles
    extra = np.asarray(extra)
    return Handles(np.vstack([handles.starts, extra]), np.vstack([handles.ends, extra]))


def _mean_edge_length(solid: Solid) -> float:
    from .weights import _mean_edge_length as mean_edge_length

    return mean_edge_length(solid)
