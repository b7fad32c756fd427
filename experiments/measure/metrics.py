"""Outcome metrics of surfaces: what a user of a result gets, measured, never optimised, in one dict.

METHOD section 9. Everything here works on plain arrays (a rest and a deformed
surface sharing one connectivity) and is independent of the energies that the
optimiser minimises, so that a flaw in an energy cannot hide in its own
measurement:

* :mod:`.support` -- support by column ray casting (its own exact
  rasteriser) and risky facets, not counting facets on the build plate;
* :mod:`.distortion` -- Hausdorff distance to the rest surface after the
  best rigid (Kabsch) alignment, point-to-surface both ways; enclosed volume,
  inverted elements; the area-weighted quantiles of the surface edge strain;
* :func:`outcome_metrics` -- all of them in one JSON-able dict.

:mod:`experiments.measure.outcome` applies them to a Problem's result;
a run writes them to ``result.json`` split by shape: ``metrics.before`` (the
``rest_`` values, prefix dropped) and ``metrics.after`` (the rest), and the
optional, slow slicer figures likewise under ``slicer.before`` /
``slicer.after`` (with ``slicer.message`` when the slicer was unavailable);
the energy terms (E_arap among them) come from the problem itself.

2D shapes (vertices (n, 2), boundary edges (f, 2), counter-clockwise so that
the outward normal is the edge turned right) get the 2D analogue of each
metric: a row of rays instead of a grid, areas instead of volumes, lengths
instead of areas.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from supportless.framework.geometry.solid import simplex_volumes

from .distortion import STRAIN_QUANTILES, enclosed_volume, hausdorff_after_alignment, inverted_elements, surface_strain_quantiles
from .support import check_surface, unit_vector, facet_normals_and_areas, risky_facets, support_volume

__all__ = ["outcome_metrics"]


# --------------------------------------------------------------------------- all at once
def outcome_metrics(
    rest_vertices: np.ndarray,
    deformed_vertices: np.ndarray,
    faces: np.ndarray,
    up: np.ndarray,
    alpha_max: float = 45.0,
    *,
    elements: np.ndarray | None = None,
    rest_volume_vertices: np.ndarray | None = None,
    deformed_volume_vertices: np.ndarray | None = None,
    self_intersection: float | Callable[[np.ndarray, np.ndarray], float] | None = None,
    rest_self_intersection: float | None = None,
    resolution: int = 256,
) -> dict[str, float]:
    """Every outcome metric of one run, for the rest and the deformed shape.

    Parameters
    ----------
    rest_vertices, deformed_vertices : (n, d) surface vertices sharing ``faces``
        (the deformed shape as it would be printed: any translation is fine,
        the plate passes through its lowest point)
    faces : (f, d) int array, outward triangles (3D) or CCW edges (2D)
    up : (d,) print direction; alpha_max : degrees
    elements : (e, d+1) volume elements over ``*_volume_vertices``, optional
    rest_volume_vertices, deformed_volume_vertices : (N, d), optional; with
        ``elements`` they give ``inverted_elements`` and a volume change
        measured on the elements instead of the surface
    self_intersection : the self-intersection volume of the deformed shape,
        or a callable ``f(deformed_vertices, faces) -> float`` that measures
        it (this module does not reimplement it); NaN when not given
    resolution : columns along the longer side for the support volume

    Returns
    -------
    dict of plain floats (NaN where a metric was not measurable)::

        rest_support_volume, support_volume, support_reduction (1 - deformed/rest),
        rest_risky_area, risky_area, rest_risky_facets, risky_facets,
        hausdorff, hausdorff_rel (to the rest bounding-box diagonal),
        strain_p50, strain_p90, strain_p99, strain_max (the surface's
        area-weighted edge strain |l'/l - 1|, :func:`.distortion.surface_strain_quantiles`),
        rest_volume, volume, volume_change_rel, inverted_elements,
        self_intersection_volume (and rest_self_intersection_volume when
        given), diagonal
    """
    rest, faces = check_surface(rest_vertices, faces)
    deformed = np.asarray(deformed_vertices, dtype=float)
    up = unit_vector(up)
    out: dict[str, float] = {}
    for prefix, V in (("rest_", rest), ("", deformed)):
        risky = risky_facets(V, faces, up, alpha_max)
        _, areas = facet_normals_and_areas(V, faces)
        out[prefix + "support_volume"] = support_volume(V, faces, up, alpha_max, resolution)
        out[prefix + "risky_area"] = float(areas[risky].sum())
        out[prefix + "risky_facets"] = float(np.count_nonzero(risky))
    rest_support = out["rest_support_volume"]
    out["support_reduction"] = (
        1.0 - out["support_volume"] / rest_support if rest_support > 0 else float("nan")
    )
    distance, relative = hausdorff_after_alignment(rest, deformed, faces)
    out["hausdorff"], out["hausdorff_rel"] = distance, relative
    strains = surface_strain_quantiles(rest, deformed, faces, list(STRAIN_QUANTILES.values()))
    out.update({key: float(value) for key, value in zip(STRAIN_QUANTILES, strains)})
    if elements is not None and rest_volume_vertices is not None and deformed_volume_vertices is not None:
        rest_volume = float(simplex_volumes(np.asarray(rest_volume_vertices, float), np.asarray(elements)).sum())
        volume = float(simplex_volumes(np.asarray(deformed_volume_vertices, float), np.asarray(elements)).sum())
        out["inverted_elements"] = float(inverted_elements(deformed_volume_vertices, elements))
    else:
        rest_volume, volume = enclosed_volume(rest, faces), enclosed_volume(deformed, faces)
        out["inverted_elements"] = float("nan")
    out["rest_volume"], out["volume"] = rest_volume, volume
    out["volume_change_rel"] = volume / rest_volume - 1.0 if rest_volume != 0 else float("nan")
    if callable(self_intersection):
        out["self_intersection_volume"] = float(self_intersection(deformed, faces))
    else:
        out["self_intersection_volume"] = float("nan") if self_intersection is None else float(self_intersection)
    if rest_self_intersection is not None:  # an input that overlaps itself already
        out["rest_self_intersection_volume"] = float(rest_self_intersection)
    out["diagonal"] = float(np.linalg.norm(np.ptp(rest[np.unique(faces)], axis=0)))
    return out
