"""Orient and deform as one search: deform from each of the k best distinct placements, let the slicer pick.

The sequential search (orient, judge the orientation alone, deform that one)
never finds a turn that needs more support alone but less once deformed: it
deforms only the orientation it kept. ``mode=orient_deform`` with
``orientation.candidates = k > 1`` (the default) searches them together:

1. **Placements.** The orientation search (:mod:`optimizers.orientation`) ranks
   rigid turns by the proxy; the placements are the shape as given (always)
   and the best ``k - 1`` distinct turns (:func:`optimizers.orientation.distinct_orientations`,
   10 degrees apart in the direction they turn up, none within 10 degrees of
   the shape as given).
2. **Budget.** Half of what the orientation search left of ``budget`` is
   split equally between the placements (:func:`split_budget`), each
   deformation one batched optimizer run on its turned rig with the same
   seed; the other half continues the run of the placement that
   needs the least support by the slicer at its first turn after that (by the
   objective without a slicer; :data:`FOCUS_SHARE`, PSO resumed from its swarm;
   an optimizer that cannot resume gets the whole split equally).
3. **One judge.** Every placement's best stepped-back candidates (each
   placement's best by the objective, then the best of all of them up to
   ``select.slicer_top_k``) and every turned placement alone are judged
   together against the shape as given by :func:`experiments.select.judge_by_slicer`:
   the same one-turn first pass, finalists at every turn and paired noise
   rule as every other judge of the app, so the result is never worse than
   the shape as given by the slicer's turn-averaged measure. The objective
   values of different placements are comparable (every term is normalised
   by a rotation-invariant rest size), which is what ranks them without a slicer.
4. **Shares.** When the winner is a turned placement's deformation, that
   placement alone is sliced at every turn too, so the reduction splits into
   the turn's share and the deformation's share over the same turns.

result.json's ``placements`` lists each one: its rotation, the turn in words,
its proxy value, its support alone and after deformation (with the turns
each figure is the mean of), and what its deformation spent.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from supportless.framework.problems.limits import measure_result, step_back
from supportless.framework.rigging.orientation import OrientationResult, rotate_rig
from supportless.framework.problems.pipeline import Prepared
from supportless.framework.problems.problem import OutputSurface, Problem
from supportless.optimizers import Archive, IterationInfo, OptimizeResult, Optimizer, Status, Termination
from supportless.optimizers.orientation import distinct_orientations, orientation_at
from supportless.optimizers.restarts import Restarts, best_of, minimize_restarts, restart_seed, split_termination

from .select import Candidate, Selection, candidate_points, judge_by_slicer, with_every_search

__all__ = [
    "AS_GIVEN", "DEFAULT_CANDIDATES", "Placement", "PlacementOutcome", "choose_placements", "identity_of",
    "judge_placements", "split_budget", "turn_in_words",
]

#: orientation.candidates: the placements deformed (the shape as given and the best k - 1 turns).
DEFAULT_CANDIDATES = 3
#: The label of the shape as given among the placements.
AS_GIVEN = "as given"
#: Two placements differ when the directions they turn up are this far apart (degrees).
DISTINCT_DEGREES = 10.0


@dataclass(frozen=True, eq=False)
class Placement:
    """One placement the joint search deforms from.

    label : "as given" or "turn N" (N-th best distinct turn by the proxy)
    orientation : the rigid turn (the identity for the shape as given)
    prepared : the turned rig and full-resolution surface
    problem : the Problem of ``prepared`` (the deformation is optimised on it)
    energy : the orientation term's value at this placement (the proxy that ranked it)
    """

    label: str
    orientation: OrientationResult
    prepared: Prepared
    problem: Problem
    energy: float

    @property
    def is_given(self) -> bool:
        return self.label == AS_GIVEN


def identity_of(found: OrientationResult) -> OrientationResult:
    """The orientation that keeps the shape as given (same centre, no turn)."""
    return dataclasses.replace(
        found, rotation=np.eye(len(found.center)), angles=np.zeros_like(found.angles),
        energy_after=found.energy_before, parameters=np.zeros_like(found.parameters),
    )


def choose_placements(
    prepared: Prepared, search: OptimizeResult, found: OrientationResult, build: Callable[[Prepared], Problem],
    count: int, up: np.ndarray, given_problem: Problem | None = None,
) -> tuple[Placement, ...]:
    """The shape as given and the best ``count - 1`` distinct turns of ``search`` (module docstring, step 1).

    ``build`` makes a Problem of a prepared shape; ``given_problem`` is the shape
    as given's, when the caller has it already.
    """
    up = np.asarray(up, dtype=float)
    identity = identity_of(found)
    given = Placement(AS_GIVEN, identity, prepared, given_problem if given_problem is not None else build(prepared), found.energy_before)
    chosen = [given]
    cos_min = math.cos(math.radians(DISTINCT_DEGREES))
    # More than asked for: turns within 10 degrees of the shape as given are dropped below.
    for x, energy in distinct_orientations(search, up, count + 1, DISTINCT_DEGREES):
        if len(chosen) >= count:
            break
        turn = orientation_at(x, energy, found.center, found.energy_before, found.evaluations)
        if float((turn.rotation.T @ up) @ up) > cos_min:
            continue  # the shape as given, up to a spin about the print direction
        turned = Prepared(
            prepared.name, rotate_rig(prepared.rig, turn),
            OutputSurface(turn.apply(prepared.output.vertices), prepared.output.faces, prepared.output.weights),
            prepared.notices, prepared.seconds,
        )
        chosen.append(Placement(f"turn {len(chosen)}", turn, turned, build(turned), float(energy)))
    return tuple(chosen)


def split_budget(termination: Termination, count: int) -> list[Termination]:
    """Each placement's share of the deformation's limits: the evaluations (and seconds)
    split equally, the first placements getting the remainder; every share at least one."""
    if count < 1:
        raise ValueError("split the budget between at least one placement")
    shares = []
    for i in range(count):
        changes: dict[str, Any] = {}
        if termination.max_evaluations is not None:
            base, extra = divmod(int(termination.max_evaluations), count)
            changes["max_evaluations"] = max(base + (1 if i < extra else 0), 1)
        if termination.max_seconds is not None:
            changes["max_seconds"] = termination.max_seconds / count
        shares.append(dataclasses.replace(termination, **changes))
    return shares


def turn_in_words(rotation: np.ndarray, up: Sequence[float]) -> str:
    """What a rigid turn does to a part, for a person: which of its sides now faces up.

    ``rotation`` takes the part as given to its placement; the side of the part
    that ends up facing the print direction is ``R^T up`` in the file's frame.
    """
    R = np.asarray(rotation, dtype=float)
    up = np.asarray(up, dtype=float)
    up = up / np.linalg.norm(up)
    side = R.T @ up
    tilt = math.degrees(math.acos(float(np.clip(side @ up, -1.0, 1.0))))
    if tilt < 1.0:
        spin = math.degrees(math.acos(float(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))) if R.shape == (3, 3) else 0.0
        return "kept upright" if spin < 1.0 else f"kept upright, spun {spin:.0f} deg about the print direction"
    if tilt > 179.0:
        return "turned upside down"
    names = ("x", "y", "z")[: len(side)]
    axis = int(np.argmax(np.abs(side)))
    if abs(side[axis]) > math.cos(math.radians(5.0)):
        facing = f"its {'+' if side[axis] > 0 else '-'}{names[axis]} side"
    else:
        facing = "the side along (" + ", ".join(f"{v:+.2f}" for v in side) + ")"
    return f"tilted {tilt:.0f} deg so that {facing} faces up"


@dataclass
class PlacementOutcome:
    """What one placement gave: its deformation's result and the candidates the judge saw."""

    placement: Placement
    result: OptimizeResult | None  # None: not deformed (the run was stopped before it)
    alone: Candidate  # the placement itself, x = 0 on its rig
    deformed: list[Candidate] = field(default_factory=list)  # stepped back, best objective first
    seconds: float = 0.0  # its optimizer runs
    ranking_seconds: float = 0.0  # the slices that chose it for the budget's second half
    #: Every independent search's result when optimizer.restarts > 1 (``result`` is the best,
    #: with all their evaluations); each one's optimum goes to the judge.
    optima: list = field(default_factory=list)

    def candidates(self) -> list[Candidate]:
        """The optimum, every other search's optimum, then the archive (:func:`.select.with_every_search`)."""
        if self.result is None:
            return []
        found = candidate_points(self.result, self.placement.problem)
        return with_every_search(found, Restarts(self.result, self.optima)) if len(self.optima) > 1 else found

    def best_deformed(self) -> Candidate | None:
        """The deformed candidate with the least support (mean over every turn, else the first turn)."""
        sliced = [c for c in self.deformed if c.slicer_turns_mm and math.isfinite(c.slicer_turns_mm[0])]
        if not sliced:
            return self.deformed[0] if self.deformed else None
        full = [c for c in sliced if math.isfinite(c.slicer_support_mm)]
        return min(full, key=lambda c: c.slicer_support_mm) if full else min(sliced, key=lambda c: c.slicer_turns_mm[0])

    def as_dict(self, up: Sequence[float]) -> dict[str, Any]:
        p = self.placement

        def support(c: Candidate | None) -> dict[str, Any] | None:
            if c is None or not c.slicer_turns_mm:
                return None
            turns = [float(v) if math.isfinite(v) else None for v in c.slicer_turns_mm]
            sliced = [v for v in turns if v is not None]
            return {
                "source": c.source, "objective": _plain(c.objective),
                # the mean over every turn when it was sliced at all of them, else its one-turn figure
                "slicer_support_mm": _plain(c.slicer_support_mm) if math.isfinite(c.slicer_support_mm) else (sliced[0] if sliced else None),
                "turns_sliced": len(sliced), "slicer_turns_mm": turns,
            }

        best = self.best_deformed()
        return {
            "label": p.label,
            "rotation": np.asarray(p.orientation.rotation).tolist(),
            "angles": np.asarray(p.orientation.angles).tolist(),
            "turn": turn_in_words(p.orientation.rotation, up),
            "energy": _plain(p.energy),
            "alone": support(self.alone),
            "deformed": support(best) if best is not None else None,
            "evaluations": None if self.result is None else int(self.result.nfev),
            "seconds": float(self.seconds),
            "status": None if self.result is None else str(self.result.status),
        }


