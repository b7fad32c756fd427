"""PrusaSlicer 2.5's bridge regions on the support model's grid of columns.

Which flat overhangs PrusaSlicer 2.5.2 bridges instead of supporting, read on
the sorted hits of a ray grid (energies.support's columns): the rules, and how
they were checked against the slicer's G-code, are in the docstring of
:func:`bridge_regions` and in docs/bench/support_model.md. Compiled with numba
(``cache=True``); called per shape from the support kernel's ``prange``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["bridge_regions", "step", "layer_of", "AIR", "SAME", "ANCHOR"]

# Directions of the bridge test lines on the grid (each walked both ways): the
# axes, the diagonals and a few rational slopes, since the grid is twisted
# about d_p (energies.raygrid): a world axis is within 2 degrees of one.
_DIRECTIONS = np.array([[1, 0], [0, 1], [1, 1], [1, -1], [2, 1], [1, 2], [2, -1], [1, -2], [3, -2], [2, 3]], np.int64)

#: What a neighbouring column is to a bottom at height z: empty there, the
#: same flat bottom going on, or material one layer below (an anchor).
AIR = 0
SAME = 1
ANCHOR = 2
#: Neighbours of a cell: the four sides first, then the corners.
_NEIGHBOURS = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, -1), (1, -1), (-1, 1))
#: Bins of the anchored edges' directions (15 degrees).
_BINS = 12
#: A bridged region whose edges in the air cross its direction at no more
#: than this fraction of their cells runs along it (the rest is staircase).
_ALONG_ONLY = 0.2
#: Anchored cells of a region tested for spanning lines, at most.
_SPAN_TESTS = 16
#: Bottoms this close to a slicing plane (in layers) are on it.
_ON_PLANE = 1e-6
#: Smaller flat regions (cells) are left supported: narrower than PrusaSlicer's
#: perimeters at the usual grid, they have no bridge infill.
_MIN_REGION = 4


@njit(cache=True)
def layer_of(z, layer):
    """The slicer's layer in which a bottom at height z (above the plate)
    first appears. PrusaSlicer slices layer k at its middle, (k + 1/2) x
    layer (first layer as thick as the rest), so a bottom between two slicing
    planes shows first in the layer of the plane above it. Two bottom hits
    are one flat region only if they share that layer: a cap that dips a
    tenth of a layer through a plane splits into two regions (and the lower
    one, off the stem, is supported: measured on PrusaSlicer 2.5.2). A
    bottom on a plane (within a millionth of a layer: the rounding of the
    ray hits) belongs to that plane's layer, so a flat bottom never splits
    by rounding alone."""
    return np.ceil(z / layer - 0.5 - _ON_PLANE)


@njit(cache=True)
def step(offsets, heights, facets, entering, ray, z, layer):
    """One step of a walk along a flat bottom at height z into column ``ray``:
    (ANCHOR, -1) where that column has material on the slicing plane of the
    layer below z's layer (:func:`layer_of`), (SAME, k) where it has a
    bottom hit k in z's layer (the flat region goes on), else (AIR, -1)."""
    # One pass up the column: material on the plane below makes it an anchor;
    # else a bottom hit between that plane and the next continues the region.
    below_plane = (layer_of(z, layer) - 0.5) * layer
    above_plane = below_plane + (1.0 + _ON_PLANE) * layer
    depth = 0
    below = True
    for k in range(offsets[ray], offsets[ray + 1]):
        hz = heights[k]
        if below and hz > below_plane:
            if depth > 0:
                return ANCHOR, -1
            below = False
        if hz > above_plane:
            break
        if entering[facets[k]]:
            if depth == 0 and not below:
                return SAME, k
            depth += 1
        else:
            depth -= 1
    if below and depth > 0:
        return ANCHOR, -1
    return AIR, -1


@njit(cache=True)
def _walk(offsets, heights, facets, entering, local, label, region, nu, nv, x, y, dx, dy, z, layer, through):
    """Step from cell (x, y) along (dx, dy) while the columns are in state
    ``through`` (for SAME: in ``region``); the state of the first other
    column (AIR off the grid) and whether that one is a hit of ``region``."""
    x += dx
    y += dy
    while 0 <= x < nu and 0 <= y < nv:
        state, k = step(offsets, heights, facets, entering, y * nu + x, z, layer)
        inside = state == SAME and local[k] >= 0 and label[local[k]] == region
        if state != through or (through == SAME and not inside):
            return state, inside
        x += dx
        y += dy
    return AIR, False


