"""The compiled kernels of the ray grid (:mod:`.raygrid`): rasterise facets onto
the grid's rays, sort each ray's hits, and sweep them.

:mod:`.raygrid` (the Python interface, support and overlap sweeps of one
cast) and :mod:`.overlap_cast` (the batched overlap that casts only the rays
a surface enters twice) share these; the rasterisation rule (top-left fill,
edge functions in a canonical vertex order on a 2^-16 lattice) is explained in
:mod:`.raygrid`'s docstring.

Compiled with numba (``cache=True``: paid once per machine); the batch kernels
run ``prange`` over the shapes of a batch.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange



_FIXED_POINT = 65536.0


@njit(cache=True)
def grid_setup(plane, counts):
    """Grid coordinates of the projected vertices and the cell area.

    plane : (s, d-1) coordinates in the grid plane. Returns (g, lo, step,
    cell_area) with g (s, d-1) in grid units (ray i sits at g = i).
    """
    s, k = plane.shape
    lo = np.empty(k)
    step = np.empty(k)
    g = np.empty((s, k))
    scratch = np.empty(s)
    cell_area = 1.0
    for a in range(k):
        for i in range(s):
            scratch[i] = plane[i, a]
        lo[a], step[a] = snap_axis(scratch, counts[a], g, a)
        cell_area *= step[a]
    return g, lo, step, cell_area


@njit(cache=True, inline="always")
def snap_axis(x, rays, g, a):
    """Column a of the grid coordinates ``g`` from the plane coordinates ``x``
    (s,) along that axis, over ``rays`` rays; returns (lowest coordinate, ray
    spacing). ``x`` is overwritten (a contiguous scratch column: the
    divisions vectorise)."""
    s = x.size
    mn = np.inf
    mx = -np.inf
    for i in range(s):
        xi = x[i]
        if xi < mn:
            mn = xi
        if xi > mx:
            mx = xi
    step = (mx - mn) / rays
    if step > 0:
        for i in range(s):
            # Snapped to multiples of 2^-16 (fixed point, as GPU rasterisers
            # do): every edge function, projected area and tie test below is
            # then exact in float64 for grids up to 2^10 rays a side, so a
            # ray through a vertex or along an edge hits exactly one facet.
            x[i] = np.round(((x[i] - mn) / step - 0.5) * _FIXED_POINT) / _FIXED_POINT
        for i in range(s):
            g[i, a] = x[i]
    else:
        for i in range(s):
            g[i, a] = -1.0
    return mn, step


@njit(cache=True, inline="always")
def _edge_coefficients(g, ia, ib, orient):
    """Edge function of a -> b as (A, B, C, top_left): A x + B y + C equals
    cross(b - a, p - a) for p = (x, y), times ``orient`` (+1, or -1 for a
    clockwise facet, so that inside is positive).

    The coefficients are computed from the two vertices in a canonical order
    (lower index first) and then negated, which is exact: the two facets of a
    shared edge get bit-identical values of opposite sign at every grid point.
    """
    # Selects, not branches (the index order is a coin flip from facet to facet).
    lo = min(ia, ib)
    hi = max(ia, ib)
    sign = orient if ia < ib else -orient
    px, py = g[lo, 0], g[lo, 1]
    qx, qy = g[hi, 0], g[hi, 1]
    A = sign * (py - qy)
    B = sign * (qx - px)
    C = sign * (px * qy - py * qx)
    # Top-left rule on the edge as traversed by the counter-clockwise facet.
    dx = orient * (g[ib, 0] - g[ia, 0])
    dy = orient * (g[ib, 1] - g[ia, 1])
    return A, B, C, (dy < 0.0) | ((dy == 0.0) & (dx < 0.0))


@njit(cache=True)
def candidate_boxes(g, faces, nu, nv):
    """Per facet, the grid points its projection may cover: (f, 4) int array
    of (x0, x1, y0, y1), empty when x0 > x1 or y0 > y1, their total count
    (an upper bound on the hits, so the hit buffers are allocated once) and, for
    triangles, whether each faces down (projected area < 0; empty in 2D)."""
    f_count, corners = faces.shape
    boxes = np.empty((f_count, 4), np.int64)
    down = np.zeros(f_count if corners == 3 else 0, np.bool_)
    total = 0
    if corners == 3:
        # Triangles written out (the corner loop below keeps its bounds in memory).
        for f in range(f_count):
            a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
            ax, bx, cx = g[a, 0], g[b, 0], g[c, 0]
            ay, by, cy = g[a, 1], g[b, 1], g[c, 1]
            # While the corners are loaded: the side it faces (the rasteriser's test).
            down[f] = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax) < 0.0
            # The corner loop's order of min/max, so a NaN corner gives the same box.
            x0 = max(0, int(np.ceil(min(min(min(np.inf, ax), bx), cx))))
            x1 = min(nu - 1, int(np.floor(max(max(max(-np.inf, ax), bx), cx))))
            y0 = max(0, int(np.ceil(min(min(min(np.inf, ay), by), cy))))
            y1 = min(nv - 1, int(np.floor(max(max(max(-np.inf, ay), by), cy))))
            boxes[f, 0] = x0
            boxes[f, 1] = x1
            boxes[f, 2] = y0
            boxes[f, 3] = y1
        # The total in a loop of its own: the box loop then keeps its values in
        # registers (15 % faster on the bunny proxy).
        for f in range(f_count):
            # Without a branch: whether a facet covers a grid point is a coin flip.
            total += max(boxes[f, 1] - boxes[f, 0] + 1, 0) * max(boxes[f, 3] - boxes[f, 2] + 1, 0)
        return boxes, total, down
    for f in range(f_count):
        xmin = np.inf
        xmax = -np.inf
        ymin = np.inf
        ymax = -np.inf
        for k in range(corners):
            v = faces[f, k]
            xmin = min(xmin, g[v, 0])
            xmax = max(xmax, g[v, 0])
            if corners == 3:
                ymin = min(ymin, g[v, 1])
                ymax = max(ymax, g[v, 1])
        x0 = max(0, int(np.ceil(xmin)))
        if corners == 2:
            # Half-open [min u, max u): a vertex shared by two edges is hit once.
            x1 = min(nu - 1, int(np.ceil(xmax)) - 1)
            y0 = 0
            y1 = 0
        else:
            x1 = min(nu - 1, int(np.floor(xmax)))
            y0 = max(0, int(np.ceil(ymin)))
            y1 = min(nv - 1, int(np.floor(ymax)))
        boxes[f, 0] = x0
        boxes[f, 1] = x1
        boxes[f, 2] = y0
        boxes[f, 3] = y1
        if x0 <= x1 and y0 <= y1:
            total += (x1 - x0 + 1) * (y1 - y0 + 1)
    return boxes, total, down


@njit(cache=True)
def rasterise(g, h, faces, nu, nv):
    """All hits of one shape: (rays, heights, facets, n, entering_per_facet).

    g : (s, d-1) grid coordinates, h : (s,) heights, faces : (f, d).
    """
    boxes, capacity, _ = candidate_boxes(g, faces, nu, nv)
    rays, heights, facets, n, entering, planes = _rasterise_boxes(g, h, faces, nu, nv, boxes, capacity)
    if faces.shape[1] == 3:
        heights = np.empty(n)
        for k in range(n):
            heights[k] = facet_height(planes, facets[k], rays[k], nu)
    return rays, heights, facets, n, entering


@njit(cache=True, inline="always")
def facet_height(planes, f, ray, nu):
    """The height of facet f's plane at a ray, as ``hx x + hy y + hc`` (grid units)."""
    y = ray // nu
    x = ray - y * nu
    return planes[f, 0] * x + planes[f, 1] * y + planes[f, 2]


