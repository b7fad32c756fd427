"""The self-intersection volume of a batch straight from the skinned vertices, compiled.

Each shape's grid-plane coordinates are computed in the compiled loop from its
vertices while they are in cache (NumPy's product builds a (P, s, d-1) array
first), the rasteriser of :mod:`energies.raygrid` casts its rays, and only the
rays with 4 or more hits, the only ones that can reach depth 2, are sorted and
swept. ``prange`` is the compiled loop over the batch, not a Python loop.

Only rays entered at least twice can reach depth 2, so in 3D each shape first
counts, for every ray, the down-facing facets that cover it, *without*
rasterising them: a facet-wise count of coverage is a winding number, and
summed over the down-facing facets the contributions of every edge shared by
two of them cancel, so only the silhouette edges of the down-facing region
are walked, row by row, into a per-row difference array
(:func:`_entering_counts`). The crossing rule (a row y counts for an edge
when y_low < y <= y_high, and for the grid points strictly left of the
crossing) reproduces the rasteriser's top-left fill rule point for point, and
every test is exact on the snapped coordinates, so the count is the number of
entering hits each ray gets. Then only the facets whose candidate box holds a
ray entered twice or more are rasterised, and only their hits on such rays are
kept: those rays get the same hits in the same order as a full cast, the others
add nothing (their depth never exceeds 1), and the volume is the same, bit for
bit. On the bunny proxy about 12 % of the rays are entered twice (the ears and
head over the body) and half the facets lie over them.

A closed surface is left as often as it is entered, so a ray entered k times
has exactly 2k hits: each kept ray gets that many slots up front and the
rasteriser writes each hit straight into its ray's slots, with no list of hits
to count and move by ray afterwards. A ray that gets more (an open surface)
sends the shape to the full cast. Most kept rays never reach depth 2 (the
swarm's shapes rarely overlap at all): a ray is sorted and swept only when,
just above one of its entries, the entries at or below it outnumber the exits
by two, which for 4 hits is "both entries below both exits"; the others would
add only zero-length pieces, which leave the sum the same, bit for bit. On the
swarm's batches of the reference workload the two cut the cast by a fifth.

Measured and not kept: a two-pass cast that counted by rasterising every
down-facing facet (half the facets); that counting pass cost as much as it saved.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .ray_kernels import add_deep_lengths, candidate_boxes, facet_edges, facet_height, rasterise, snap_axis, sort_ray, walk_start, walk_step


@njit(cache=True)
def _plane_coordinates(W, count, axes):
    """(count, d-1) grid-plane coordinates of the first ``count`` rows of W
    (s', d): ``W[:count] @ axes.T``, written out per row."""
    k, d = axes.shape
    plane = np.empty((count, k))
    for i in range(count):
        for a in range(k):
            total = 0.0
            for b in range(d):
                total += W[i, b] * axes[a, b]
            plane[i, a] = total
    return plane


@njit(cache=True)
def _grid_from_rows(W, count, axes, counts):
    """:func:`grid_setup` of :func:`_plane_coordinates`, the same values bit for
    bit, one axis at a time over a contiguous column (the products, the
    divisions and the rounding vectorise; the two passes interleaved them)."""
    k, d = axes.shape
    lo = np.empty(k)
    step = np.empty(k)
    g = np.empty((count, k))
    column = np.empty(count)
    cell_area = 1.0
    for a in range(k):
        if d == 3:
            e0, e1, e2 = axes[a, 0], axes[a, 1], axes[a, 2]
            for i in range(count):
                # The sum in :func:`_plane_coordinates`' order, from 0.
                total = 0.0
                total += W[i, 0] * e0
                total += W[i, 1] * e1
                total += W[i, 2] * e2
                column[i] = total
        else:
            for i in range(count):
                total = 0.0
                for b in range(d):
                    total += W[i, b] * axes[a, b]
                column[i] = total
        lo[a], step[a] = snap_axis(column, counts[a], g, a)
        cell_area *= step[a]
    return g, lo, step, cell_area


@njit(cache=True, inline="always")
def _kept_rays(rays, n, ray_count):
    """The rays with at least 4 hits, the only ones that can reach depth 2:
    (hits per ray, each ray's first slot among the kept hits, the kept rays,
    their number, their hits' total). Selects instead of branches: kept or
    not is a coin flip along a row."""
    per_ray = np.zeros(ray_count, np.int64)
    for k in range(n):
        per_ray[rays[k]] += 1
    cursor = np.empty(ray_count, np.int64)
    kept_rays = np.empty(ray_count, np.int64)
    kept = 0
    rays_kept = 0
    for r in range(ray_count):
        keep = per_ray[r] >= 4
        cursor[r] = kept
        kept += per_ray[r] if keep else 0
        kept_rays[rays_kept] = r
        rays_kept += np.int64(keep)
    return per_ray, cursor, kept_rays, rays_kept, kept


@njit(cache=True, inline="always")
def _sweep_kept(sorted_heights, sorted_facets, per_ray, kept_rays, rays_kept, entering):
    """Sort each kept ray's hits and sum its lengths at depth >= 2."""
    total = 0.0
    start = 0
    for i in range(rays_kept):
        stop = start + per_ray[kept_rays[i]]
        sort_ray(sorted_heights, sorted_facets, start, stop)
        total = add_deep_lengths(total, sorted_heights, sorted_facets, start, stop, entering)
        start = stop
    return total


@njit(cache=True)
def _overlap_of_hits(rays, heights, facets, n, ray_count, entering):
    """:func:`_sort_by_ray` then :func:`_overlap_sweep`, for the rays with at least
    4 hits only (the others cannot reach depth 2): most rays of a shape cross
    its surface twice, and their hits are neither moved nor sorted. The kept
    rays get the same hits in the same order, so the sum is the same, bit for bit."""
    per_ray, cursor, kept_rays, rays_kept, kept = _kept_rays(rays, n, ray_count)
    # Hits of the other rays go to a spare slot at the end.
    sorted_heights = np.empty(kept + 1)
    sorted_facets = np.empty(kept + 1, np.int32)
    for k in range(n):
        r = rays[k]
        keep = per_ray[r] >= 4
        j = cursor[r] if keep else kept
        sorted_heights[j] = heights[k]
        sorted_facets[j] = facets[k]
        cursor[r] += np.int64(keep)
    return _sweep_kept(sorted_heights, sorted_facets, per_ray, kept_rays, rays_kept, entering)


def edge_table(faces: np.ndarray) -> tuple[np.ndarray, ...]:
    """The undirected edges of triangles and the facets on them, for :func:`_entering_counts`.

    Returns
    -------
    edges : (e, 2) int64, each edge's two vertices, lower index first
    twins : (e, 2) int64, the two facets of an edge they run along in opposite
        directions (a closed, consistently oriented surface has only such
        edges), or -1 where the edge has other than two facets or two running
        the same way (then ``offsets`` and below give them)
    sign : (e,) int64, +1 where ``twins[:, 0]`` runs from the lower to the higher
        vertex index, -1 where it runs the other way
    offsets : (e + 1,) int64; every facet on edge i is ``incident[offsets[i]:offsets[i+1]]``
    incident : (h,) int64 facet of each half-edge
    forward : (h,) bool, True where that facet runs along the edge from its
        lower to its higher vertex index
    """
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    corners = faces.shape[1]
    start = faces.ravel()
    stop = np.roll(faces, -1, axis=1).ravel()
    low, high = np.minimum(start, stop), np.maximum(start, stop)
    key = low * (int(faces.max(initial=0)) + 1) + high
    order = np.argsort(key, kind="stable")
    _, first = np.unique(key[order], return_index=True)
    edges = np.stack([low[order][first], high[order][first]], axis=1)
    offsets = np.append(first, len(order)).astype(np.int64)
    incident = (order // corners).astype(np.int64)
    forward = (start < stop)[order]
    paired = np.diff(offsets) == 2
    second = np.minimum(first + 1, len(order) - 1)
    paired &= forward[first] != forward[second]
    twins = np.where(paired[:, None], np.stack([incident[first], incident[second]], axis=1), -1)
    sign = np.where(forward[first], 1, -1).astype(np.int64)
    return edges, twins, sign, offsets, incident, forward


@njit(cache=True)
def _entering_differences(g, down, table, nu, nv):
    """(nv, nu + 1) int32 differences along each row whose running sums are,
    for each ray, the number of down-facing facets (``down``: projected area
    < 0, as :func:`rasterise` decides) covering it by the top-left rule, from
    the silhouette edges alone (``table``: :func:`edge_table`).

    A facet's coverage is its winding number: the signed number of its edges
    crossing the row strictly right of the point, where an edge crosses row y
    when y_low < y <= y_high. That is the top-left rule exactly (left and top
    edges in, right and bottom edges out, the same at vertices); summed over
    the down-facing facets, an edge between two of them cancels. Every test is
    on the snapped grid coordinates, where products and differences are exact.
    """
    edges, twins, sign_of_first, offsets, incident, forward = table
    # Down-facing facets run clockwise in the grid plane; each edge's net
    # multiplicity along lower -> higher index (0 inside the region), without
    # branches (which facets face down is a coin flip along the silhouette);
    # the silhouette edges are gathered first.
    edge_count = edges.shape[0]
    silhouette = np.empty(edge_count, np.int64)
    nets = np.empty(edge_count, np.int64)
    m = 0
    for e in range(edge_count):
        f0, f1 = twins[e, 0], twins[e, 1]
        if f0 >= 0:
            net = sign_of_first[e] * (np.int64(down[f0]) - np.int64(down[f1]))
        else:
            net = 0
            for k in range(offsets[e], offsets[e + 1]):
                net += np.int64(down[incident[k]]) * (2 * np.int64(forward[k]) - 1)
        silhouette[m] = e
        nets[m] = net
        m += np.int64(net != 0)
    counts = np.zeros((nv, nu + 1), np.int32)
    for q in range(m):
        e = silhouette[q]
        net = nets[q]
        i, j = edges[e, 0], edges[e, 1]
        if g[i, 1] == g[j, 1]:
            continue  # horizontal: crosses no row
        # A clockwise boundary running down passes right of the points inside.
        if g[j, 1] > g[i, 1]:
            lo, hi, sign = i, j, -net
        else:
            lo, hi, sign = j, i, net
        xl, yl = g[lo, 0], g[lo, 1]
        dx, dy = g[hi, 0] - xl, g[hi, 1] - yl
        for y in range(max(0, int(np.floor(yl)) + 1), min(nv - 1, int(np.floor(g[hi, 1]))) + 1):
            # Points x with t - dy (x - xl) > 0 lie strictly left of the crossing;
            # the division only guesses the first one that does not, the exact
            # test settles it.
            t = dx * (y - yl)
            k = min(max(int(np.ceil(xl + t / dy)), 0), nu)
            while k > 0 and not (t - dy * ((k - 1) - xl) > 0.0):
                k -= 1
            while k < nu and t - dy * (k - xl) > 0.0:
                k += 1
            counts[y, 0] += sign
            counts[y, k] -= sign
    return counts


@njit(cache=True)
def _entering_counts(g, down, table, nu, nv):
    """(nv, nu + 1) int32 whose first nu columns count, for each ray, the
    down-facing facets covering it: the running sums of :func:`_entering_differences`
    (the cast sums them as it reads them, :func:`_slots_of_rays`)."""
    counts = _entering_differences(g, down, table, nu, nv)
    for y in range(nv):
        running = 0
        for x in range(nu + 1):
            running += counts[y, x]
            counts[y, x] = running
    return counts


@njit(cache=True)
def _all_finite(g):
    for i in range(g.shape[0]):
        for a in range(g.shape[1]):
            if not np.isfinite(g[i, a]):
                return False
    return True


@njit(cache=True, inline="always")
def _slots_of_rays(differences, nu, nv):
    """Room for the hits of every ray entered at least twice (its entries are
    the running sums of :func:`_entering_differences` along its row): a closed
    surface is left as often as it is entered, so such a ray gets 2 x its
    entries (the others none). Returns (first slot of each ray, (nu nv + 1,); those
    rays, in order; their number; the summed-area table of their mask,
    (nv + 1, nu + 1), so that a facet's box is tested in O(1))."""
    ray_count = nu * nv
    first = np.empty(ray_count + 1, np.int64)
    rays = np.empty(ray_count, np.int64)
    summed = np.zeros((nv + 1, nu + 1), np.int32)
    slots = 0
    m = 0
    # Selects instead of branches: kept or not is a coin flip along a row.
    for y in range(nv):
        row = 0
        entries = 0
        for x in range(nu):
            entries += differences[y, x]
            keep = entries >= 2
            r = y * nu + x
            first[r] = slots
            slots += 2 * entries if keep else 0
            rays[m] = r
            m += np.int64(keep)
            row += np.int32(keep)
            summed[y + 1, x + 1] = summed[y, x + 1] + row
    first[ray_count] = slots
    return first, rays, m, summed


@njit(cache=True, inline="always")
def _facets_over(boxes, summed):
    """The facets whose candidate box holds a kept ray, in order, and their number.
    An empty box (x0 = x1 + 1 or y0 = y1 + 1) sums to 0, so no branch is needed."""
    f_count = boxes.shape[0]
    kept = np.empty(f_count, np.int64)
    k = 0
    for f in range(f_count):
        x0, x1, y0, y1 = boxes[f, 0], boxes[f, 1], boxes[f, 2], boxes[f, 3]
        inside = summed[y1 + 1, x1 + 1] - summed[y0, x1 + 1] - summed[y1 + 1, x0] + summed[y0, x0]
        kept[k] = f
        k += np.int64(inside > 0)
    return kept, k


@njit(cache=True, inline="always")
def _rasterise_into_slots(g, h, faces, nu, boxes, kept, k, first):
    """Rasterise the kept facets, each hit on a kept ray written straight into
    that ray's slots (no list of hits to count and move by ray afterwards).
    Returns (the facet in each slot, the hits each ray got, the facets' height
    planes). A ray may get more hits than its room (an open surface): its
    count says so, and the extra hits went to a spare slot."""
    f_count = faces.shape[0]
    slots = first[first.size - 1]
    slot_facet = np.empty(slots + 1, np.int32)
    count = np.zeros(first.size - 1, np.int64)
    planes = np.empty((f_count, 3))
    spare = np.uint64(slots)
    row_length = np.uint64(nu)
    for i in range(k):
        f = kept[i]
        x0, x1, y0, y1 = boxes[f, 0], boxes[f, 1], boxes[f, 2], boxes[f, 3]
        A0, B0, C0, q0, A1, B1, C1, q1, A2, B2, C2, q2, _ = facet_edges(g, h, faces, f, planes)
        walk = walk_start(x0, x1, y0, A0, B0, C0, A1, B1, C1, A2, B2, C2, row_length)
        e0, e1, e2, ray, column = walk[0], walk[1], walk[2], walk[3], walk[4]
        for _ in range((x1 - x0 + 1) * (y1 - y0 + 1)):
            inside = (e0 >= q0) & (e1 >= q1) & (e2 >= q2)
            c = count[ray]
            start = first[ray]
            # A ray without room (entered less than twice) keeps nothing.
            keep = inside & (c < first[ray + np.uint64(1)] - start)
            slot_facet[np.uint64(start + c) if keep else spare] = f
            count[ray] = c + np.int64(inside)
            e0, e1, e2, ray, column = walk_step(e0, e1, e2, ray, column, A0, A1, A2, walk)
    return slot_facet, count, planes


@njit(cache=True, inline="always")
def _deep_sum(slot_facet, count, planes, first, rays, m, down, nu):
    """:func:`_sweep_kept` over the slotted rays, in ray order: (the sum of
    their lengths at depth >= 2, False), or (0, True) when a ray got more hits
    than its room.

    A ray is sorted and swept only if its depth can reach 2 on an interval of
    positive length: just above some entry, the entries at or below it
    outnumber the exits at or below it by 2. The others would add only
    zero-length pieces (h - h = +0.0) to the sum, which leave it bit for bit
    the same. With two entries and two exits (most rays) that is: both entries
    below both exits."""
    heights = np.empty(slot_facet.size)
    total = 0.0
    for i in range(m):
        r = rays[i]
        if count[r] > first[r + 1] - first[r]:
            return 0.0, True
    for i in range(m):
        r = rays[i]
        n = count[r]
        if n < 4:
            continue  # depth 2 needs two entries before two exits
        start = first[r]
        stop = start + n
        if n == 4:
            top_entry = -np.inf
            low_exit = np.inf
            entries = 0
            for j in range(start, stop):
                hj = facet_height(planes, slot_facet[j], r, nu)
                heights[j] = hj
                entering = down[slot_facet[j]]
                entries += np.int64(entering)
                top_entry = max(top_entry, hj if entering else -np.inf)
                low_exit = min(low_exit, np.inf if entering else hj)
            if entries == 2 and not low_exit > top_entry:
                continue
        else:
            deepest = 0
            for j in range(start, stop):
                heights[j] = facet_height(planes, slot_facet[j], r, nu)
            for j in range(start, stop):
                depth = 0
                for q in range(start, stop):
                    depth += np.int64(heights[q] <= heights[j]) * (2 * np.int64(down[slot_facet[q]]) - 1)
                deepest = max(deepest, depth if down[slot_facet[j]] else 0)
            if deepest < 2:
                continue
        sort_ray(heights, slot_facet, start, stop)
        total = add_deep_lengths(total, heights, slot_facet, start, stop, down)
    return total, False


@njit(cache=True)
def _overlap_entered_twice(g, h, faces, nu, nv, table):
    """The overlap sum of one 3D shape, casting only at the rays entered at
    least twice (the module docstring says why it equals the full cast's), or
    the full cast's where a ray got more hits than a closed surface gives it."""
    boxes, _, down = candidate_boxes(g, faces, nu, nv)
    first, rays, m, summed = _slots_of_rays(_entering_differences(g, down, table, nu, nv), nu, nv)
    if m == 0:
        return 0.0
    kept, k = _facets_over(boxes, summed)
    slot_facet, count, planes = _rasterise_into_slots(g, h, faces, nu, boxes, kept, k, first)
    total, open_surface = _deep_sum(slot_facet, count, planes, first, rays, m, down, nu)
    if open_surface:
        rays, hs, fs, n, entering = rasterise(g, h, faces, nu, nv)
        return _overlap_of_hits(rays, hs, fs, n, nu * nv, entering)
    return total


@njit(parallel=True, cache=True)
def _overlap_batch_rows(V, count, axes, heights, faces, counts, table):
    """The overlap of each shape straight from its vertices: V (P, n >= count, d),
    of which the first ``count`` rows are the surface; each shape's grid-plane
    coordinates are computed in the compiled loop while its vertices are in
    cache (NumPy's product builds a (P, s, d-1) array first). In 3D with an
    edge table, only the rays entered twice are cast (a shape with a non-finite
    coordinate gets the full cast, as before)."""
    P = V.shape[0]
    out = np.zeros(P)
    culled = faces.shape[1] == 3 and table[0].shape[0] > 0
    for p in prange(P):
        g, lo, step, cell_area = _grid_from_rows(V[p], count, axes, counts)
        if cell_area > 0.0:
            nu = counts[0]
            nv = counts[1] if counts.size > 1 else 1
            if culled and _all_finite(g):
                out[p] = cell_area * _overlap_entered_twice(g, heights[p], faces, nu, nv, table)
            else:
                rays, hs, fs, n, entering = rasterise(g, heights[p], faces, nu, nv)
                out[p] = cell_area * _overlap_of_hits(rays, hs, fs, n, nu * nv, entering)
    return out


_NO_EDGES = (np.zeros((0, 2), np.int64), np.zeros((0, 2), np.int64), np.zeros(0, np.int64), np.zeros(1, np.int64),
             np.zeros(0, np.int64), np.zeros(0, np.bool_))


def overlap_batch_rows(V, count, axes, heights, faces, counts, edges=None):
    """(P,) doubly covered volume (area in 2D) of each shape: V (P, n >= count, d)
    whose first ``count`` rows are the surface, ``axes`` the grid plane's (d-1, d)
    frame rows, ``heights`` (P, count), ``faces`` (f, d) int64, ``counts`` the rays
    per side, ``edges`` the faces' :func:`edge_table` (3D; without it every ray is cast)."""
    table = _NO_EDGES if edges is None else edges
    return _overlap_batch_rows(V, count, axes, heights, faces, counts, table)