@njit(cache=True)
def _spans(offsets, heights, facets, entering, local, label, region, nu, nv, x0, y0, z, layer, directions):
    """Whether a bottom region at height z, anchored next to cell (x0, y0),
    has BridgeDetector lines with both ends anchored through that cell: some
    grid line goes from it through an anchor back into the same region (an
    anchor inside the region, as a stem under a cap), or through the region
    onto anchors both ways (a span between two supports). A region resting
    on the layer below along one edge only (a cantilever's arm, each band of
    a tilted bottom) has none: PrusaSlicer supports those."""
    for d in range(directions.shape[0]):
        for sign in (1, -1):
            dx = sign * directions[d, 0]
            dy = sign * directions[d, 1]
            if nv == 1 and dy != 0:
                continue  # 2D: a row of columns
            x = x0 + dx
            y = y0 + dy
            if not (0 <= x < nu and 0 <= y < nv):
                continue
            first = step(offsets, heights, facets, entering, y * nu + x, z, layer)[0]
            # Any line through an anchor inside the region comes back into it:
            # the axes and diagonals find it; the finer slopes are for spans.
            if first == ANCHOR and d < 4:
                state, inside = _walk(offsets, heights, facets, entering, local, label, region, nu, nv, x, y, dx, dy, z, layer, ANCHOR)
                if inside:
                    return True
            elif first == SAME and sign == 1:
                ahead = _walk(offsets, heights, facets, entering, local, label, region, nu, nv, x0, y0, dx, dy, z, layer, SAME)[0]
                if ahead == ANCHOR:
                    behind = _walk(offsets, heights, facets, entering, local, label, region, nu, nv, x0, y0, -dx, -dy, z, layer, SAME)[0]
                    if behind == ANCHOR:
                        return True
    return False


@njit(cache=True)
def _flood_steps(offsets, heights, facets, entering, ray_of, local, label, region, queue, size, steps, nu, nv, layer, limit):
    """Multi-source flood inside one region from the ``size`` hits in
    ``queue`` (steps 0), up to ``limit`` steps: grid steps to the nearest
    (``label`` and ``steps`` by slot, ``local`` maps hits to slots)."""
    head = 0
    while head < size:
        k = queue[head]
        head += 1
        if steps[local[k]] + 1.5 >= limit:
            continue
        ray = ray_of[k]
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            if nv == 1 and dy != 0:
                continue  # 2D: a row of columns
            x = ray % nu + dx
            y = ray // nu + dy
            if 0 <= x < nu and 0 <= y < nv:
                state, nxt = step(offsets, heights, facets, entering, y * nu + x, heights[k], layer)
                if state == SAME and local[nxt] >= 0 and label[local[nxt]] == region and steps[local[nxt]] < 0:
                    steps[local[nxt]] = steps[local[k]] + 1
                    queue[size] = nxt
                    size += 1