# Every 3D edge function value is a multiple of 2^-32 (snapped coordinates):
# e > 0 is e >= 2^-32, and the fill rule's test one comparison.
_EDGE_QUANTUM = 2.0 ** -32


@njit(cache=True, inline="always")
def facet_edges(g, h, faces, f, planes):
    """Triangle f's three edge functions, each as (A, B, C, q): a grid point
    (x, y) is inside when A x + B y + C >= q for all three (q is 0 on a top or
    left edge, 2^-32 on the others: the top-left rule; inf for a facet seen
    edge-on, which covers no point), and whether it faces down. Writes its
    height plane to ``planes[f]`` (:func:`facet_height`)."""
    a = faces[f, 0]
    b = faces[f, 1]
    c = faces[f, 2]
    area2 = (g[b, 0] - g[a, 0]) * (g[c, 1] - g[a, 1]) - (g[b, 1] - g[a, 1]) * (g[c, 0] - g[a, 0])
    # The projected area has the sign of n . d_p (the frame is right-handed);
    # a facet seen edge-on (area 0) covers no point.
    down = area2 < 0.0
    live = area2 != 0.0
    orient = -1.0 if down else 1.0
    A0, B0, C0, t0 = _edge_coefficients(g, b, c, orient)  # opposite a
    A1, B1, C1, t1 = _edge_coefficients(g, c, a, orient)  # opposite b
    A2, B2, C2, t2 = _edge_coefficients(g, a, b, orient)  # opposite c
    # Height as a linear function: barycentric weights are e_i / (2 area).
    # (numba's division checks for 0: an edge-on facet divides by 1 and keeps nothing.)
    inv = 1.0 / (orient * area2 if live else 1.0)
    planes[f, 0] = (A0 * h[a] + A1 * h[b] + A2 * h[c]) * inv
    planes[f, 1] = (B0 * h[a] + B1 * h[b] + B2 * h[c]) * inv
    planes[f, 2] = (C0 * h[a] + C1 * h[b] + C2 * h[c]) * inv
    # Inside: e > 0, or e == 0 on a top or left edge (the top-left rule).
    q0 = 0.0 if t0 else _EDGE_QUANTUM
    q1 = 0.0 if t1 else _EDGE_QUANTUM
    q2 = 0.0 if t2 else _EDGE_QUANTUM
    q0 = q0 if live else np.inf
    return A0, B0, C0, q0, A1, B1, C1, q1, A2, B2, C2, q2, down