def _plain(v: float) -> float | None:
    return float(v) if isinstance(v, (int, float, np.floating)) and math.isfinite(v) else None


#: The share of the deformation's budget that continues the most promising placement (step 2).
FOCUS_SHARE = 0.5


def _scaled(termination: Termination, share: float) -> Termination:
    """``termination`` with its evaluations and seconds scaled by ``share`` (at least one evaluation)."""
    changes: dict[str, Any] = {}
    if termination.max_evaluations is not None:
        changes["max_evaluations"] = max(int(round(share * termination.max_evaluations)), 1)
    if termination.max_seconds is not None:
        changes["max_seconds"] = share * termination.max_seconds
    return dataclasses.replace(termination, **changes)


def deform_placements(
    placements: Sequence[Placement], optimizer: Optimizer, termination: Termination, *, seed: int,
    callbacks: Iterable[Callable[[IterationInfo], Any]] = (), archive: int = 16, focus: float = FOCUS_SHARE,
    slice_fn=None, restarts: int = 1,
) -> list[PlacementOutcome]:
    """Deform every placement on its share of ``termination`` (module docstring, step 2).

    Two rounds when there are several placements and the optimizer can resume
    (PSO): first ``1 - focus`` of the budget is split equally, one run per
    placement; then the rest continues the run (its swarm resumed) of the most
    promising placement, so it gets the most and every placement still has a
    result for the final judge. The most promising is the slicer's pick when
    ``slice_fn`` is given (each placement's better of itself alone and its
    optimum so far, at the first turn: :func:`most_promising`; the proxy ranks
    a part's turns wrongly often enough, the bunny's by a factor of two), else
    the least objective, feasible first. Otherwise (one placement, or an
    optimizer that cannot resume) the whole budget is split equally.

    ``restarts`` > 1 (optimizer.restarts) splits the second round between the
    resumed run and ``restarts - 1`` fresh independent searches of the same
    placement (in one round: each placement's share between ``restarts``
    searches), every one's optimum judged (optimizers/restarts.py).

    The callbacks see one run: evaluations and seconds go on from the runs
    before. A run that stops for an interrupt or an error ends the loop; the
    placements after it are not deformed (their outcome's ``result`` is None).
    """
    callbacks = list(callbacks)
    outcomes: list[PlacementOutcome] = []
    done = [0, 0.0]  # evaluations and seconds of the runs so far, for the callbacks
    two_rounds = len(placements) > 1 and optimizer.supports_resume and 0 < focus < 1 and termination.max_evaluations is not None
    first = _scaled(termination, 1 - focus) if two_rounds else termination
    stopped = False

    def shifted(offset: tuple[int, float]):
        def callback(info: IterationInfo) -> None:
            moved = dataclasses.replace(info, nfev=info.nfev + offset[0], seconds=info.seconds + offset[1])
            for c in callbacks:
                c(moved)
        return callback

    for placement, share in zip(placements, split_budget(first, len(placements))):
        problem = placement.problem
        alone = Candidate("rest" if placement.is_given else f"{placement.label}", problem.rest_point(), math.nan)
        if stopped:
            outcomes.append(PlacementOutcome(placement, None, alone))
            continue
        started = time.perf_counter()
        # Two rounds: the first is one search each (the second adds the restarts); one round: all of them here.
        searches = minimize_restarts(
            optimizer, problem, problem.lower, problem.upper, termination=share, seed=seed,
            count=1 if two_rounds else restarts, callbacks=[shifted((done[0], done[1]))], archive_size=archive,
        )
        result = searches.result
        outcomes.append(PlacementOutcome(placement, result, alone, seconds=time.perf_counter() - started,
                                         optima=searches.optima if len(searches.optima) > 1 else []))
        done[0] += int(result.nfev)
        done[1] += float(result.seconds)
        stopped = result.status in (Status.INTERRUPTED, Status.ERROR)
    if not two_rounds or stopped:
        return outcomes
    left = termination.max_evaluations - done[0]
    ran = [o for o in outcomes if o.result is not None and o.result.checkpoint is not None]
    if left < 1 or not ran:
        return outcomes
    ranking = time.perf_counter()
    best = most_promising(ran, slice_fn) if slice_fn is not None else min(
        ran, key=lambda o: (o.result.violation > 0, o.result.violation, o.result.fun)
    )
    best.ranking_seconds = time.perf_counter() - ranking
    before = best.result
    rest = Termination(max_evaluations=left, max_seconds=None if termination.max_seconds is None else max(termination.max_seconds - done[1], 1e-9))
    shares = split_termination(rest, max(1, restarts))
    limits: dict[str, Any] = {"max_evaluations": int(before.nfev) + shares[0].max_evaluations}
    if termination.max_seconds is not None:
        limits["max_seconds"] = float(before.seconds) + shares[0].max_seconds
    problem = best.placement.problem
    started = time.perf_counter()
    result = optimizer.minimize(
        problem, problem.lower, problem.upper, termination=dataclasses.replace(termination, **limits), seed=seed,
        callbacks=[shifted((done[0] - int(before.nfev), done[1] - float(before.seconds)))], resume=before.checkpoint,
        archive=Archive(problem.lower, problem.upper, size=archive),
    )
    optima = [result]
    done[0] += int(result.nfev) - int(before.nfev)
    done[1] += float(result.seconds) - float(before.seconds)
    for index, share in enumerate(shares[1:], start=1):
        if result.status in (Status.INTERRUPTED, Status.ERROR) or share.max_evaluations < 1:
            break
        # A fresh, independent search of the same placement on its share (search 0 is the resumed one).
        fresh = optimizer.minimize(
            problem, problem.lower, problem.upper,
            termination=dataclasses.replace(termination, max_evaluations=share.max_evaluations, max_seconds=share.max_seconds),
            seed=restart_seed(seed, index), callbacks=[shifted((done[0], done[1]))], archive=Archive(problem.lower, problem.upper, size=archive),
        )
        optima.append(fresh)
        done[0] += int(fresh.nfev)
        done[1] += float(fresh.seconds)
        if fresh.status in (Status.INTERRUPTED, Status.ERROR):
            break
    if len(optima) > 1:
        result = best_of(optima, problem.lower, problem.upper, archive)
        best.optima = optima
    best.result = result
    best.seconds += time.perf_counter() - started
    return outcomes


