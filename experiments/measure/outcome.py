"""The outcome of a Problem's result: the metrics and the slicer applied to x against a rest shape.

``outcome_flat`` is the flat dict of :func:`.metrics.outcome_metrics` (rest
values prefixed ``rest_``); :func:`measure` and :func:`slicer_outcome` split
it into result.json's ``{"before": rest values, "after": result values}``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["outcome_flat", "measure", "slicer_outcome", "split_before_after"]

# The split form: {BEFORE: rest values, AFTER: result values}; a rest value in the flat dict has REST_PREFIX.
BEFORE = "before"
AFTER = "after"
REST_PREFIX = "rest_"

#: The registered energy that measures self-overlap (unnormalised: a volume), when installed.
OVERLAP_ENERGY = "intersection"


def split_before_after(flat: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """A flat outcome dict -> {"before": rest values (prefix dropped), "after": the others}."""
    before = {k[len(REST_PREFIX):]: v for k, v in flat.items() if k.startswith(REST_PREFIX)}
    after = {k: v for k, v in flat.items() if not k.startswith(REST_PREFIX)}
    return {BEFORE: before, AFTER: after}


def outcome_flat(problem, x: np.ndarray, alpha_max: float, resolution: int = 256, rest_V: np.ndarray | None = None) -> dict[str, float]:
    """:func:`.metrics.outcome_metrics` of the result at ``x`` against the
    rest shape ``rest_V`` (default the problem's own; an oriented problem's
    shape as given), with the proxy's self-overlap volume."""
    from supportless.framework.registry import ENERGIES
    from supportless.framework.geometry.solid import boundary_facets

    from .metrics import outcome_metrics

    faces = problem.output.faces
    rest_V = problem.rest()[0] if rest_V is None else rest_V
    deformed_V, _ = problem.deform(x)
    facets = faces if problem.dim == 3 else boundary_facets(faces)
    overlap = rest_overlap = None
    if OVERLAP_ENERGY in ENERGIES:
        # The proxy surface's self-overlap, unnormalised (a volume), of the result and
        # of the rest pose, also when the intersection term is not part of the objective.
        meter = ENERGIES.create(OVERLAP_ENERGY, problem.context, normalize=False)
        rest_x = problem.rest_point()
        overlap, rest_overlap = (float(v) for v in meter(problem.batch(np.stack([np.asarray(x, float), rest_x]))))
    solid = problem.rig.solid
    return outcome_metrics(
        rest_V,
        deformed_V,
        facets,
        problem.printer.up,
        alpha_max,
        elements=solid.elements,
        rest_volume_vertices=solid.vertices,
        deformed_volume_vertices=problem.deform_volume(x),
        self_intersection=overlap,
        rest_self_intersection=rest_overlap,
        resolution=resolution,
    )


def measure(problem, x: np.ndarray, alpha_max: float, resolution: int, rest_V: np.ndarray | None = None) -> dict[str, dict[str, float]]:
    """Outcome metrics of the rest shape and of the result, as {"before", "after"}."""
    return split_before_after(outcome_flat(problem, x, alpha_max, resolution, rest_V))


def slicer_outcome(
    problem, x: np.ndarray, alpha_max: float | None, rest_V: np.ndarray | None = None, *, settings=None, turns: int = 1
) -> dict[str, dict[str, Any]]:
    """PrusaSlicer's support filament for the rest shape and the result, at one scale
    (:mod:`.slicer`), each the mean over ``turns`` turns with its spread; NaN
    values and a message when the slicer is missing."""
    from .slicer import slicer_metrics

    faces = problem.output.faces
    rest_V = problem.rest()[0] if rest_V is None else rest_V
    deformed_V, _ = problem.deform(x)
    flat = slicer_metrics(rest_V, deformed_V, faces, problem.printer.up, alpha_max, settings=settings, turns=turns)
    split = split_before_after({k: v for k, v in flat.items() if k != "slicer_message"})
    split["message"] = flat.get("slicer_message")
    return split