@njit(cache=True, inline="always")
def walk_start(x0, x1, y0, A0, B0, C0, A1, B1, C1, A2, B2, C2, row_length):
    """The state of a walk over a candidate box's points, row by row, and
    the steps it takes: (e0, e1, e2, ray, column, back0, back1, back2, span,
    skip). The edge functions are stepped by A per point and by B - width A
    back to the next row's start: exact (multiples of 2^-32 far below 2^53),
    so the same values as A x + B y + C. Stepped by arithmetic, not branches
    (LLVM turns a select into a branch), with unsigned indices (no
    negative-index wrap-around)."""
    width = x1 - x0 + 1
    span = np.uint64(width)
    return (A0 * x0 + (B0 * y0 + C0), A1 * x0 + (B1 * y0 + C1), A2 * x0 + (B2 * y0 + C2),
            np.uint64(y0) * row_length + np.uint64(x0), np.uint64(0),
            B0 - width * A0, B1 - width * A1, B2 - width * A2, span, row_length - span)


@njit(cache=True, inline="always")
def walk_step(e0, e1, e2, ray, column, A0, A1, A2, walk):
    """One step of :func:`walk_start`'s walk: the next point's (e0, e1, e2, ray, column)."""
    back0, back1, back2, span, skip = walk[5], walk[6], walk[7], walk[8], walk[9]
    column += np.uint64(1)
    wrapped = column == span
    step = np.float64(wrapped)
    jump = np.uint64(wrapped)
    return (e0 + A0 + step * back0, e1 + A1 + step * back1, e2 + A2 + step * back2,
            ray + np.uint64(1) + jump * skip, column - jump * span)