def most_promising(outcomes: Sequence[PlacementOutcome], slice_fn) -> PlacementOutcome:
    """The placement whose better of itself alone and its optimum so far needs the least
    support at the slicer's first turn (ties: the earlier placement). The shape as given
    comes first in the slices (the reference); the final judge's slice function keeps
    every slice for the run, so the placements alone are not sliced again later."""
    given = next((o for o in outcomes if o.placement.is_given), outcomes[0])
    meshes = [given.placement.problem.deform(given.alone.x)]
    owners: list[int] = [outcomes.index(given)]
    for i, o in enumerate(outcomes):
        if o is not given:
            meshes.append(o.placement.problem.deform(o.alone.x))
            owners.append(i)
    for i, o in enumerate(outcomes):
        meshes.append(o.placement.problem.deform(np.asarray(o.result.x, dtype=float)))
        owners.append(i)
    first = np.asarray(slice_fn(meshes, [0.0]), dtype=float).reshape(len(meshes))
    least = np.full(len(outcomes), math.inf)
    for owner, value in zip(owners, first):
        if math.isfinite(value):
            least[owner] = min(least[owner], value)
    if not np.isfinite(least).any():
        return min(outcomes, key=lambda o: (o.result.violation > 0, o.result.violation, o.result.fun))
    return outcomes[int(np.argmin(least))]


