"""Polygon-exact reference of PrusaSlicer 2.5's support rules, one shape at a time.

The same rules as the fast layer model (:mod:`energies.support`), on the
layers' polygons instead of a ray grid; it is the fast model's test oracle and
can re-rank final candidates, never an inner-loop term (about a second a shape).

Layers. The surface is cut at the middle of every layer, ``(k + 1/2) h``
above the plate. Each crossing triangle gives a segment between the points
where two of its edges cross the plane; segments are chained through those
edges (keyed by vertex pair, so the chaining is exact), and the loops are
unioned by Clipper with the even-odd rule (holes included).

Rules (SupportMaterial.cpp / BridgeDetector.cpp, tag version_2.5.2; Clipper
6.4.2 through pyclipper, the polygon library PrusaSlicer 2.5 uses):

* overhang of layer n: ``L_n - grow(L_{n-1}, h / tan(threshold + 1 deg))``,
  grown back by the same distance, clipped to ``L_n`` and minus ``L_{n-1}``;
  no minimum area;
* bridges (``bridges=True``): the fill area (``L_n`` inset by the perimeters)
  not over ``L_{n-1}`` is split into regions; a region is a bridge when, for
  some direction (every 5 degrees), lines one ``spacing`` apart across it,
  clipped to it grown by half a spacing, have both ends in its anchors (the
  region grown by a spacing, intersected with ``L_{n-1}``); its edges that do
  not lie on the layer below and cross the bridge direction keep
  ``1.5 mm`` of support. Straight overhanging perimeter segments whose two
  ends, extended by one perimeter width, lie on ``L_{n-1}`` are bridges too;
* the support under a layer's contact area goes down layer by layer, minus
  each layer's own polygons, so it stops on the model below or the plate.

Returned: the support volume (mm^3 at the slicer's scale) with the interface
term of the fast model (``interface_mm`` x contact area), and the contact
area; ``outline_mm`` grows each contact outward (outside the model) as the
fast model's outline term does. Not modelled, as in the fast model: the XY
gap to the model and the support pattern itself (that is the one global
calibration factor).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyclipper

from supportless.framework.errors import ConfigError

from .raygrid import print_frame

__all__ = ["ReferenceSupport", "reference_support", "layer_loops"]

#: Clipper integer units per mm (PrusaSlicer uses 1e6; 1e4 is ample at 0.2 mm layers).
UNITS = 1e4
#: Support kept along a bridge's unanchored edges (PrusaSlicer's SUPPORT_MATERIAL_MARGIN), mm.
SUPPORT_MARGIN_MM = 1.5
#: Opening that removes the pieces narrower than about one extrusion that the
#: bridges leave (PrusaSlicer prints no support for those: ApplySafetyOffset and
#: its support grid drop them; a slab between two pillars gets none), mm.
SAFETY_MM = 0.25


@dataclass(frozen=True)
class ReferenceSupport:
    """Support of one shape by the polygon reference (mm, mm^2, mm^3)."""

    volume_mm3: float  # columns plus interface
    column_mm3: float
    contact_mm2: float
    bridged_mm2: float
    layers: int


def layer_loops(vertices: np.ndarray, faces: np.ndarray, heights: np.ndarray) -> list[list[np.ndarray]]:
    """Closed loops (each (n, 2), in the first two coordinates) of the surface
    cut at each height (the third coordinate). Open chains (from open
    surfaces) are closed straight."""
    z = vertices[:, 2]
    out = []
    tri_z = z[faces]
    zmin, zmax = tri_z.min(axis=1), tri_z.max(axis=1)
    for level in heights:
        crossing = np.flatnonzero((zmin < level) & (zmax >= level))
        above = z >= level  # vertices exactly on the plane count as above (a consistent perturbation)
        neighbours: dict[tuple[int, int], list[tuple[int, int]]] = {}
        points: dict[tuple[int, int], np.ndarray] = {}
        for f in crossing:
            tri = faces[f]
            keys = []
            for a, b in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
                if above[a] != above[b]:
                    key = (a, b) if a < b else (b, a)
                    keys.append(key)
                    if key not in points:
                        za, zb = z[key[0]], z[key[1]]
                        t = (level - za) / (zb - za)
                        points[key] = vertices[key[0], :2] + t * (vertices[key[1], :2] - vertices[key[0], :2])
            if len(keys) == 2:
                neighbours.setdefault(keys[0], []).append(keys[1])
                neighbours.setdefault(keys[1], []).append(keys[0])
        loops = []
        seen: set = set()
        for start in neighbours:
            if start in seen:
                continue
            chain = [start]
            seen.add(start)
            previous, current = None, start
            while True:
                nxt = [k for k in neighbours[current] if k != previous and k not in seen]
                if not nxt:
                    break
                previous, current = current, nxt[0]
                chain.append(current)
                seen.add(current)
            if len(chain) >= 3:
                loops.append(np.array([points[k] for k in chain]))
        out.append(loops)
    return out


def _to_paths(loops) -> list:
    return [np.round(loop * UNITS).astype(np.int64).tolist() for loop in loops]


def _boolean(subject, clip, operation, fill=pyclipper.PFT_NONZERO):
    if not subject:
        return []
    pc = pyclipper.Pyclipper()
    pc.AddPaths(subject, pyclipper.PT_SUBJECT, True)
    if clip:
        pc.AddPaths(clip, pyclipper.PT_CLIP, True)
    return pc.Execute(operation, fill, fill)


def _grow(paths, distance_mm: float):
    if not paths or distance_mm == 0.0:
        return [list(p) for p in paths]
    po = pyclipper.PyclipperOffset(2.0, 0.25 * UNITS * 0.01)
    po.AddPaths(paths, pyclipper.JT_MITER, pyclipper.ET_CLOSEDPOLYGON)
    return po.Execute(distance_mm * UNITS)


def _grow_lines(lines, distance_mm: float):
    if not lines:
        return []
    po = pyclipper.PyclipperOffset()
    po.AddPaths(lines, pyclipper.JT_SQUARE, pyclipper.ET_OPENBUTT)
    return po.Execute(distance_mm * UNITS)


def _area(paths) -> float:
    return float(sum(pyclipper.Area(p) for p in paths)) / UNITS**2


def _clip_lines(lines, region):
    if not lines or not region:
        return []
    pc = pyclipper.Pyclipper()
    pc.AddPaths(lines, pyclipper.PT_SUBJECT, False)
    pc.AddPaths(region, pyclipper.PT_CLIP, True)
    tree = pc.Execute2(pyclipper.CT_INTERSECTION, pyclipper.PFT_NONZERO, pyclipper.PFT_NONZERO)
    return pyclipper.OpenPathsFromPolyTree(tree)


def _inside(point, region) -> bool:
    """Point in a Clipper region given as oriented outer and hole paths (nonzero)."""
    winding = 0
    for path in region:
        if pyclipper.PointInPolygon(point, path) != 0:
            winding += 1 if pyclipper.Orientation(path) else -1
    return winding != 0


def _regions(paths):
    """Connected regions (outer path plus its holes) of a Clipper result."""
    pc = pyclipper.Pyclipper()
    pc.AddPaths(paths, pyclipper.PT_SUBJECT, True)
    tree = pc.Execute2(pyclipper.CT_UNION, pyclipper.PFT_NONZERO, pyclipper.PFT_NONZERO)
    out = []

    def visit(node):
        for child in node.Childs:  # outer contours
            out.append([child.Contour] + [hole.Contour for hole in child.Childs])
            for hole in child.Childs:
                visit(hole)

    visit(tree)
    return out


def _bridge_angle(region, lower, spacing_mm: float):
    """BridgeDetector.detect_angle: the direction whose anchored lines cover
    the most length, or None when no line is anchored at both ends.

    As in PrusaSlicer, the test lines span the bounding box of the anchors
    (turned to the direction), not of the region: a region that rests on the
    layer below along a straight edge is a bridge along that edge (lines
    inside the anchor band have both ends in it), a T's cap included."""
    anchors = _boolean(_grow(region, spacing_mm), lower, pyclipper.CT_INTERSECTION)
    if not anchors:
        return None
    clip = _grow(region, 0.5 * spacing_mm)
    points = np.array([pt for path in anchors for pt in path], float)
    step = spacing_mm * UNITS
    best, best_cover, best_length = None, 0.0, np.inf
    for angle in np.radians(np.arange(0.0, 180.0, 5.0)):
        c, s = np.cos(angle), np.sin(angle)
        turned = points @ np.array([[c, -s], [s, c]])  # rotated by -angle
        (x0, y0), (x1, y1) = turned.min(axis=0), turned.max(axis=0)
        lines = []
        for y in np.arange(y0, y1 + 0.5, step):
            lines.append(np.round([[c * x0 - s * y, c * y + s * x0], [c * x1 - s * y, c * y + s * x1]]).astype(np.int64).tolist())
        cover, longest = 0.0, 0.0
        for piece in _clip_lines(lines, clip):
            if len(piece) >= 2 and _inside(piece[0], anchors) and _inside(piece[-1], anchors):
                length = float(np.linalg.norm(np.subtract(piece[-1], piece[0])))
                cover += length
                longest = max(longest, length)
        # The most coverage; within one spacing of it, the shortest longest line.
        if cover > 0 and (cover > best_cover + step or (cover > best_cover - step and longest < best_length)):
            best, best_cover, best_length = angle, max(cover, best_cover), longest
    return best


