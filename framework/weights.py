"""Bounded biharmonic weights (igl.bbw) for point and bone handles."""

from __future__ import annotations

import numpy as np

from .errors import HandleError
from .handles import Handles
from .solid import Solid, simplex_components


def handle_vertices(solid: Solid, handles: Handles) -> list[np.ndarray]:
    """The volume-mesh vertices each handle constrains.

    A point handle takes its nearest vertex; a bone takes the nearest vertex
    of each of a dense row of samples along its segment. Handles must lie
    inside the solid and must not share vertices, except bones of one
    skeleton near the joint they share (their common vertices are split
    between them by :func:`boundary_conditions`).
    """
    from scipy.spatial import cKDTree

    check_inside(solid, handles)
    tree = cKDTree(solid.vertices)
    spacing = _mean_edge_length(solid)
    constrained: list[np.ndarray] = []
    for start, end in zip(handles.starts, handles.ends):
        samples = max(2, int(np.ceil(np.linalg.norm(end - start) / (0.5 * spacing))) + 1)
        points = start + np.linspace(0.0, 1.0, samples)[:, None] * (end - start)
        constrained.append(np.unique(tree.query(points)[1]))
    check_every_part_has_a_handle(solid, constrained)
    owner: dict[int, int] = {}
    for j, ids in enumerate(constrained):
        for v in ids.tolist():
            if v in owner and not _at_a_shared_joint(handles, owner[v], j, solid.vertices[v], spacing):
                raise HandleError(
                    f"handles {owner[v]} and {j} are closer than the volume mesh resolution ({spacing:.3g})",
                    "remove one of them, move them apart, or use a finer volume mesh (smaller volume.edge_length)",
                )
            owner.setdefault(v, j)
    return constrained


def _at_a_shared_joint(handles: Handles, i: int, j: int, point: np.ndarray, spacing: float) -> bool:
    """Whether bones i and j share an end (a skeleton's joint) and ``point`` is next to it."""
    ends = []
    for k in (i, j):
        if np.array_equal(handles.starts[k], handles.ends[k]):
            return False  # a point handle: never shared
        ends.append((handles.starts[k], handles.ends[k]))
    for a in ends[0]:
        for b in ends[1]:
            if np.linalg.norm(a - b) <= 1e-9 * max(1.0, spacing) and np.linalg.norm(point - a) <= 2.0 * spacing:
                return True
    return False


def boundary_conditions(constrained: list[np.ndarray], m: int) -> tuple[np.ndarray, np.ndarray]:
    """The constrained vertices ``b`` and their weights ``bc`` (rows sum to 1).

    A vertex constrained by k bones (at their shared joint) gets 1 / k from
    each, as libigl's ``boundary_conditions`` does.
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


def _mean_edge_length(solid: Solid) -> float:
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