@njit(cache=True)
def _rasterise_boxes(g, h, faces, nu, nv, boxes, capacity):
    """:func:`rasterise` over given candidate boxes (a facet with an empty box is
    skipped; ``capacity`` bounds the hits).

    Returns (rays, heights, facets, n, entering, planes). In 3D the heights
    are left to the caller, who may need only some of them (``heights`` is
    empty): ``planes`` (f, 3) holds each covering facet's height as
    ``hx x + hy y + hc`` in grid units (:func:`facet_height`). In 2D ``heights``
    holds the hits' heights and ``planes`` is empty."""
    f_count, corners = faces.shape
    rays = np.empty(capacity, np.int32)
    heights = np.empty(capacity if corners == 2 else 0)
    facets = np.empty(capacity, np.int32)
    entering = np.zeros(f_count, np.bool_)
    planes = np.empty((f_count if corners == 3 else 0, 3))
    if corners == 2:
        n = 0
        for f in range(f_count):
            x0, x1 = boxes[f, 0], boxes[f, 1]
            if x0 > x1:
                continue
            a = faces[f, 0]
            b = faces[f, 1]
            ga = g[a, 0]
            gb = g[b, 0]
            # An edge running in +u has its outward normal pointing down.
            entering[f] = gb > ga
            slope = (h[b] - h[a]) / (gb - ga)
            for i in range(x0, x1 + 1):
                rays[n] = i
                heights[n] = h[a] + slope * (i - ga)
                facets[n] = f
                n += 1
        return rays, heights, facets, n, entering, planes
    # Branch-free on purpose: a shape's facets differ in box size and
    # orientation, so every data-dependent branch is a coin flip the CPU pays
    # for (the same loop over one shape repeated ran 1.3 to 2.5x faster than
    # over the shapes of a batch). One flat loop over each box's points
    # (:func:`walk_start`), the fill rule as one comparison per edge, the slot
    # written always and kept when inside (n <= the points tested so far < capacity).
    n = np.uint64(0)
    row_length = np.uint64(nu)
    for f in range(f_count):
        x0, x1, y0, y1 = boxes[f, 0], boxes[f, 1], boxes[f, 2], boxes[f, 3]
        # Most facets of a fine surface cover no grid point at all.
        if x0 > x1 or y0 > y1:
            continue
        A0, B0, C0, q0, A1, B1, C1, q1, A2, B2, C2, q2, down = facet_edges(g, h, faces, f, planes)
        entering[f] = down
        walk = walk_start(x0, x1, y0, A0, B0, C0, A1, B1, C1, A2, B2, C2, row_length)
        e0, e1, e2, ray, column = walk[0], walk[1], walk[2], walk[3], walk[4]
        for _ in range((x1 - x0 + 1) * (y1 - y0 + 1)):
            inside = (e0 >= q0) & (e1 >= q1) & (e2 >= q2)
            rays[n] = ray
            facets[n] = f
            n += np.uint64(inside)
            e0, e1, e2, ray, column = walk_step(e0, e1, e2, ray, column, A0, A1, A2, walk)
    return rays, heights, facets, np.int64(n), entering, planes


@njit(cache=True, inline="always")
def sort_ray(sorted_heights, sorted_facets, start, stop):
    """Sort one ray's hits [start, stop) by height, their facets with them, in place.
    Rays cross a closed surface a handful of times: insertion sort wins."""
    for j in range(start + 1, stop):
        hj = sorted_heights[j]
        fj = sorted_facets[j]
        i = j - 1
        while i >= start and sorted_heights[i] > hj:
            sorted_heights[i + 1] = sorted_heights[i]
            sorted_facets[i + 1] = sorted_facets[i]
            i -= 1
        sorted_heights[i + 1] = hj
        sorted_facets[i + 1] = fj


