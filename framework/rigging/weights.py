"""Bounded biharmonic weights (igl.bbw) for point and bone handles."""

from __future__ import annotations

import numpy as np

from ..errors import HandleError
from .handles import Handles
from ..geometry.solid import Solid, simplex_components


def handle_vertices(solid: Solid, handles: Handles) -> list[np.ndarray]:
    """The volume-mesh vertices each handle constrains.

    A point handle takes its nearest vertex; a bone takes the nearest vertex
    of each of a dense row of samples along its segment. A vertex that several
    bones claim (near the joint they share, or where two bones of a narrow V
    run side by side) goes to the bone whose segment is nearest; a vertex
    equally near several bones (the joint itself) is kept by each of them and
    split 1 / k by :func:`boundary_conditions`, as libigl's
    ``boundary_conditions`` does.

    Refused (:class:`HandleError`): a handle outside the solid; a point handle
    whose vertex another handle also claims; two identical bones; bones that
    cross away from a shared end; a handle left without a vertex of its own
    after the split (its weight would be undefined).
    """
    check_inside(solid, handles)
    spacing = mean_edge_length(solid)
    check_bones_are_apart(handles, spacing)
    claimed = claimed_vertices(solid, handles, spacing)
    check_every_part_has_a_handle(solid, claimed)
    owned, orphans = split_shared_vertices(solid.vertices, handles, claimed, spacing)
    if orphans:
        j, rivals = orphans[0]
        raise HandleError(
            f"handle {j} keeps no volume-mesh vertex of its own: handle(s) {', '.join(map(str, rivals))} lie as near "
            f"or nearer to every vertex it holds (closer than the volume mesh resolution, {spacing:.3g})",
            f"remove handle {j} or move it apart from handle {rivals[0]}, or use a finer volume mesh (smaller volume.edge_length)",
        )
    return owned


