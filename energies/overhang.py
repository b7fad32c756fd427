"""Overhang energy (METHOD section 6).

A surface facet f with unit outward normal n_f is risky when
n_f . d_p < -tau, tau = sin(alpha_max); its penalty is

    p_f = max(0, -(n_f . d_p) - tau) >= 0.

Variants (``variant=``), each summed over the facets:

* ``count``:  p_f
* ``area``:   A_f p_f                                  (default)
* ``prism``:  A_f |n_f . d_p| h(c_f) on risky facets: the volume of the
  vertical prism from the facet down to the plate (h from the plate through
  the deformed shape's lowest point)
* ``smooth``: A_f p_f^2 (squared hinge: continuous derivative at the threshold)

Facets lying on the plate are supported by it and never risky: those whose
centroid is within ``plate_tolerance`` x the rest bounding-box diagonal of the
plate (heights are >= 0, so all their vertices are within 3 x that).

Normalisation (``normalize=True``, the default): ``count`` is divided by the
number of facets, ``area`` and ``smooth`` by the rest surface area, ``prism``
by the rest volume, so the values are dimensionless and one weight means the
same on every mesh. ``normalize=False`` gives the raw sums (area in 3D, length
in 2D; prism: volume in 3D, area in 2D).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit, prange

from supportless.framework.problems.energy import DEFAULT_ALPHA_MAX, DeformationBatch, EnergyContext, check_alpha_max
from supportless.framework.errors import ConfigError
from supportless.framework.geometry.facets import area_and_up_dot, crosses_and_centroid_heights
from supportless.framework.registry import ENERGIES

VARIANTS = ("count", "area", "prism", "smooth")


@ENERGIES.register("overhang", kind="printability")
class OverhangEnergy:
    """Overhang penalty of the deformed surface.

    Parameters
    ----------
    context : EnergyContext
    variant : {"count", "area", "prism", "smooth"}
    alpha_max : float, optional
        Overrides the printer's largest self-supported angle (degrees).
    margin : float
        Degrees subtracted from alpha_max for the energy's threshold. An
        optimiser pushes facets to just past the threshold, where a slicer
        still supports part of them; a margin (e.g. 10) leaves room.
    plate_tolerance : float
        Facets whose centroid lies within this fraction of the rest
        bounding-box diagonal above the plate are never risky.
    normalize : bool
        Divide by the rest size (see the module docstring).

    Calling it on a batch returns (P,) values >= 0.
    """

    name = "overhang"

    def __init__(
        self,
        context: EnergyContext,
        *,
        variant: str = "area",
        alpha_max: float | None = None,
        margin: float = 0.0,
        plate_tolerance: float = 1e-6,
        normalize: bool = True,
    ):
        if variant not in VARIANTS:
            raise ConfigError(
                f"unknown overhang variant {variant!r}", f"use one of {', '.join(VARIANTS)}"
            )
        if isinstance(margin, bool) or not (isinstance(margin, (int, float, np.integer, np.floating)) and 0.0 <= margin < 90.0):
            raise ConfigError(f"overhang margin = {margin!r} is not an angle in [0, 90) degrees", "use e.g. 10, or 0 for none")
        if isinstance(plate_tolerance, bool) or not (
            isinstance(plate_tolerance, (int, float, np.integer, np.floating)) and 0.0 <= plate_tolerance < np.inf
        ):
            raise ConfigError(
                f"overhang plate_tolerance = {plate_tolerance!r} is not a number >= 0",
                "give a fraction of the diagonal such as 1e-6 (facets that close to the plate count as on it)",
            )
        angle = (context.printer.alpha_max if alpha_max is None else float(alpha_max)) - float(margin)
        angle = check_alpha_max(
            angle, "overhang threshold alpha_max - margin", f"use an alpha_max such as {DEFAULT_ALPHA_MAX:g} and a margin below it"
        )
        self.variant = variant
        # The threshold is the printer's, at the energy's own angle: Printer owns tau = sin(angle).
        self.tau = dataclasses.replace(context.printer, alpha_max=angle).tau
        rig = context.rig
        self.faces = rig.surface_faces
        self.plate_tolerance = float(plate_tolerance) * rig.solid.diagonal
        scale = 1.0
        if normalize:
            if variant == "count":
                scale = 1.0 / len(self.faces)
            elif variant == "prism":
                scale = 1.0 / abs(rig.solid.volume)
            else:
                rest = rig.rest_surface[self.faces]
                if rig.dim == 3:
                    areas = 0.5 * np.linalg.norm(np.cross(rest[:, 1] - rest[:, 0], rest[:, 2] - rest[:, 0]), axis=1)
                else:
                    areas = np.linalg.norm(rest[:, 1] - rest[:, 0], axis=1)
                scale = 1.0 / areas.sum()
        self.scale = scale

    def on_plate(self, batch: DeformationBatch) -> np.ndarray:
        """(P, f) bool: facets lying on the plate (centroid height within the
        tolerance; read from the batch's shared facet heights)."""
        return batch.facet_heights <= self.plate_tolerance

    def penalties(self, batch: DeformationBatch) -> np.ndarray:
        """(P, f) hinge p_f, zero on the plate."""
        p = np.maximum(0.0, -batch.up_dot_normals - self.tau)
        return np.where(self.on_plate(batch), 0.0, p)

    def risky(self, batch: DeformationBatch) -> np.ndarray:
        """(P, f) bool: n_f . d_p < -tau and not on the plate."""
        return self.penalties(batch) > 0.0

    def risky_area(self, batch: DeformationBatch) -> np.ndarray:
        """(P,) total area (length in 2D) of the risky facets, never normalised."""
        return np.where(self.risky(batch), batch.facet_areas, 0.0).sum(axis=1)

    def __call__(self, batch: DeformationBatch) -> np.ndarray:
        variant = VARIANTS.index(self.variant)
        if batch.rig.dim == 3 and not batch.has_facet_geometry:
            # No term has asked for the shared facet geometry: the sum from the
            # rows and the vertex heights (made once per batch, shared with the
            # intersection term).
            up = np.ascontiguousarray(batch.printer.up, dtype=np.float64)
            faces = np.ascontiguousarray(self.faces, dtype=np.int64)
            total = _overhang_from_rows(batch.surface_rows, batch.vertex_heights, faces, up,
                                        self.tau, self.plate_tolerance, variant)
            return total * self.scale
        areas = np.ascontiguousarray(batch.facet_areas, dtype=np.float64)
        up_dot = np.ascontiguousarray(batch.up_dot_normals, dtype=np.float64)
        heights = np.ascontiguousarray(batch.facet_heights, dtype=np.float64)
        total = _overhang_sums(areas, up_dot, heights, self.tau, self.plate_tolerance, variant)
        return total * self.scale

    def reference(self, batch: DeformationBatch) -> np.ndarray:
        """The NumPy formulation of :meth:`__call__` that the compiled sum replaced (for the tests)."""
        p = self.penalties(batch)
        if self.variant == "count":
            total = p.sum(axis=1)
        elif self.variant == "area":
            total = np.einsum("pf,pf->p", batch.facet_areas, p)
        elif self.variant == "smooth":
            total = np.einsum("pf,pf->p", batch.facet_areas, p * p)
        else:  # prism: projected area x height of the centroid, on risky facets
            weight = batch.facet_areas * np.abs(batch.up_dot_normals) * batch.facet_heights
            total = np.where(p > 0.0, weight, 0.0).sum(axis=1)
        return total * self.scale


@njit(cache=True, inline="always")
def _overhang_term(area, up_dot, height, tau, plate_tolerance, variant):
    """One facet's share of the unnormalised sum of a variant (``variant``
    indexes VARIANTS): 0 on the plate or when not risky. A NaN hinge (a NaN
    vertex) propagates as in the NumPy formulation: into count, area and
    smooth, not into prism (``p > 0`` is false)."""
    hinge = -up_dot - tau
    if variant == 2:  # prism
        share = area * abs(up_dot) * height if hinge > 0.0 else 0.0
    elif variant == 0:  # count
        share = hinge
    elif variant == 1:  # area
        share = area * hinge
    else:  # smooth
        share = area * hinge * hinge
    if variant != 2 and hinge <= 0.0:  # not > 0, nor NaN
        share = 0.0
    return 0.0 if height <= plate_tolerance else share


@njit(parallel=True, cache=True)
def _overhang_sums(areas, up_dot, heights, tau, plate_tolerance, variant):
    """(P,) unnormalised sums of every variant (``variant`` indexes VARIANTS), one pass.

    NumPy builds four (P, f) temporaries (hinge, plate mask, weight, product)
    for the same sum; here each facet is read once. ``prange`` is the compiled
    loop over the batch.
    """
    P, nf = areas.shape
    out = np.empty(P)
    for p in prange(P):
        total = 0.0
        for f in range(nf):
            total += _overhang_term(areas[p, f], up_dot[p, f], heights[p, f], tau, plate_tolerance, variant)
        out[p] = total
    return out


@njit(parallel=True, cache=True)
def _overhang_from_rows(V, heights, F, up, tau, plate_tolerance, variant):
    """:func:`_overhang_sums` straight from the deformed surface rows and
    their vertex heights (V, F and up as for
    :func:`framework.geometry.facets.surface_geometry_3d`, ``heights`` (P, s) its
    vertex heights, which the intersection term reads too), the same values
    bit for bit: each facet's area, n . d_p and centroid height are made and
    used in the pass, instead of written as three (P, f) arrays and read back."""
    P = V.shape[0]
    nf = F.shape[0]
    out = np.empty(P)
    for p in prange(P):
        # The geometry pass's two loops, then the sum in facet order (the same
        # bits as summing the pass's arrays).
        nx_ = np.empty(nf)
        ny_ = np.empty(nf)
        nz_ = np.empty(nf)
        centroid_heights = np.empty(nf)
        crosses_and_centroid_heights(V, p, F, heights[p], nx_, ny_, nz_, centroid_heights)
        shares = nx_  # each facet's share, over its cross product's first component
        for f in range(nf):
            area, up_dot = area_and_up_dot(nx_[f], ny_[f], nz_[f], up)
            shares[f] = _overhang_term(area, up_dot, centroid_heights[f], tau, plate_tolerance, variant)
        total = 0.0
        for f in range(nf):
            total += shares[f]
        out[p] = total
    return out
