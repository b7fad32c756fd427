"""The final judge: pick the returned result among the run's best distinct candidates.

The optimizer minimises a proxy of the support; the slicer is what a printer
pays for. After the run the candidates (the optimum and the archive of the
best distinct feasible points, ranked by the proxy) are each stepped back to
keep every limit on the written surface, the rest pose is added, and, when
PrusaSlicer is installed and ``select.slicer_top_k > 0``, the top K and the
rest pose are sliced at one common scale and the one with the least support
filament is returned. With the slicer on, a result is therefore never worse
than the rest shape by the slicer's measure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from supportless.framework.limits import measure_result, step_back

__all__ = ["Candidate", "Selection", "SliceFunction", "candidate_points", "select"]

#: slice_fn(list of (vertices, faces)) -> list of support filament in mm (NaN when not measured).
#: The first mesh is the reference (the rest shape, or the shape as given): the
#: print size is its largest extent and every other mesh is printed at its scale.
SliceFunction = Callable[[Sequence[tuple[np.ndarray, np.ndarray]]], Sequence[float]]


@dataclass
class Candidate:
    """One point the judge considered."""

    source: str  # "optimum", "archive N", "rest"
    x: np.ndarray
    objective: float
    t: float = 1.0  # the step-back's scale (1: as found)
    limits: dict[str, float] = field(default_factory=dict)
    slicer_support_mm: float = math.nan

    def as_dict(self) -> dict[str, Any]:
        def plain(v):
            return float(v) if isinstance(v, (float, np.floating)) and math.isfinite(v) else None

        return {
            "source": self.source,
            "objective": plain(self.objective),
            "t": float(self.t),
            "limits": {k: plain(v) for k, v in self.limits.items()},
            "slicer_support_mm": plain(self.slicer_support_mm),
            "x": [float(v) for v in self.x],
        }


@dataclass
class Selection:
    """The chosen candidate and every candidate considered, in proxy order (rest last)."""

    chosen: Candidate
    candidates: list[Candidate]
    judged_by: str  # "slicer" or "objective"

    def as_dict(self) -> dict[str, Any]:
        return {
            "judged_by": self.judged_by,
            "chosen": self.candidates.index(self.chosen),
            "candidates": [c.as_dict() for c in self.candidates],
        }


def candidate_points(result, problem) -> list[Candidate]:
    """The optimum and the archive's points (distinct, best objective first)."""
    found = [Candidate("optimum", np.asarray(result.x, dtype=float), float(result.fun))]
    archive = getattr(result, "archive", None)
    if archive is not None:
        for i, (x, value) in enumerate(zip(archive.points, archive.values)):
            if not any(np.array_equal(x, c.x) for c in found):
                found.append(Candidate(f"archive {i}", np.asarray(x, dtype=float), float(value)))
    found[1:] = sorted(found[1:], key=lambda c: c.objective)
    return found


def select(problem, candidates: list[Candidate], *, top_k: int, slice_fn: SliceFunction | None) -> Selection:
    """Step the candidates back into the limits and pick one (module docstring).

    Parameters
    ----------
    problem : Problem with limits (or without: nothing is stepped back)
    candidates : from :func:`candidate_points`, optimum first
    top_k : how many candidates the slicer judges besides the rest pose (0: none)
    slice_fn : measures support filament of meshes at one scale; None when no slicer
    """
    limited = problem.limits is not None and bool(problem.limits.names)
    judged = candidates[: max(top_k, 1)]
    for c in judged:
        if limited:
            stepped = step_back(problem, c.x)
            if stepped.stepped:
                c.x, c.t = stepped.x, stepped.t
                c.objective = float(problem.evaluate(c.x[None])[0])
            c.limits = stepped.measured
    rest_x = problem.rest_point()
    rest = Candidate("rest", rest_x, float(problem.evaluate(rest_x[None])[0]), 1.0)
    if limited:  # the rest pose keeps every limit by construction: it is only measured
        rest.limits = measure_result(problem, rest_x)
    considered = judged + [rest]
    if top_k <= 0 or slice_fn is None:
        return Selection(judged[0], considered, "objective")
    # The rest shape first: it sets the print scale (SliceFunction).
    supports = list(slice_fn([problem.deform(c.x) for c in [rest] + judged]))
    supports = supports[1:] + supports[:1]
    for c, mm in zip(considered, supports):
        c.slicer_support_mm = float(mm)
    measured = [i for i, c in enumerate(considered) if math.isfinite(c.slicer_support_mm)]
    if not measured:
        return Selection(judged[0], considered, "objective")
    # The least support wins; among equals the better proxy value (earlier in the list).
    best = min(measured, key=lambda i: (considered[i].slicer_support_mm, i))
    return Selection(considered[best], considered, "slicer")
