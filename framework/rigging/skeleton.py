"""Automatic skeletons (``handles=skeleton``): a curve skeleton cut down to about ``count`` bones.

The curve skeleton is pygel3d's local-separator skeleton (Bærentzen and
Rotenberg, "Skeletonization via local separators", ACM TOG 2021) of a closed
surface around the shape, and the bones are checked against the shape's
interior (framework/rigging/skeleton_interior.py). Two entry points:

* :func:`surface_skeleton_handles` (an input surface, open or closed): the
  interior is the surface's generalized winding number (above 0.5) with a
  grid at a quarter of the volume mesh's target edge, and the closed surface
  the grid's marching-cubes level set at 0.5. It is a function of the surface
  alone: the same for every volume mesh fTetWild draws of it (issue 27; the
  volume mesh's own boundary differs from draw to draw, and so did the
  skeleton made of it). :func:`repaired_for` then fits it to the volume mesh
  the weights are solved on: a no-op unless that mesh would refuse a bone
  (3 of 42 fTetWild draws of five meshes, docs/bench/skeleton.md).
* :func:`skeleton_handles` (a volume mesh): its boundary and its elements.
  The built-in shapes' grid volume meshes are the same on every run, and so
  is their skeleton; a volume mesh given as a file has no surface of its own.

docs/bench/skeleton.md compares the skeleton libraries and the two interiors.

The skeleton graph is then simplified, the same way for either interior:

1. cycles are cut (a minimum spanning tree by edge length: skeletons are trees);
2. leaf chains shorter than :data:`SPUR_FRACTION` of the diagonal are dropped,
   and then the shortest leaf chains until there are at most ``count`` chains;
3. every chain of degree-2 nodes between two joints (branch points and leaves)
   becomes a polyline and one bone; a bone that leaves the interior is split
   at its polyline's node farthest from it (Douglas-Peucker, with "inside" as
   the tolerance); then the longest bone is halved along its polyline until
   there are ``count`` bones (so chains get bones in proportion to their length);
4. a joint outside moves to the nearest inside point (an element centroid, or
   a grid node inside); a bone that keeps no vertex (grid node) of its own
   (the handle check would refuse it) is merged with its neighbour along the
   chain, or dropped; a connected part that no bone reaches gets a point
   handle at its centre. Of a surface, two margins for the volume mesh made
   later: a leaf joint less than half a target edge inside is moved along its
   bone until it is (fTetWild cuts across a scan's holes by whole elements),
   and a bone keeps at least three nodes of a half-edge lattice of its own.

Bones that meet at a joint share the exact same end coordinates (one joint
array, indexed), the convention of .tgf skeletons and of handles.json.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys

import numpy as np

from ..errors import HandleError
from .handles import Handles
from .skeleton_interior import SolidInterior, SurfaceInterior
from ..geometry.solid import Solid

log = logging.getLogger(__name__)

#: Bump when the skeleton made for the same mesh and count changes (it is cached).
SKELETON_VERSION = 2
#: Leaf chains shorter than this fraction of the diagonal are dropped (a corner's spur).
SPUR_FRACTION = 0.05
#: Bones are at least this many volume-mesh edges long, so that each keeps vertices of its own.
MIN_BONE_EDGES = 2.0
#: Samples along each bone checked to lie inside the solid.
INSIDE_SAMPLES = 9


def skeleton_handles(solid: Solid, count: int) -> Handles:
    """About ``count`` bones along the curve skeleton of the volume mesh ``solid``, each inside it."""
    if solid.dim != 3:
        raise HandleError("handles=skeleton needs a 3D solid", "use handles=auto for 2D shapes")
    _check_count(count)
    return _skeleton(SolidInterior(solid), count)


def surface_skeleton_handles(vertices: np.ndarray, faces: np.ndarray, count: int, spacing: float) -> Handles:
    """About ``count`` bones along the curve skeleton of a (possibly open) surface, each inside it
    by the winding number: the same handles for every volume mesh of the surface.

    Parameters
    ----------
    vertices : (n, 3) array, faces : (f, 3) int array
        The input surface as loaded (decimated here as the volume mesh's input is).
    count : int
        About how many bones.
    spacing : float
        The volume mesh's target edge length, absolute (``VolumeOptions.edge_length``
        times the surface's bounding-box diagonal).
    """
    _check_count(count)
    return _skeleton(SurfaceInterior(vertices, faces, spacing), count)


def repaired_for(solid: Solid, handles: Handles) -> Handles:
    """``handles`` (a skeleton made without ``solid``, :func:`surface_skeleton_handles`)
    fitted to the volume mesh the weights are solved on, so that the handle
    checks (:func:`framework.rigging.weights.handle_vertices`) pass.

    When they pass already (the usual case) the same ``handles`` object is
    returned. Otherwise: the point handles are dropped; a joint outside the
    solid moves to the nearest element centroid; of two bones that cross
    without sharing a joint the shorter is dropped; a bone that keeps no
    vertex of its own is merged with its neighbour along the chain, or
    dropped; and a part of the solid that no bone reaches gets a point handle
    at its centre. Raises :class:`HandleError` when no bone is left.
    """
    from .weights import handle_vertices

    try:
        handle_vertices(solid, handles)
        return handles
    except HandleError as err:
        log.info("the skeleton is fitted to the volume mesh: %s", err)
    interior = SolidInterior(solid)
    bones = handles.is_bone
    m = int(bones.sum())
    if m == 0:
        return _with_a_handle_in_every_part(interior, Handles(np.zeros((0, 3)), np.zeros((0, 3))))
    joints, index = np.unique(np.vstack([handles.starts[bones], handles.ends[bones]]), axis=0, return_inverse=True)
    index = index.ravel()
    pairs = np.stack([index[:m], index[m:]], axis=1)
    joints = pulled_inside(interior, joints)
    pairs = _without_crossings(joints, pairs, 1e-9 * max(1.0, interior.spacing))
    joints, pairs = _each_with_vertices_of_its_own(interior, *_compacted(joints, pairs))
    return _with_a_handle_in_every_part(interior, Handles(joints[pairs[:, 0]], joints[pairs[:, 1]]))


def _without_crossings(joints: np.ndarray, bones: np.ndarray, tolerance: float) -> np.ndarray:
    """``bones`` without the shorter of each pair that crosses away from a shared joint (or is degenerate)."""
    from .weights import segment_segment_distance

    length = np.linalg.norm(joints[bones[:, 1]] - joints[bones[:, 0]], axis=1)
    keep = length > tolerance
    for i in np.argsort(-length, kind="stable"):
        if not keep[i]:
            continue
        for j in np.flatnonzero(keep):
            if j == i or set(bones[i].tolist()) & set(bones[j].tolist()):
                continue
            if segment_segment_distance(*joints[bones[i]], *joints[bones[j]])[0] <= tolerance:
                keep[j if length[j] <= length[i] else i] = False
    return bones[keep]


def _check_count(count: int) -> None:
    if count < 1:
        raise HandleError(f"handles.count = {count} is below 1", "ask for at least one bone")


def _skeleton(interior: "SolidInterior | SurfaceInterior", count: int) -> Handles:
    """The simplification of the module docstring, against either interior."""
    vertices, faces = interior.closed_surface()
    nodes, edges = curve_skeleton(vertices, faces)
    nodes = pulled_inside(interior, nodes)
    edges = spanning_forest(nodes, edges)
    edges = without_spurs(nodes, edges, SPUR_FRACTION * interior.diagonal, most_chains=count)
    chains = joint_chains(len(nodes), edges)
    if not chains:
        raise HandleError(
            "the curve skeleton of the shape has no bones (the solid is too thin or too round for one)",
            "use handles=auto (point handles), or give a skeleton with handles=file",
        )
    joints, bones, polylines = split_chains(nodes, chains, [1] * len(chains))
    joints = pulled_inside(interior, joints)
    joints, bones, polylines = _split_until_inside(interior, joints, bones, polylines)
    joints, bones, polylines = _split_longest(interior, joints, bones, polylines, count, MIN_BONE_EDGES * interior.unit)
    joints, bones = _without_outside_bones(interior, joints, bones)
    joints = _leaves_retracted(interior, joints, bones)
    joints, bones = _each_with_vertices_of_its_own(interior, joints, bones)
    return _with_a_handle_in_every_part(interior, Handles(joints[bones[:, 0]], joints[bones[:, 1]]))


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
    return SolidInterior(solid).closed_surface()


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


# ---------------------------------------------------------------- inside the interior


def _interior(shape) -> "SolidInterior | SurfaceInterior":
    return SolidInterior(shape) if isinstance(shape, Solid) else shape


def pulled_inside(interior, points: np.ndarray) -> np.ndarray:
    """``points`` with each one outside moved to the nearest inside point
    (of a Solid: the nearest element centroid; of a surface: the nearest grid node inside)."""
    interior = _interior(interior)
    points = np.array(points, dtype=float)
    if len(points) == 0:
        return points
    outside = ~interior.contains(points)
    if outside.any():
        points[outside] = interior.nearest_inside(points[outside])
    return points


def bones_inside(interior, handles: Handles, samples: int = INSIDE_SAMPLES) -> np.ndarray:
    """(m,) bool: every one of ``samples`` points along the handle lies inside (a Solid's elements, or a surface)."""
    interior = _interior(interior)
    t = np.linspace(0.0, 1.0, samples)[None, :, None]
    points = handles.starts[:, None, :] * (1.0 - t) + handles.ends[:, None, :] * t
    inside = interior.contains(points.reshape(-1, handles.dim))
    return inside.reshape(len(handles), samples).all(axis=1)


def _split_until_inside(interior, joints, bones, polylines):
    """Split each bone that leaves the interior at its polyline's node farthest from it,
    until every bone is inside or stands for one skeleton edge."""
    from .weights import point_segment_distance

    for _ in range(64):
        inside = bones_inside(interior, Handles(joints[bones[:, 0]], joints[bones[:, 1]]))
        splittable = [i for i in np.flatnonzero(~inside) if len(polylines[i]) > 2]
        if not splittable:
            break
        for i in sorted(splittable, reverse=True):
            line = polylines[i]
            middle = line[1:-1]
            a, b = np.broadcast_to(joints[bones[i, 0]], middle.shape), np.broadcast_to(joints[bones[i, 1]], middle.shape)
            cut = 1 + int(np.argmax(point_segment_distance(middle, a, b)))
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


def _split_longest(interior, joints, bones, polylines, count: int, shortest: float):
    """Halve the longest bone along its polyline until there are ``count`` bones
    (a half that would leave the interior, or be shorter than ``shortest``, is not made)."""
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
        if bones_inside(interior, halves).all():
            joints, bones, polylines = trial
        else:
            blocked.add(tuple(line[0]) + tuple(line[-1]))
    return joints, bones, polylines


def _without_outside_bones(interior, joints, bones):
    """Drop the bones that still leave the interior (one skeleton edge cutting a corner)."""
    outside = ~bones_inside(interior, Handles(joints[bones[:, 0]], joints[bones[:, 1]]))
    if outside.any():
        log.info("%d skeleton bones leave the solid and are dropped", int(outside.sum()))
        bones = bones[~outside]
    if len(bones) == 0:
        raise HandleError(
            "no bone of the shape's curve skeleton lies inside it",
            "use handles=auto (point handles), or give a skeleton with handles=file",
        )
    return _compacted(joints, bones)


def _leaves_retracted(interior, joints, bones, samples: int = 16):
    """Leaf joints less than ``interior.leaf_depth`` inside moved along their bone (at most half
    of it) to the first point that deep, or nine tenths as deep as the deepest point there."""
    if interior.leaf_depth <= 0:
        return joints
    degree = np.bincount(bones.ravel(), minlength=len(joints))
    leaves = np.flatnonzero(degree == 1)
    shallow = leaves[interior.depth(joints[leaves]) < interior.leaf_depth]
    if len(shallow) == 0:
        return joints
    joints = joints.copy()
    t = np.linspace(0.0, 0.5, samples + 1)[:, None]
    for leaf in shallow:
        i = int(np.flatnonzero((bones == leaf).any(axis=1))[0])
        other = bones[i, 1] if bones[i, 0] == leaf else bones[i, 0]
        points = joints[leaf] + t * (joints[other] - joints[leaf])
        depth = interior.depth(points)
        deep = np.flatnonzero(depth >= min(interior.leaf_depth, 0.9 * depth.max()))
        joints[leaf] = points[deep[0]]
    return joints


def _each_with_vertices_of_its_own(interior, joints, bones):
    """Merge a bone the vertex split leaves empty with its neighbour through a joint
    only they share (if the merged bone is inside), else drop it."""
    while True:
        orphans = interior.orphans(Handles(joints[bones[:, 0]], joints[bones[:, 1]]))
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
            if bones_inside(interior, Handles(joints[candidate[:, 0]], joints[candidate[:, 1]])).all():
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


def _with_a_handle_in_every_part(interior, handles: Handles) -> Handles:
    """Add a point handle at the centre of each connected part that no handle's midpoint reaches."""
    if interior.part_count == 1:
        return handles
    reached = set(interior.part_of(handles.centroids).tolist()) if len(handles) else set()
    extra = [interior.part_centre(part) for part in range(interior.part_count) if part not in reached]
    if not extra:
        return handles
    extra = np.asarray(extra)
    return Handles(np.vstack([handles.starts, extra]), np.vstack([handles.ends, extra]))