def claimed_vertices(solid: Solid, handles: Handles, spacing: float) -> list[np.ndarray]:
    """For each handle, the nearest vertex of each of its samples (every half ``spacing``)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(solid.vertices)
    claimed: list[np.ndarray] = []
    for start, end in zip(handles.starts, handles.ends):
        samples = max(2, int(np.ceil(np.linalg.norm(end - start) / (0.5 * spacing))) + 1)
        points = start + np.linspace(0.0, 1.0, samples)[:, None] * (end - start)
        claimed.append(np.unique(tree.query(points)[1]))
    return claimed


def handles_without_vertices(solid: Solid, handles: Handles) -> list[int]:
    """The handles that the split of shared vertices leaves with no vertex of their own."""
    spacing = mean_edge_length(solid)
    _, orphans = split_shared_vertices(solid.vertices, handles, claimed_vertices(solid, handles, spacing), spacing)
    return [j for j, _ in orphans]


def point_segment_distance(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """(p,) distance from ``points[k]`` to the segment ``starts[k]``-``ends[k]`` (a point when they are equal)."""
    direction = ends - starts
    length2 = np.einsum("pd,pd->p", direction, direction)
    t = np.einsum("pd,pd->p", points - starts, direction) / np.where(length2 > 0, length2, 1.0)
    nearest = starts + np.clip(t, 0.0, 1.0)[:, None] * direction
    return np.linalg.norm(points - nearest, axis=1)


def split_shared_vertices(vertices: np.ndarray, handles: Handles, claimed: list[np.ndarray], spacing: float):
    """Each claimed vertex to the handle(s) nearest it; see :func:`handle_vertices`.

    Returns the vertices each handle keeps, and (handle, [rivals]) for each
    handle left without a vertex of its own.
    """
    m = len(handles)
    pairs_vertex = np.concatenate(claimed)
    pairs_handle = np.concatenate([np.full(len(ids), j) for j, ids in enumerate(claimed)])
    claims = np.bincount(pairs_vertex, minlength=len(vertices))
    contested = claims[pairs_vertex] > 1
    is_bone = handles.is_bone
    point_pairs = contested & ~is_bone[pairs_handle]
    if point_pairs.any():
        v = pairs_vertex[np.flatnonzero(point_pairs)[0]]
        i, j = sorted(pairs_handle[pairs_vertex == v].tolist())[:2]
        raise HandleError(
            f"handles {i} and {j} are closer than the volume mesh resolution ({spacing:.3g}): both hold the vertex at "
            f"{np.round(vertices[v], 4).tolist()}",
            f"remove one of them, move them apart (at least {spacing:.3g}), or use a finer volume mesh (smaller volume.edge_length)",
        )
    keep = np.ones(len(pairs_vertex), dtype=bool)
    if contested.any():
        rows = np.flatnonzero(contested)
        distance = point_segment_distance(vertices[pairs_vertex[rows]], handles.starts[pairs_handle[rows]], handles.ends[pairs_handle[rows]])
        # The nearest distance among the claimers of each contested vertex.
        nearest = np.full(len(vertices), np.inf)
        np.minimum.at(nearest, pairs_vertex[rows], distance)
        # Exact ties (to rounding) are shared, 1 / k each: the joint itself, or
        # a vertex on the bisector of a symmetric V.
        keep[rows] = distance <= nearest[pairs_vertex[rows]] + 1e-9 * spacing
    owned = [pairs_vertex[keep & (pairs_handle == j)] for j in range(m)]
    holders = np.bincount(pairs_vertex[keep], minlength=len(vertices))
    orphans = []
    for j in range(m):
        if not (holders[owned[j]] == 1).any():
            rivals = sorted(set(pairs_handle[np.isin(pairs_vertex, claimed[j]) & keep & (pairs_handle != j)].tolist()))
            orphans.append((j, rivals))
    return owned, orphans


def check_bones_are_apart(handles: Handles, spacing: float) -> None:
    """Raise HandleError for two identical bones, or two bones that cross away from a shared end.

    Bones of one skeleton meet only at joints, where they share the exact same
    end coordinates (as a .tgf file gives them).
    """
    bones = np.flatnonzero(handles.is_bone)
    a, b = handles.starts, handles.ends
    tolerance = 1e-9 * max(1.0, spacing)
    for x, i in enumerate(bones):
        for j in bones[x + 1 :]:
            same = np.abs(a[i] - a[j]).max() <= tolerance and np.abs(b[i] - b[j]).max() <= tolerance
            flipped = np.abs(a[i] - b[j]).max() <= tolerance and np.abs(b[i] - a[j]).max() <= tolerance
            if same or flipped:
                raise HandleError(f"handles {i} and {j} are the same bone", f"remove one of them (handle {j})")
            shares_an_end = min(np.abs(p - q).max() for p in (a[i], b[i]) for q in (a[j], b[j])) <= tolerance
            if shares_an_end:
                continue  # a joint: a narrow V is fine, and an overlap is caught by the split
            gap, where = segment_segment_distance(a[i], b[i], a[j], b[j])
            if gap <= tolerance:
                raise HandleError(
                    f"bones {i} and {j} cross at {np.round(where, 4).tolist()} without sharing an end",
                    "move one of them, or end both at one joint with the exact same coordinates",
                )


def segment_segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> tuple[float, np.ndarray]:
    """The distance between segments p0-p1 and q0-q1, and the point of the first nearest the second.

    The closest pair of points by the clamped closed form (Ericson, Real-Time
    Collision Detection, 5.1.9), both segments of non-zero length.
    """
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    c, b = float(d1 @ r), float(d1 @ d2)
    denominator = a * e - b * b
    s = float(np.clip((b * f - c * e) / denominator, 0.0, 1.0)) if denominator > 1e-15 * a * e else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        t, s = 0.0, float(np.clip(-c / a, 0.0, 1.0))
    elif t > 1.0:
        t, s = 1.0, float(np.clip((b - c) / a, 0.0, 1.0))
    on_p, on_q = p0 + s * d1, q0 + t * d2
    return float(np.linalg.norm(on_p - on_q)), on_p


def boundary_conditions(constrained: list[np.ndarray], m: int) -> tuple[np.ndarray, np.ndarray]:
    """The constrained vertices ``b`` and their weights ``bc`` (rows sum to 1).

    A vertex constrained by k bones (equally near all of them: their shared
    joint) gets 1 / k from each, as libigl's ``boundary_conditions`` does.
    """
    b = np.unique(np.concatenate(constrained)).astype(np.int64)
    counts = np.zeros((len(b), m))
    for j, ids in enumerate(constrained):
        counts[np.searchsorted(b, ids), j] = 1.0
    return b, counts / counts.sum(axis=1, keepdims=True)


def connected_parts(solid: Solid) -> tuple[np.ndarray, int]:
    """Labels of the connected parts of a volume mesh (elements sharing a vertex).

    Returns
    -------
    labels : (n,) int array, the part of each vertex (0 .. count - 1)
    count : int
    """
    return simplex_components(len(solid.vertices), solid.elements)


def check_every_part_has_a_handle(solid: Solid, constrained: list[np.ndarray]) -> None:
    """Raise HandleError when a connected part of the solid has no handle in it.

    Such a part would get no weight from any handle (its weights are undefined).
    """
    labels, count = connected_parts(solid)
    if count == 1:
        return
    covered = np.zeros(count, dtype=bool)
    covered[labels[np.concatenate(constrained)]] = True
    if covered.all():
        return
    missing = np.flatnonzero(~covered)
    centre = solid.vertices[labels == missing[0]].mean(axis=0)
    raise HandleError(
        f"{len(missing)} of the {count} separate parts of the solid have no handle "
        f"(the first is around {np.round(centre, 4).tolist()}), so their weights are undefined",
        f"put a handle in every part, or use handles=auto with handles.count >= {count}",
    )


def check_inside(solid: Solid, handles: Handles, tolerance: float = 1e-3) -> None:
    """Raise HandleError for a handle (or bone end) outside the solid."""
    from .volume import containing_element

    points = np.ascontiguousarray(np.vstack([handles.starts, handles.ends]), dtype=float)
    inside = containing_element(solid, points) >= 0
    if inside.all():
        return
    # Allow points on the boundary (within a small fraction of the diagonal).
    from scipy.spatial import cKDTree

    gap = cKDTree(solid.vertices).query(points[~inside])[0]
    bad = np.flatnonzero(~inside)[gap > tolerance * solid.diagonal]
    if len(bad) == 0:
        return
    m = len(handles)
    j = int(bad[0] % m)
    raise HandleError(
        f"handle {j} at {np.round(points[bad[0]], 4).tolist()} lies outside the solid",
        "move it inside the shape or use automatic handles (handles=auto)",
    )


def bbw_weights(solid: Solid, handles: Handles, *, max_iterations: int = 20) -> np.ndarray:
    """Bounded biharmonic weights, clipped to [0, 1] and rows normalised.

    Returns
    -------
    W : (n, m) array, ``W[v, j] = 1`` on the vertices handle j constrains
    (1 / k on a joint's vertices that k bones share).
    """
    import igl

    constrained = handle_vertices(solid, handles)
    m = len(handles)
    b, bc = boundary_conditions(constrained, m)
    if m == 1:
        return np.ones((len(solid.vertices), 1))
    labels, count = connected_parts(solid)
    if count == 1:
        W = igl.bbw(
            np.ascontiguousarray(solid.vertices, dtype=float),
            np.ascontiguousarray(solid.elements, dtype=np.int64),
            b,
            bc,
            partition_unity=False,
            max_iter=max_iterations,
        )
    else:
        W = _bbw_per_part(solid, labels, count, b, bc, max_iterations)
    W = np.clip(np.asarray(W, dtype=float), 0.0, 1.0)
    sums = W.sum(axis=1, keepdims=True)
    if (sums <= 0).any():
        raise HandleError(
            "some parts of the solid get no weight from any handle (disconnected parts?)",
            "put at least one handle in every connected part of the shape",
        )
    W /= sums
    W[b] = bc  # exact 1 / 0 on the constrained vertices
    return W


def mean_edge_length(solid: Solid) -> float:
    E = solid.elements
    corners = solid.vertices[E]
    return float(np.linalg.norm(corners[:, 1] - corners[:, 0], axis=1).mean())


def _bbw_per_part(solid: Solid, labels: np.ndarray, count: int, b: np.ndarray, bc: np.ndarray, max_iterations: int) -> np.ndarray:
    """Bounded biharmonic weights of a solid in several parts, one part at a time.

    A part moves with its own handles only: the weight of a handle is 0 in
    every part it does not constrain (bbw over the whole mesh would leave it
    undetermined there).
    """
    import igl

    V, E = solid.vertices, solid.elements
    n, m = len(V), bc.shape[1]
    W = np.zeros((n, m))
    element_part = labels[E[:, 0]]
    for part in range(count):
        vertices = np.flatnonzero(labels == part)
        local = np.full(n, -1, dtype=np.int64)
        local[vertices] = np.arange(len(vertices))
        here = labels[b] == part
        handles = np.flatnonzero(bc[here].sum(axis=0) > 0)
        if len(handles) == 1:
            W[vertices, handles[0]] = 1.0
            continue
        part_W = igl.bbw(
            np.ascontiguousarray(V[vertices], dtype=float),
            np.ascontiguousarray(local[E[element_part == part]], dtype=np.int64),
            local[b[here]],
            np.ascontiguousarray(bc[here][:, handles]),
            partition_unity=False,
            max_iter=max_iterations,
        )
        W[np.ix_(vertices, handles)] = part_W
    return W