@njit(cache=True)
def _sort_by_ray(rays, heights, facets, n, ray_count, min_sorted):
    """Counting sort by ray, then insertion sort by height within each ray
    that has at least ``min_sorted`` hits (the others keep their order)."""
    offsets = np.zeros(ray_count + 1, np.int64)
    for k in range(n):
        offsets[rays[k] + 1] += 1
    for r in range(ray_count):
        offsets[r + 1] += offsets[r]
    cursor = offsets[:-1].copy()
    sorted_heights = np.empty(n)
    sorted_facets = np.empty(n, np.int32)
    for k in range(n):
        r = rays[k]
        j = cursor[r]
        sorted_heights[j] = heights[k]
        sorted_facets[j] = facets[k]
        cursor[r] += 1
    for r in range(ray_count):
        start = offsets[r]
        stop = offsets[r + 1]
        if stop - start < min_sorted:
            continue
        sort_ray(sorted_heights, sorted_facets, start, stop)
    return offsets, sorted_heights, sorted_facets


@njit(cache=True)
def cast_one(plane, h, faces, counts, min_sorted):
    g, lo, step, cell_area = grid_setup(plane, counts)
    nu = counts[0]
    nv = counts[1] if counts.size > 1 else 1
    if cell_area <= 0.0:
        return (np.zeros(nu * nv + 1, np.int64), np.empty(0), np.empty(0, np.int32),
                np.zeros(faces.shape[0], np.bool_), lo, step, 0.0)
    rays, heights, facets, n, entering = rasterise(g, h, faces, nu, nv)
    offsets, sorted_heights, sorted_facets = _sort_by_ray(rays, heights, facets, n, nu * nv, min_sorted)
    return offsets, sorted_heights, sorted_facets, entering, lo, step, cell_area


@njit(cache=True)
def _overlap_sweep(offsets, heights, facets, entering):
    """Sum over rays of the length where depth >= 2 (rays with fewer than 4
    hits are skipped: they cannot reach depth 2 and may be unsorted)."""
    total = 0.0
    for r in range(offsets.size - 1):
        if offsets[r + 1] - offsets[r] < 4:
            continue
        total = add_deep_lengths(total, heights, facets, offsets[r], offsets[r + 1], entering)
    return total


@njit(cache=True, inline="always")
def add_deep_lengths(total, heights, facets, start, stop, entering):
    """``total`` plus one ray's lengths at depth >= 2, its hits [start, stop)
    sorted by height (``entering`` per facet: +1 in, -1 out)."""
    depth = 0
    previous = 0.0
    for k in range(start, stop):
        if depth >= 2:
            total += heights[k] - previous
        depth += 1 if entering[facets[k]] else -1
        previous = heights[k]
    return total


@njit(cache=True)
def _support_sweep(offsets, heights, facets, risky):
    """Sum over rays of z - z_below for every risky hit (z_below: the hit
    below it, or the plate at height 0)."""
    total = 0.0
    for r in range(offsets.size - 1):
        below = 0.0
        for k in range(offsets[r], offsets[r + 1]):
            if risky[facets[k]]:
                total += heights[k] - below
            below = heights[k]
    return total


@njit(parallel=True, cache=True)
def overlap_batch(plane, heights, faces, counts):
    """The overlap of each shape from grid-plane coordinates computed outside
    (NumPy); the reference of :func:`energies.overlap_cast._overlap_batch_rows`."""
    P = plane.shape[0]
    out = np.zeros(P)
    for p in prange(P):
        # Depth 2 needs two entries before two exits: rays with fewer than
        # 4 hits add nothing, so they need no sorting.
        offsets, hs, fs, entering, lo, step, cell_area = cast_one(plane[p], heights[p], faces, counts, 4)
        if cell_area > 0.0:
            out[p] = cell_area * _overlap_sweep(offsets, hs, fs, entering)
    return out


@njit(parallel=True, cache=True)
def support_batch(plane, heights, faces, counts, risky):
    P = plane.shape[0]
    out = np.zeros(P)
    for p in prange(P):
        offsets, hs, fs, entering, lo, step, cell_area = cast_one(plane[p], heights[p], faces, counts, 0)
        if cell_area > 0.0:
            out[p] = cell_area * _support_sweep(offsets, hs, fs, risky[p])
    return out
