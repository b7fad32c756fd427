"""The final judge: pick the returned result among the run's best distinct candidates.

The optimizer minimises a proxy of the support; the slicer is what a printer
pays for. After the run the candidates (the optimum and the archive of the
best distinct feasible points, ranked by the proxy) are each stepped back to
keep every limit on the written surface, and the rest pose is added. When
PrusaSlicer is installed and ``select.slicer_top_k > 0`` they are judged by
the slicer (:func:`judge_by_slicer`):

1. First pass: the rest pose and the top K are sliced at one turn (0 degrees).
2. Only candidates that can still win go on: those with less support than the
   rest pose at that turn, at most ``finalists`` of them (the least support first).
3. Second pass: the rest pose and the finalists are sliced at the other S - 1
   turns k * 90 / S degrees about the print direction (``select.turns``), so
   each has S slices at the same turns, and its support is their mean.
4. The noise rule (:func:`clear_gain`): a finalist replaces the rest pose only
   when its mean support is lower than the rest pose's by more than half the
   rest pose's spread plus half its own (spread: most minus least support of
   one turn), the difference taken turn by turn over the same turns. Of the
   finalists that pass, the least mean support wins; if none passes, the rest
   pose is returned and the selection's ``note`` says so.

With the slicer on, a result is therefore never worse than the rest shape by
the slicer's turn-averaged measure, and a gain smaller than the slicer's own
alignment noise is not taken. The orientation judge
(:func:`experiments.solve.judge_orientation`) follows the same rule, with the
shape as given in the rest pose's place.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from supportless.framework.problems.limits import measure_result, step_back

__all__ = ["Candidate", "Selection", "SliceFunction", "SlicerVerdict", "DEFAULT_FINALISTS", "candidate_points", "clear_gain", "judge_by_slicer", "select"]

#: slice_fn(list of (vertices, faces), angles in degrees) -> array (meshes, angles)
#: of support filament in mm, each mesh turned by each angle about the print
#: direction (NaN when not measured). The first mesh is the reference (the rest
#: shape, or the shape as given): the print size is its largest extent and every
#: other mesh is printed at its scale.
SliceFunction = Callable[[Sequence[tuple[np.ndarray, np.ndarray]], Sequence[float]], np.ndarray]

#: Candidates sliced at every turn besides the rest pose (the best of the first pass).
DEFAULT_FINALISTS = 2


def clear_gain(rest: Sequence[float], candidate: Sequence[float]) -> tuple[bool, float, float]:
    """The noise rule: does ``candidate`` need clearly less support than ``rest``?

    Both are support filament sliced at the same turns (paired). The gain is
    the mean over the turns of rest minus candidate; the allowance is half the
    rest's spread plus half the candidate's (spread: largest minus least
    value). The candidate wins when gain > allowance. With one turn there is
    no spread, and any gain > 0 wins.

    Returns
    -------
    (wins, gain, allowance), in the units of the values
    """
    rest, candidate = np.asarray(rest, dtype=float), np.asarray(candidate, dtype=float)
    if rest.shape != candidate.shape or rest.ndim != 1 or rest.size == 0:
        raise ValueError("give the rest and the candidate sliced at the same turns")
    if not (np.isfinite(rest).all() and np.isfinite(candidate).all()):
        return False, math.nan, math.nan
    gain = float(np.mean(rest - candidate))
    allowance = 0.5 * float(np.ptp(rest)) + 0.5 * float(np.ptp(candidate))
    return gain > allowance, gain, allowance


@dataclass(frozen=True)
class SlicerVerdict:
    """What :func:`judge_by_slicer` found.

    chosen : index of the winner among the meshes given (0: the reference, the rest shape)
    turns_deg : the S turns
    supports : (meshes, S) support in mm; NaN where not sliced (a candidate left
        after the first pass has only its first turn) or where a slice failed
    finalists : indices sliced at every turn besides the reference
    gains, allowances : per finalist, :func:`clear_gain`'s gain and allowance in mm
    note : one line for the summary when the reference is kept or could not be measured
    """

    chosen: int | None
    turns_deg: tuple[float, ...]
    supports: np.ndarray
    finalists: tuple[int, ...]
    gains: dict[int, float]
    allowances: dict[int, float]
    note: str | None = None

    def mean(self, i: int) -> float:
        row = self.supports[i]
        return float(row.mean()) if np.isfinite(row).all() else math.nan


def judge_by_slicer(
    meshes, slice_fn: SliceFunction, turns: int, finalists: int = DEFAULT_FINALISTS,
    what: str = "candidate", reference: str = "the rest shape",
) -> SlicerVerdict:
    """Judge ``meshes[1:]`` against the reference ``meshes[0]`` by the slicer in
    two passes with the noise rule (module docstring, steps 1-4).

    ``chosen`` is None when the reference's first slice failed (nothing can be
    compared); ties among winners go to the earlier mesh (the better proxy value).
    """
    from supportless.experiments.measure.slicer import turn_angles

    angles = turn_angles(turns)
    supports = np.full((len(meshes), len(angles)), math.nan)
    supports[:, :1] = np.asarray(slice_fn(list(meshes), angles[:1]), dtype=float).reshape(len(meshes), 1)
    first = supports[:, 0]
    if not math.isfinite(first[0]):
        return SlicerVerdict(None, angles, supports, (), {}, {}, f"the slicer could not measure {reference}; the {what}s are judged by the objective")
    # Only those that can still win: less support than the reference at the first turn.
    hopeful = sorted((i for i in range(1, len(meshes)) if math.isfinite(first[i]) and first[i] < first[0]), key=lambda i: (first[i], i))
    chosen_ones = tuple(hopeful[: max(finalists, 0)])
    if len(angles) > 1:
        again = [0, *chosen_ones]
        supports[again, 1:] = np.asarray(slice_fn([meshes[i] for i in again], angles[1:]), dtype=float).reshape(len(again), len(angles) - 1)
    gains, allowances, winners = {}, {}, []
    for i in chosen_ones:
        wins, gains[i], allowances[i] = clear_gain(supports[0], supports[i])
        if wins:
            winners.append(i)
    if winners:
        best = min(winners, key=lambda i: (float(supports[i].mean()), i))
        return SlicerVerdict(best, angles, supports, chosen_ones, gains, allowances)
    rest_mean = float(supports[0].mean()) if np.isfinite(supports[0]).all() else math.nan
    if chosen_ones:
        i = max(chosen_ones, key=lambda i: gains[i] if math.isfinite(gains[i]) else -math.inf)
        note = (
            f"no {what} beats {reference} by more than the slicer's turn-to-turn noise "
            f"(best: {gains[i]:.0f} mm less of {rest_mean:.0f} mm over {len(angles)} turns, noise allowance {allowances[i]:.0f} mm)"
        )
    else:
        note = f"no {what} needs less support than {reference} at the first turn ({first[0]:.0f} mm)"
    return SlicerVerdict(0, angles, supports, chosen_ones, gains, allowances, note)


@dataclass
class Candidate:
    """One point the judge considered."""

    source: str  # "optimum", "archive N", "rest"
    x: np.ndarray
    objective: float
    t: float = 1.0  # the step-back's scale (1: as found)
    limits: dict[str, float] = field(default_factory=dict)
    slicer_support_mm: float = math.nan  # the mean over every turn (NaN: not sliced at every turn)
    slicer_turns_mm: tuple[float, ...] = ()  # support at each turn (NaN: not sliced at it)

    @property
    def slicer_support_min_mm(self) -> float:
        return min(self.slicer_turns_mm) if math.isfinite(self.slicer_support_mm) else math.nan

    @property
    def slicer_support_max_mm(self) -> float:
        return max(self.slicer_turns_mm) if math.isfinite(self.slicer_support_mm) else math.nan

    def as_dict(self) -> dict[str, Any]:
        def plain(v):
            return float(v) if isinstance(v, (float, np.floating)) and math.isfinite(v) else None

        return {
            "source": self.source,
            "objective": plain(self.objective),
            "t": float(self.t),
            "limits": {k: plain(v) for k, v in self.limits.items()},
            "slicer_support_mm": plain(self.slicer_support_mm),
            "slicer_support_min_mm": plain(self.slicer_support_min_mm),
            "slicer_support_max_mm": plain(self.slicer_support_max_mm),
            "slicer_turns_mm": [plain(v) for v in self.slicer_turns_mm],
            "x": [float(v) for v in self.x],
        }


@dataclass
class Selection:
    """The chosen candidate and every candidate considered, in proxy order (rest last)."""

    chosen: Candidate
    candidates: list[Candidate]
    judged_by: str  # "slicer" or "objective"
    turns_deg: tuple[float, ...] = ()  # the slicer's turns (empty: not sliced)
    note: str | None = None  # why the rest shape was kept, for the summary
    gain_mm: float = math.nan  # the chosen one's paired gain over the rest (clear_gain)
    allowance_mm: float = math.nan  # and the noise it had to beat
    seconds: float = 0.0  # wall time of the slicing

    def as_dict(self) -> dict[str, Any]:
        plain = lambda v: float(v) if math.isfinite(v) else None  # noqa: E731
        return {
            "judged_by": self.judged_by,
            "turns_deg": list(self.turns_deg),
            "note": self.note,
            "gain_mm": plain(self.gain_mm),
            "allowance_mm": plain(self.allowance_mm),
            "seconds": float(self.seconds),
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


def with_every_search(candidates: list[Candidate], searches) -> list[Candidate]:
    """``candidates`` with the optimum of every other independent search of the run
    (optimizers.restarts.Restarts) right after the run's own optimum, best first, so
    that the judge slices each search's pick before the archive's runners-up."""
    # By position, not by ==: results hold arrays, which == compares element-wise.
    others = [(i, r) for i, r in enumerate(searches.optima) if r is not searches.result and not np.array_equal(r.x, searches.result.x)]
    if not others:
        return candidates
    extra = []
    for i, r in sorted(others, key=lambda ir: (ir[1].violation > 0, ir[1].fun)):
        x = np.asarray(r.x, dtype=float)
        if not any(np.array_equal(x, c.x) for c in candidates[:1] + extra):
            extra.append(Candidate(f"search {i} optimum", x, float(r.fun)))
    rest = [c for c in candidates[1:] if not any(np.array_equal(c.x, e.x) for e in extra)]
    return candidates[:1] + extra + rest


def select(
    problem, candidates: list[Candidate], *, top_k: int, slice_fn: SliceFunction | None,
    turns: int = 1, finalists: int = DEFAULT_FINALISTS,
) -> Selection:
    """Step the candidates back into the limits and pick one (module docstring).

    Parameters
    ----------
    problem : Problem with limits (or without: nothing is stepped back)
    candidates : from :func:`candidate_points`, optimum first
    top_k : how many candidates the slicer judges besides the rest pose (0: none)
    slice_fn : measures support filament of meshes at one scale and given turns; None when no slicer
    turns : S, the turns about the print direction every compared figure is the mean of
    finalists : candidates sliced at all S turns after the first pass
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
    # The rest shape first: it sets the print scale and is the reference (SliceFunction).
    order = [rest] + judged
    started = time.perf_counter()
    verdict = judge_by_slicer([problem.deform(c.x) for c in order], slice_fn, turns, finalists, "candidate")
    for c, row in zip(order, verdict.supports):
        c.slicer_turns_mm = tuple(float(v) for v in row)
        c.slicer_support_mm = float(row.mean()) if np.isfinite(row).all() else math.nan
    seconds = time.perf_counter() - started
    if verdict.chosen is None:
        return Selection(judged[0], considered, "objective", verdict.turns_deg, verdict.note, seconds=seconds)
    return Selection(
        order[verdict.chosen], considered, "slicer", verdict.turns_deg, verdict.note,
        verdict.gains.get(verdict.chosen, 0.0), verdict.allowances.get(verdict.chosen, 0.0), seconds,
    )