@njit(cache=True)
def bridge_regions(offsets, heights, facets, entering, ray_of, flat, nu, nv, du, dv, layer, perimeter, band):
    """PrusaSlicer 2.5's bridges on the grid: (P,) bool, the bottom hits that
    are bridged.

    Flat overhang hits are joined into regions (4-neighbouring columns whose
    bottoms lie in one slicer layer, :func:`layer_of`: PrusaSlicer bridges a
    bottom that is flat within a layer, not a tilted one, whose layers each
    add a band resting on the one below). A region with an anchor (a neighbour with
    material one layer below) is a bridge: BridgeDetector's test lines span
    the anchors' bounding box, so a region that rests on the layer below along
    an edge always has lines with both ends anchored, along that edge. The
    bridge direction is the most common direction of the anchored edges. The perimeters
    (``perimeter`` wide) along the region's edges in the air stay supported
    (a closed or bent overhanging perimeter is no bridge), and so does a
    ``band`` inside them along the edges that cross the direction by more
    than 30 degrees (PrusaSlicer's SUPPORT_MATERIAL_MARGIN along unsupported
    bridge edges). A region whose edges in the air all run along the
    direction (a slab between two supports) is bridged whole.
    """
    n = heights.size
    bridged = np.zeros(n, np.bool_)
    # Per-region work arrays hold the flat hits only (a few per cent of all):
    # ``local`` maps a hit to its slot.
    local = -np.ones(n, np.int32)
    m = 0
    for k in range(n):
        if flat[k]:
            local[k] = m
            m += 1
    label = -np.ones(m, np.int64)
    queue = np.empty(m, np.int64)
    members = np.empty(m, np.int64)
    queue2 = np.empty(m, np.int64)
    anchored = np.empty(m, np.int64)
    to_air = np.empty(m, np.int64)
    to_cross = np.empty(m, np.int64)
    nx = np.zeros(m)
    ny = np.zeros(m)
    air = np.zeros(m, np.bool_)
    side = np.sqrt(du * dv)
    histogram = np.zeros(_BINS)
    for start in range(n):
        if not flat[start] or label[local[start]] >= 0:
            continue
        # Flood the region; note each member's anchor and air sides.
        count = 0
        label[local[start]] = start
        members[count] = start
        count += 1
        head = 0
        histogram[:] = 0.0
        anchors = 0
        n_anchored = 0
        sx = sy = sxx = syy = sxy = 0.0
        while head < count:
            k = members[head]
            head += 1
            ray = ray_of[k]
            x0 = ray % nu
            y0 = ray // nu
            j = local[k]
            ax = 0.0
            ay = 0.0
            edge = False
            anchored_next = False
            for i in range(8):
                dx, dy = _NEIGHBOURS[i]
                if nv == 1 and dy != 0:
                    continue  # 2D: a row of columns
                if i == 4 and not edge:
                    break  # inside the region: no normals to estimate, the corners are not needed
                x = x0 + dx
                y = y0 + dy
                state = AIR
                nxt = -1
                if 0 <= x < nu and 0 <= y < nv:
                    state, nxt = step(offsets, heights, facets, entering, y * nu + x, heights[k], layer)
                if state != SAME:
                    edge = True
                if state == ANCHOR and i < 4:
                    anchored_next = True
                # Normals from all eight neighbours (world units): four would
                # only give the grid's axes along a staircase edge.
                if state == ANCHOR:
                    ax += dx * du
                    ay += dy * dv
                elif state == AIR:
                    nx[j] += dx * du
                    ny[j] += dy * dv
                    if dx == 0 or dy == 0:
                        air[j] = True
                elif (dx == 0 or dy == 0) and flat[nxt] and label[local[nxt]] < 0 and layer_of(heights[nxt], layer) == layer_of(heights[start], layer):
                    label[local[nxt]] = start
                    members[count] = nxt
                    count += 1
            if anchored_next:
                anchored[n_anchored] = k
                n_anchored += 1
            norm = np.sqrt(ax * ax + ay * ay)
            if norm > 0.0:
                # The anchored edge runs across its normal; angles mod 180 degrees.
                angle = (np.arctan2(ay, ax) + 0.5 * np.pi) % np.pi
                histogram[int(angle / np.pi * _BINS) % _BINS] += 1.0
                anchors += 1
                px = x0 * du
                py = y0 * dv
                sx += px
                sy += py
                sxx += px * px
                syy += py * py
                sxy += px * py
        if count < _MIN_REGION:
            continue
        # Only now is the region whole: test its anchored cells for spanning
        # lines. Where lines span, nearly every anchored cell has one, so up
        # to _SPAN_TESTS of them, spread along the list, decide (a one-sided
        # region, the common case on meshes, would otherwise pay them all).
        spans = False
        stride = max(1, n_anchored // _SPAN_TESTS)
        for i in range(0, n_anchored, stride):
            k = anchored[i]
            ray = ray_of[k]
            if _spans(offsets, heights, facets, entering, local, label, start, nu, nv, ray % nu, ray // nu, heights[start], layer, _DIRECTIONS):
                spans = True
                break
        if not spans:
            continue
        # The bridge direction. Anchors far apart (a slab between supports):
        # BridgeDetector's longest anchored lines join them, along their main
        # axis. Otherwise along the most common anchored edge direction (the
        # lines inside the anchor band run along it).
        mx = sx / anchors
        my = sy / anchors
        cxx = sxx / anchors - mx * mx
        cyy = syy / anchors - my * my
        cxy = sxy / anchors - mx * my
        spread = np.sqrt(0.25 * (cxx - cyy) ** 2 + cxy * cxy)
        major = 0.5 * (cxx + cyy) + spread
        minor = 0.5 * (cxx + cyy) - spread
        if major > 4.0 * max(minor, 0.0) and major > 0.0:
            angle = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)
        else:
            angle = (np.argmax(histogram) + 0.5) * np.pi / _BINS
        ax = np.cos(angle)
        ay = np.sin(angle)
        # Distances (in cells) from the edges in the air: the perimeters along
        # every such edge, and the band along those crossing the direction.
        size_all = 0
        size_cross = 0
        for i in range(count):
            k = members[i]
            j = local[k]
            to_air[j] = -1
            to_cross[j] = -1
            if air[j]:
                to_air[j] = 0
                queue[size_all] = k
                size_all += 1
                norm = np.sqrt(nx[j] * nx[j] + ny[j] * ny[j])
                if norm == 0.0 or abs(nx[j] * ax + ny[j] * ay) >= 0.5 * norm:
                    to_cross[j] = 0
                    queue2[size_cross] = k
                    size_cross += 1
        if size_cross <= _ALONG_ONLY * size_all:
            # The edges in the air run along the bridge (but for the grid's
            # staircase at the corners): their perimeters are straight
            # segments anchored at both ends, bridges themselves.
            for i in range(count):
                bridged[members[i]] = True
            continue
        _flood_steps(offsets, heights, facets, entering, ray_of, local, label, start, queue, size_all, to_air, nu, nv, layer, perimeter / side)
        _flood_steps(offsets, heights, facets, entering, ray_of, local, label, start, queue2, size_cross, to_cross, nu, nv, layer, (perimeter + band) / side)
        for i in range(count):
            k = members[i]
            j = local[k]
            kept = (to_air[j] >= 0 and (to_air[j] + 0.5) * side < perimeter) or (
                to_cross[j] >= 0 and (to_cross[j] + 0.5) * side < perimeter + band
            )
            bridged[k] = not kept
    return bridged