def _unsupported_edges(region, lower, angle: float, spacing_mm: float):
    """Edges of a bridge region off the grown layer below that cross its direction."""
    grown_lower = _grow(lower, spacing_mm)
    outlines = [list(path) + [path[0]] for path in region]
    pc = pyclipper.Pyclipper()
    pc.AddPaths(outlines, pyclipper.PT_SUBJECT, False)
    if grown_lower:
        pc.AddPaths(grown_lower, pyclipper.PT_CLIP, True)
    tree = pc.Execute2(pyclipper.CT_DIFFERENCE, pyclipper.PFT_NONZERO, pyclipper.PFT_NONZERO)
    direction = np.array([np.cos(angle), np.sin(angle)])
    edges = []
    for piece in pyclipper.OpenPathsFromPolyTree(tree):
        for a, b in zip(piece[:-1], piece[1:]):
            seg = np.subtract(b, a, dtype=float)
            length = np.linalg.norm(seg)
            # directions_parallel: within about 1 degree of the bridge direction
            if length > 0 and abs(seg @ direction) / length < np.cos(np.radians(1.0)):
                edges.append([list(a), list(b)])
    return edges


def _perimeter_bridges(layer, lower, width_mm: float, nozzle_mm: float, perimeters: int):
    """Straight overhanging perimeter segments anchored at both ends, as thick lines."""
    lower_grown = _grow(lower, 0.5 * nozzle_mm)
    bridges = []
    for i in range(perimeters):
        loops = _grow(layer, -(i + 0.5) * width_mm)
        if not loops:
            break
        pc = pyclipper.Pyclipper()
        pc.AddPaths([list(p) + [p[0]] for p in loops], pyclipper.PT_SUBJECT, False)
        if lower_grown:
            pc.AddPaths(lower_grown, pyclipper.PT_CLIP, True)
        tree = pc.Execute2(pyclipper.CT_DIFFERENCE, pyclipper.PFT_NONZERO, pyclipper.PFT_NONZERO)
        for piece in pyclipper.OpenPathsFromPolyTree(tree):
            p = np.array(piece, float)
            if len(p) < 2:
                continue
            chord = p[-1] - p[0]
            length = np.linalg.norm(chord)
            if length == 0:
                continue
            normal = np.array([-chord[1], chord[0]]) / length
            if np.abs((p - p[0]) @ normal).max() > 0.01 * UNITS:  # Polyline::is_straight
                continue
            unit = chord / length
            ends = [p[0] - unit * width_mm * UNITS, p[-1] + unit * width_mm * UNITS]
            if all(_inside(np.round(e).astype(np.int64).tolist(), lower) for e in ends):
                bridges += _grow_lines([np.round(p).astype(np.int64).tolist()], 0.5 * width_mm + 0.001)
    return bridges


