"""Layer-based support energy: PrusaSlicer 2.5's support rules on a ray grid, batched.

What PrusaSlicer 2.5 supports (``SupportMaterial.cpp``, ``BridgeDetector.cpp``,
tag version_2.5.2), and how each rule is read on a grid of columns along the
print direction d_p (the rays of :mod:`energies.raygrid`, one grid per shape
over its own projected bounding box):

* Overhang. Layer n sticks out where it lies beyond layer n-1 grown by
  ``layer_height / tan(threshold + 1 deg)`` (threshold from the horizontal);
  that part is grown back to the full region outside layer n-1. On a surface
  of slope phi from the horizontal the layer outline moves
  ``layer_height / tan(phi)`` per layer, so the region is an overhang exactly
  where phi < threshold + 1 deg: the bottom hits of the columns (where a
  column enters the solid from below) on facets with
  ``n . d_p < -cos(threshold + 1 deg)`` are the overhangs, each standing for
  its cell's area. There is no minimum area. A bottom within the first layer
  stands on the plate.
* Bridges (``bridges=True``, PrusaSlicer's ``dont_support_bridges``, on by
  default). PrusaSlicer's BridgeDetector lays its test lines over the
  bounding box of the anchors (the bridge region grown by a line spacing,
  intersected with the layer below), so any bottom region that rests on the
  layer below along an edge has lines with both ends anchored and is a
  bridge, however long the span: a T's cap on its stem, a slab between two
  pillars (checked against PrusaSlicer 2.5.2's G-code; see
  docs/bench/support_model.md). Its lines along an anchored edge are on the
  anchor band's boundary, so a region resting on the layer below along one
  edge only (a cantilever's arm, each band of a tilted bottom) is in practice
  not bridged (PrusaSlicer supports it). On the grid: bottom hits on flat
  facets (slope below ``bridge_slope``) in one layer form regions over
  4-neighbouring columns; a region is bridged when a grid line from one of
  its cells into an anchor (a neighbour column with material one layer
  below) comes out of the anchor back into the region, or runs the other way
  through the region onto another anchor. Kept supported in it: the perimeters along its
  edges in the air (``perimeters_mm``; a closed or bent overhanging
  perimeter is no bridge) and ``bridge_band_mm`` (SUPPORT_MATERIAL_MARGIN,
  1.5 mm, rounded out by the support grid: 3 mm) more along the edges that
  cross the bridge direction (the main axis of anchors far apart, else the
  commonest anchored edge direction). A region whose edges in the air all
  run along that direction (a slab between supports) is bridged whole: its
  perimeters are straight anchored segments. A tilted bottom is no bridge
  (each layer adds a band; PrusaSlicer supports it), nor is a curved one.
  The regions are found by energies.support_bridges.
* Contact bands. On a slope each layer's contact is a band only
  ``layer / tan(slope)`` wide; grown by ``contact_growth_mm`` like the rest
  it carries interface over ``1 + growth tan(slope) / layer`` times its
  projected area, which the interface term of each cell takes.
* Outline. PrusaSlicer's support grid rounds every supported region out to
  its cells: each supported region grows by ``outline_mm`` (2 mm, read off
  the G-code) outward; the grid cell's sides that border no other supported
  overhang (within the slope's reach in height) add that strip, corrected
  for the staircase (4 / pi).
* Columns. Support goes down from the overhang to the top of the model below
  it, or to the plate: ``z - z_below`` per cell.
* Interface. PrusaSlicer puts dense interface layers under every supported
  overhang on top of the sparse columns, so the filament grows like
  ``a * volume + b * area``; ``interface_mm`` is the column height (in mm
  at the slicer's scale) that costs as much as those layers, and each
  supported cell adds that height to its column.

Value: sum over supported cells of ``(z - z_below + interface) x (cell area
+ outline strip)``, a volume. ``normalize=True`` (default) divides by the rest volume, like the
overhang energy's prism variant; :meth:`SupportEnergy.volume_mm3` gives the
slicer-scale volume in mm^3 that one global factor turns into PrusaSlicer's
support filament (docs/bench/fidelity.md).

Scale. The slicer sees the shape with its largest rest extent at ``size_mm``
(default: the printer's ``size_mm``, the scale the final judge slices at);
the layer height and the interface height are converted to model units with
that scale, and the slicing planes (the middle of each layer) fall where the
judge's do, which decides whether a nearly flat bottom is one bridge or two
regions.

Smooth surrogate (``softness`` > 0, degrees): a facet's weight goes from 1 to
0 over ``softness`` degrees around the threshold (a cubic smoothstep of the
slope), so the value is continuous in the deformation; 0 (default) is the
slicer's hard rule.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from supportless.framework.problems.energy import DeformationBatch, EnergyContext
from supportless.framework.errors import ConfigError
from supportless.framework.registry import ENERGIES

from .support_bridges import bridge_regions

from .ray_kernels import cast_one
from .raygrid import GRID_TWIST, print_frame

__all__ = ["SupportEnergy", "support_columns", "overhang_weights", "DEFAULT_RESOLUTION", "DEFAULT_RESOLUTION_2D"]

#: Columns per side of each shape's projected bounding box (3D), and in the row (2D).
DEFAULT_RESOLUTION = 64
DEFAULT_RESOLUTION_2D = 256


@njit(cache=True)
def _outline_sides(offsets, heights, supported, first, count, ray, nu, nv, z, reach, du, dv):
    """Length of the sides of column ``ray``'s cell beyond which no supported
    overhang lies within ``reach`` of height z: the outline of the support.
    ``first`` and ``count`` per ray: its lowest supported hit's height and how
    many it has (most columns have none or one, and need no scan)."""
    x0 = ray % nu
    y0 = ray // nu
    length = 0.0
    for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        if nv == 1 and dy != 0:
            continue  # 2D: a row of columns, whose sides are its two ends
        x = x0 + dx
        y = y0 + dy
        inside = False
        if 0 <= x < nu and 0 <= y < nv:
            r = y * nu + x
            if count[r] == 1:
                inside = abs(first[r] - z) <= reach
            elif count[r] > 1:
                for k in range(offsets[r], offsets[r + 1]):
                    if supported[k] and abs(heights[k] - z) <= reach:
                        inside = True
                        break
        if not inside:
            length += dv if dx != 0 else du
    return length


#: Mean length of a grid staircase over the length of the straight edge it
#: follows, over all edge directions (4 / pi).
_STAIRCASE = 4.0 / np.pi


@njit(cache=True)
def _support_one(plane, h, faces, counts, weight, contact, flat, layer, interface, bridges, perimeter, band, outline, slope):
    """(volume, supported area, bridged area) of one shape."""
    offsets, hs, fs, entering, lo, step, cell_area = cast_one(plane, h, faces, counts, 0)
    if cell_area <= 0.0:
        return 0.0, 0.0, 0.0
    nu = counts[0]
    nv = counts[1] if counts.size > 1 else 1
    du = step[0]
    # 2D: a cell is an interval; its "sides" are its two ends, of measure 1.
    dv = step[1] if counts.size > 1 else 1.0
    staircase = _STAIRCASE if counts.size > 1 else 1.0
    n = hs.size
    # Bottom hits (a column enters the solid from outside) and what lies below them.
    ray_of = np.empty(n, np.int64)
    candidate = np.zeros(n, np.bool_)
    flat_hits = np.zeros(n, np.bool_)  # flat candidates: the only ones that can be bridges
    below = np.zeros(n)
    for ray in range(nu * nv):
        depth = 0
        top = 0.0
        for k in range(offsets[ray], offsets[ray + 1]):
            ray_of[k] = ray
            if entering[fs[k]]:
                if depth == 0 and weight[fs[k]] > 0.0 and hs[k] >= layer:
                    candidate[k] = True
                    flat_hits[k] = flat[fs[k]]
                    below[k] = top
                depth += 1
            else:
                depth -= 1
                if depth == 0:
                    top = hs[k]
    if bridges and flat_hits.any():
        bridged = bridge_regions(offsets, hs, fs, entering, ray_of, flat_hits, nu, nv, du, dv, layer, perimeter, band)
    else:
        bridged = np.zeros(n, np.bool_)
    supported = candidate & ~bridged
    first = np.zeros(nu * nv)
    count = np.zeros(nu * nv, np.int64)
    if outline > 0.0:
        for k in range(n):
            if supported[k]:
                r = ray_of[k]
                if count[r] == 0:
                    first[r] = hs[k]
                count[r] += 1
    # Neighbouring overhang cells of one sloped surface differ in height by
    # up to a cell's diagonal times the slope.
    reach = layer + np.sqrt(du * du + dv * dv) * slope
    volume = 0.0
    area = 0.0
    bridged_area = 0.0
    for k in range(n):
        if not candidate[k]:
            continue
        if bridged[k]:
            bridged_area += cell_area
            continue
        w = weight[fs[k]]
        strip = 0.0
        if outline > 0.0:
            strip = outline * _outline_sides(offsets, hs, supported, first, count, ray_of[k], nu, nv, hs[k], reach, du, dv) / staircase
        # Columns under the cell and its outline strip; interface under them,
        # and under each layer's grown contact band (``contact`` per facet).
        volume += w * ((hs[k] - below[k]) * (cell_area + strip) + interface * (cell_area * contact[fs[k]] + strip))
        area += w * cell_area
    return volume, area, bridged_area


@njit(parallel=True, cache=True)
def support_batch(plane, heights, faces, counts, weights, contact, flat, layer, interface, bridges, perimeter, band, outline, slope):
    P = plane.shape[0]
    out = np.zeros((P, 3))
    for p in prange(P):
        v, a, b = _support_one(plane[p], heights[p], faces, counts, weights[p], contact[p], flat[p], layer, interface, bridges, perimeter, band, outline, slope)
        out[p, 0] = v
        out[p, 1] = a
        out[p, 2] = b
    return out


def overhang_weights(up_dot_normals: np.ndarray, threshold_deg: float, softness_deg: float = 0.0) -> np.ndarray:
    """(P, f) weight of each facet as an overhang: 1 where its slope from the
    horizontal is below ``threshold + 1`` degrees (PrusaSlicer's inclusive
    rule), 0 elsewhere; with ``softness`` a smoothstep over that many degrees
    centred on the threshold. Only down-facing facets (n . d_p < 0) count."""
    down = -np.asarray(up_dot_normals, dtype=float)
    limit = np.radians(threshold_deg + 1.0)
    if softness_deg <= 0.0:
        return np.where(down > np.cos(limit), 1.0, 0.0)
    slope = np.arccos(np.clip(down, -1.0, 1.0))  # angle of the facet from the horizontal
    t = np.clip((limit + 0.5 * np.radians(softness_deg) - slope) / np.radians(softness_deg), 0.0, 1.0)
    return np.where(down > 0.0, t * t * (3.0 - 2.0 * t), 0.0)


def support_columns(
    vertices: np.ndarray,
    faces: np.ndarray,
    weights: np.ndarray,
    up,
    *,
    layer_height: float,
    interface: float = 0.0,
    bridges: bool = True,
    flat: np.ndarray | None = None,
    contact: np.ndarray | None = None,
    perimeter: float = 0.0,
    band: float = 0.0,
    outline: float = 0.0,
    threshold_deg: float = 45.0,
    resolution: int = DEFAULT_RESOLUTION,
    heights: np.ndarray | None = None,
) -> np.ndarray:
    """The layer model on a batch of surfaces, in the surfaces' length unit.

    Parameters
    ----------
    vertices : (P, s, d) surfaces; faces : (f, d) outward triangles (3D) or
        counter-clockwise boundary edges (2D: a row of columns, areas)
    weights : (P, f) overhang weight per facet (:func:`overhang_weights`)
    up : (3,) print direction
    layer_height, interface : lengths in the surfaces' unit
    bridges : leave anchored flat regions unsupported
    flat : (P, f) bool, the facets that may be bridges (default: all overhangs)
    contact : (P, f) interface area per projected area of each facet's
        overhang (default 1: the projection)
    perimeter : width of the perimeters (a length)
    band : support kept along a bridge's unsupported edges (a length)
    outline : outward growth of the supported region (a length)
    threshold_deg : the overhang threshold (bounds the slope between
        neighbouring overhang cells)
    resolution : columns per side of each shape's projected bounding box
    heights : optional (P, s) heights above the plate (default: from each
        shape's lowest vertex)

    Returns
    -------
    (P, 3) array: support volume (with the interface), supported overhang
    area, bridged area
    """
    vertices = np.asarray(vertices, dtype=float)
    frame = print_frame(np.asarray(up, dtype=float), GRID_TWIST)
    plane = np.ascontiguousarray(vertices @ frame[:-1].T)
    if heights is None:
        heights = vertices @ frame[-1]
        heights = heights - heights.min(axis=-1, keepdims=True)
    counts = np.full(vertices.shape[-1] - 1, resolution, np.int64)
    weights = np.ascontiguousarray(weights, dtype=float)
    contact = np.ones_like(weights) if contact is None else np.ascontiguousarray(contact, dtype=float)
    flat = np.ascontiguousarray(weights > 0.0 if flat is None else flat, dtype=np.bool_)
    return support_batch(
        plane, np.ascontiguousarray(heights, dtype=float), np.ascontiguousarray(faces, dtype=np.int64), counts,
        weights, contact, flat, float(layer_height), float(interface), bool(bridges), float(perimeter), float(band), float(outline),
        float(np.tan(np.radians(threshold_deg + 1.0))),
    )


def _positive(name: str, value, fix: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not (0.0 < value < np.inf):
        raise ConfigError(f"support {name} = {value!r} is not a positive number", fix)
    return float(value)


@ENERGIES.register("support", kind="printability")
class SupportEnergy:
    """Support volume by PrusaSlicer's layer rules (see the module docstring).

    Parameters
    ----------
    context : EnergyContext; in 2D the same rules on a row of columns
        (the value is an area; PrusaSlicer itself slices 3D solids only)
    threshold : float, optional
        Slicer overhang threshold in degrees from the horizontal; default
        ``90 - alpha_max`` of the printer (what experiments.slicer passes).
    bridges : bool
        PrusaSlicer's ``dont_support_bridges`` (default True).
    bridge_slope : float
        Overhang facets steeper than this (degrees from the horizontal) are
        never bridges (sloped and curved overhangs are perimeter bands in
        PrusaSlicer); it also keeps the bridge tests off most of a mesh.
    resolution : int, optional
        Columns per side of each shape's grid (default 64; 256 in the 2D row).
    size_mm, layer_height_mm, interface_mm : float
        The slicer's scale (largest rest extent; None: ``printer.size_mm``), layer height and the
        interface's equivalent column height (see the module docstring).
    perimeters_mm : float
        Width of the perimeters (PrusaSlicer's 2 perimeters of 0.45 mm), kept
        supported along a bridge's edges in the air.
    bridge_band_mm : float
        Support kept inside the perimeters along a bridge's unsupported edges:
        PrusaSlicer's SUPPORT_MATERIAL_MARGIN (1.5 mm) rounded out by its
        support grid; 3 mm, read off the G-code of bridged T caps (support
        reaches about 4 mm in from those edges).
    outline_mm : float
        Outward growth of every supported region (the support grid rounds
        regions out to its cells; 2 mm read off PrusaSlicer's G-code).
    contact_growth_mm : float
        Growth of each layer's contact band before its interface layers: on a
        slope a layer's band is only ``layer / tan(slope)`` wide, and the
        support grid rounds it out like every support region, so this
        multiplies the interface there (0: the interface lies under the
        projected overhang only). 2 mm, the outline; chosen on the fidelity
        set (docs/bench/support_model.md: rank correlation on the bunny 0.44
        -> 0.63, figure 0.46 -> 0.80; the polygon reference grows every
        layer's contact the same way).
    softness : float
        Degrees of the smooth surrogate; 0 is the hard rule.
    normalize : bool
        Divide by the rest volume.

    Calling it on a batch returns (P,) values >= 0.
    """

    name = "support"

    def __init__(
        self,
        context: EnergyContext,
        *,
        threshold: float | None = None,
        bridges: bool = True,
        bridge_slope: float = 10.0,
        resolution: int | None = None,
        size_mm: float | None = None,
        layer_height_mm: float = 0.2,
        interface_mm: float = 6.0,
        bridge_band_mm: float = 3.0,
        perimeters_mm: float = 0.9,
        outline_mm: float = 2.0,
        contact_growth_mm: float = 2.0,
        softness: float = 0.0,
        normalize: bool = True,
    ):
        if threshold is None:
            threshold = 90.0 - context.printer.alpha_max
        if isinstance(threshold, bool) or not (isinstance(threshold, (int, float, np.integer, np.floating)) and 0.0 < threshold < 90.0):
            raise ConfigError(f"support threshold = {threshold!r} is not an angle in (0, 90) degrees", "use e.g. 45 (from the horizontal)")
        if resolution is None:
            resolution = DEFAULT_RESOLUTION if context.dim == 3 else DEFAULT_RESOLUTION_2D
        if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) or not 1 <= resolution <= 1024:
            raise ConfigError(f"support resolution = {resolution!r} is not a whole number in [1, 1024]", "use e.g. 64")
        if isinstance(softness, bool) or not (isinstance(softness, (int, float, np.integer, np.floating)) and 0.0 <= softness < 45.0):
            raise ConfigError(f"support softness = {softness!r} is not in [0, 45) degrees", "use 0 (the slicer's rule) or e.g. 4")
        if size_mm is None:
            size_mm = context.printer.size_mm
        size_mm = _positive("size_mm", size_mm, "give the slicer's largest extent, e.g. 50, or null for printer.size_mm")
        layer_height_mm = _positive("layer_height_mm", layer_height_mm, "give the slicer's layer height, e.g. 0.2")
        if isinstance(interface_mm, bool) or not (isinstance(interface_mm, (int, float, np.integer, np.floating)) and 0.0 <= interface_mm < np.inf):
            raise ConfigError(f"support interface_mm = {interface_mm!r} is not a number >= 0", "use e.g. 4, or 0 for columns only")
        for name, value in (
            ("bridge_band_mm", bridge_band_mm), ("perimeters_mm", perimeters_mm), ("outline_mm", outline_mm),
            ("contact_growth_mm", contact_growth_mm),
        ):
            if isinstance(value, bool) or not (isinstance(value, (int, float, np.integer, np.floating)) and 0.0 <= value < np.inf):
                raise ConfigError(f"support {name} = {value!r} is not a number >= 0", "use e.g. 1.5 or 2, or 0 for none")
        rig = context.rig
        self.dim = context.dim
        self.up = context.printer.up
        self.faces = rig.surface_faces
        self.threshold = float(threshold)
        self.softness = float(softness)
        self.bridges = bool(bridges)
        if isinstance(bridge_slope, bool) or not (isinstance(bridge_slope, (int, float, np.integer, np.floating)) and 0.0 <= bridge_slope < 90.0):
            raise ConfigError(f"support bridge_slope = {bridge_slope!r} is not in [0, 90) degrees", "use e.g. 10")
        self.flat_cos = float(np.cos(np.radians(bridge_slope)))
        self.resolution = int(resolution)
        frame = print_frame(self.up)
        extent = float(np.ptp(rig.rest_surface @ frame.T, axis=0).max())
        if not extent > 0:
            raise ConfigError("the rest shape has zero extent", "check the mesh")
        #: mm per model unit at the slicer's scale
        self.mm_per_unit = size_mm / extent
        self.layer = layer_height_mm / self.mm_per_unit
        self.interface = float(interface_mm) / self.mm_per_unit
        self.band = float(bridge_band_mm) / self.mm_per_unit
        self.perimeter = float(perimeters_mm) / self.mm_per_unit
        self.outline = float(outline_mm) / self.mm_per_unit
        self.contact_growth = float(contact_growth_mm) / self.mm_per_unit
        volume = abs(rig.solid.volume)
        self.scale = 1.0 / volume if normalize else 1.0

    def columns(self, batch: DeformationBatch) -> np.ndarray:
        """(P, 3): volume with interface, supported area, bridged area, in model units."""
        weights = overhang_weights(batch.up_dot_normals, self.threshold, self.softness)
        down = -batch.up_dot_normals
        flat = (weights > 0.0) & (down >= self.flat_cos)
        contact = None
        if self.contact_growth > 0.0:
            # Each layer's contact band is layer / tan(slope) wide; grown by
            # contact_growth it covers 1 + growth tan(slope) / layer times that.
            c = np.clip(down, 1e-6, 1.0)
            contact = 1.0 + self.contact_growth * np.sqrt(1.0 - c * c) / c / self.layer
        return support_columns(
            batch.surface_vertices, self.faces, weights, self.up, layer_height=self.layer, interface=self.interface,
            bridges=self.bridges, flat=flat, contact=contact, perimeter=self.perimeter, band=self.band, outline=self.outline, threshold_deg=self.threshold,
            resolution=self.resolution, heights=batch.vertex_heights,
        )

    def volume_mm3(self, batch: DeformationBatch) -> np.ndarray:
        """(P,) the model's support volume at the slicer's scale, mm^3 (mm^2 in 2D)."""
        return self.columns(batch)[:, 0] * self.mm_per_unit**self.dim

    def __call__(self, batch: DeformationBatch) -> np.ndarray:
        return self.columns(batch)[:, 0] * self.scale