def judge_placements(
    outcomes: Sequence[PlacementOutcome], *, top_k: int, slice_fn, turns: int, finalists: int,
) -> tuple[int, Selection]:
    """Step every placement's best candidates back into its limits and judge them all
    against the shape as given (module docstring, steps 3 and 4).

    Returns
    -------
    (index of the chosen placement, its Selection): the Selection's candidates are
    that placement's, then its turned shape alone (a turned placement), then the
    shape as given (last, the reference); ``chosen`` is the winner.
    """
    given = next(o for o in outcomes if o.placement.is_given)
    per_placement: list[list[Candidate]] = []
    for o in outcomes:
        per_placement.append(o.candidates())
    # Each placement's best, then the best of all the rest by the objective, up to top_k.
    picked: list[tuple[int, Candidate]] = [(i, c[0]) for i, c in enumerate(per_placement) if c]
    rest = sorted(((i, c) for i, cs in enumerate(per_placement) for c in cs[1:]), key=lambda ic: ic[1].objective)
    picked += rest[: max(max(top_k, 1) - len(picked), 0)]
    for i, c in picked:
        problem = outcomes[i].placement.problem
        if problem.limits is not None and problem.limits.names:
            stepped = step_back(problem, c.x)
            if stepped.stepped:
                c.x, c.t = stepped.x, stepped.t
            c.limits = stepped.measured
        c.objective = float(problem.evaluate(c.x[None])[0])
        c.source = c.source if outcomes[i].placement.is_given else f"{outcomes[i].placement.label}: {c.source}"
        outcomes[i].deformed.append(c)
    for o in outcomes:
        o.deformed.sort(key=lambda c: c.objective)
        problem = o.placement.problem
        o.alone.objective = float(problem.evaluate(o.alone.x[None])[0])
        if problem.limits is not None and problem.limits.names:
            o.alone.limits = measure_result(problem, o.alone.x)
    # The pool: the shape as given (the reference), each turned placement alone, the deformed candidates.
    pool: list[tuple[int, Candidate]] = [(outcomes.index(given), given.alone)]
    pool += [(i, o.alone) for i, o in enumerate(outcomes) if not o.placement.is_given]
    pool += sorted(((i, c) for i, o in enumerate(outcomes) for c in o.deformed), key=lambda ic: ic[1].objective)

    def selection_of(index: int, chosen: Candidate, judged_by: str, turns_deg=(), note=None, gain=math.nan, allowance=math.nan, seconds=0.0):
        o = outcomes[index]
        considered = list(o.deformed) + ([] if o.placement.is_given else [o.alone]) + [given.alone]
        return index, Selection(chosen, considered, judged_by, tuple(turns_deg), note, gain, allowance, seconds)

    if top_k <= 0 or slice_fn is None:
        # No slicer: the least objective over every placement's candidates (a placement alone included).
        index, best = min(
            ((i, c) for i, c in pool if math.isfinite(c.objective)), key=lambda ic: ic[1].objective, default=pool[0],
        )
        return selection_of(index, best, "objective")
    started = time.perf_counter()
    meshes = [outcomes[i].placement.problem.deform(c.x) for i, c in pool]
    verdict = judge_by_slicer(meshes, slice_fn, turns, finalists, "placement or deformation", "the shape as given")
    supports = verdict.supports
    if verdict.chosen is not None and len(verdict.turns_deg) > 1:
        index, chosen = pool[verdict.chosen]
        o = outcomes[index]
        if chosen is not o.alone and not o.placement.is_given:
            # The turn's own share over the same turns: its placement alone at every turn.
            j = next(k for k, (i, c) in enumerate(pool) if c is o.alone)
            if not np.isfinite(supports[j]).all():
                supports[j, 1:] = np.asarray(slice_fn([meshes[0], meshes[j]], verdict.turns_deg[1:]), dtype=float)[1]
    for (i, c), row in zip(pool, supports):
        c.slicer_turns_mm = tuple(float(v) for v in row)
        c.slicer_support_mm = float(row.mean()) if np.isfinite(row).all() else math.nan
    seconds = time.perf_counter() - started
    if verdict.chosen is None:
        index, best = min(((i, c) for i, c in pool if math.isfinite(c.objective)), key=lambda ic: ic[1].objective, default=pool[0])
        return selection_of(index, best, "objective", verdict.turns_deg, verdict.note, seconds=seconds)
    index, chosen = pool[verdict.chosen]
    return selection_of(
        index, chosen, "slicer", verdict.turns_deg, verdict.note,
        verdict.gains.get(verdict.chosen, 0.0), verdict.allowances.get(verdict.chosen, 0.0), seconds,
    )