def reference_support(
    vertices: np.ndarray,
    faces: np.ndarray,
    up=(0.0, 0.0, 1.0),
    *,
    threshold: float = 45.0,
    mm_per_unit: float = 1.0,
    layer_height_mm: float = 0.2,
    interface_mm: float = 0.0,
    outline_mm: float = 0.0,
    bridges: bool = True,
    extrusion_width_mm: float = 0.45,
    nozzle_mm: float = 0.4,
    perimeters: int = 2,
) -> ReferenceSupport:
    """Support of one closed surface by PrusaSlicer's layer rules, exactly on polygons.

    Parameters
    ----------
    vertices : (n, 3), faces : (f, 3); up : print direction
    threshold : slicer overhang threshold, degrees from the horizontal
    mm_per_unit : the slicer's scale (mm per model unit)
    layer_height_mm, interface_mm, outline_mm : as in
        :class:`energies.support.SupportEnergy` (outline: the supported
        regions grown outward, outside the model)
    bridges : PrusaSlicer's ``dont_support_bridges``
    extrusion_width_mm, nozzle_mm, perimeters : the perimeters and bridge
        line spacing

    Returns
    -------
    ReferenceSupport
    """
    if not 0.0 < threshold < 90.0:
        raise ConfigError(f"support threshold = {threshold!r} is not in (0, 90) degrees", "use e.g. 45")
    if np.ndim(vertices) != 2 or np.shape(vertices)[1] != 3 or np.ndim(faces) != 2 or np.shape(faces)[1] != 3:
        raise ConfigError(
            f"the support reference slices triangle surfaces in 3D, got vertices {np.shape(vertices)} and faces {np.shape(faces)}",
            "pass (n, 3) vertices and (f, 3) triangles (2D shapes have the fast model only)",
        )
    frame = print_frame(np.asarray(up, dtype=float))
    V = (np.asarray(vertices, float) @ frame.T) * mm_per_unit
    V[:, 2] -= V[:, 2].min()
    F = np.asarray(faces, np.int64)
    h = float(layer_height_mm)
    count = int(np.ceil(V[:, 2].max() / h))
    levels = (np.arange(count) + 0.5) * h
    layers = [_boolean(_to_paths(loops), [], pyclipper.CT_UNION, pyclipper.PFT_EVENODD) for loops in layer_loops(V, F, levels)]
    grow = h / np.tan(np.radians(threshold + 1.0))  # +1: PrusaSlicer's threshold is inclusive
    contacts: list[list] = [[] for _ in range(count)]
    contact_area = bridged_area = 0.0
    for k in range(1, count):
        layer, lower = layers[k], layers[k - 1]
        if not layer:
            continue
        sticking_out = _boolean(layer, _grow(lower, grow), pyclipper.CT_DIFFERENCE)
        if not sticking_out:
            continue
        overhang = _boolean(_boolean(_grow(sticking_out, grow), layer, pyclipper.CT_INTERSECTION), lower, pyclipper.CT_DIFFERENCE)
        if bridges and overhang:
            bridged = []
            fill = _grow(layer, -perimeters * extrusion_width_mm)
            bottom = _boolean(fill, lower, pyclipper.CT_DIFFERENCE)
            for region in _regions(bottom) if bottom else []:
                angle = _bridge_angle(region, lower, extrusion_width_mm)
                if angle is None:
                    continue
                kept = _grow_lines(_unsupported_edges(region, lower, angle, extrusion_width_mm), SUPPORT_MARGIN_MM)
                bridged += _boolean(region, kept, pyclipper.CT_DIFFERENCE) if kept else region
            bridged += _perimeter_bridges(layer, lower, extrusion_width_mm, nozzle_mm, perimeters)
            if bridged:
                before = _area(overhang)
                overhang = _boolean(overhang, bridged, pyclipper.CT_DIFFERENCE)
                # No pieces narrower than an extrusion survive along the bridges' edges.
                overhang = _grow(_grow(overhang, -SAFETY_MM), SAFETY_MM)
                bridged_area += before - _area(overhang)
        if overhang and outline_mm > 0:
            overhang = _boolean(_grow(overhang, outline_mm), lower, pyclipper.CT_DIFFERENCE)
        contacts[k] = overhang
        contact_area += _area(overhang)
    # Down from each contact, minus each layer's polygons: stops on the model or the plate.
    column = 0.0
    carried: list = []
    for k in range(count - 1, 0, -1):
        carried = _boolean(carried + contacts[k], [], pyclipper.CT_UNION) if contacts[k] else carried
        carried = _boolean(carried, layers[k - 1], pyclipper.CT_DIFFERENCE) if carried else carried
        column += _area(carried) * h
    return ReferenceSupport(column + interface_mm * contact_area, column, contact_area, bridged_area, count)
