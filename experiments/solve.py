"""The one solve path: a prepared shape -> orientation search and/or deformation -> Solution, for every mode.

``supportless run``, ``benchmarks/bench_outcome.py`` and any script solve
through :func:`solve` (or its two steps, :func:`plan` then :meth:`Plan.run`,
when they record something between them), so a mode is changed here once:

``deform``          the optimizer on the shape as given;
``orient``          the orientation search (:mod:`optimizers.orientation`),
                    then the turned shape itself (x = 0 on the turned rig);
``orient_deform``   the orientation search, then the optimizer on the turned rig.

The orientation search is an optimizer like the others: its evaluations are
counted by the same machinery and stopped by the same :class:`Termination`.
A :class:`Budget` says whether the orientation search and the deformation
share the limits (the app: ``budget`` counts every evaluation of a run, in
every mode) or the limits are the deformation's alone (the benchmarks' PSO
budget); the split is made here, once.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from supportless.framework.problems.energy import Printer
from supportless.framework.problems.limits import Limits
from supportless.framework.errors import ConfigError
from supportless.framework.rigging.orientation import OrientationResult, rotate_rig
from supportless.framework.problems.pipeline import Prepared, TermSpec, build_problem
from supportless.framework.problems.problem import OutputSurface, Problem
from supportless.optimizers import IterationInfo, OptimizeResult, Optimizer, Status, Termination
from supportless.optimizers.optimizer import interrupt_inside
from supportless.optimizers.orientation import OrientationOptions, distinct_orientations, orientation_at, search_orientation
from supportless.optimizers.restarts import minimize_restarts

from .schema import Mode
from .select import DEFAULT_FINALISTS, Selection, SliceFunction, candidate_points, judge_by_slicer, select, with_every_search

__all__ = ["Budget", "Judge", "Oriented", "Plan", "ProblemSpec", "Solution", "orient", "orientation_term", "plan", "solve"]

#: The energy term the app and the benchmarks orient for: the configured term of
#: this name (its variant and threshold), else this term with ORIENTATION_DEFAULT_PARAMS.
#: The core (the search, :func:`orient`) names no term: it is always passed in.
ORIENTATION_ENERGY = "overhang"
ORIENTATION_DEFAULT_PARAMS = {"variant": "area"}


def orientation_term(terms: Iterable[TermSpec]) -> TermSpec:
    """The term of ``terms`` the orientation search minimises (see :data:`ORIENTATION_ENERGY`)."""
    return next(
        (t for t in terms if t.name == ORIENTATION_ENERGY), TermSpec(ORIENTATION_ENERGY, 1.0, dict(ORIENTATION_DEFAULT_PARAMS))
    )


@dataclass(frozen=True)
class ProblemSpec:
    """How to build the Problem of a prepared rig: printer, energy terms and the box bounds of x."""

    printer: Printer
    terms: tuple[TermSpec, ...]
    max_angle_deg: float
    max_translation: float
    limits: Limits | None = None
    pivot: str = "centroid"  # handles.pivot: where the handles turn (framework.rigging.pivots)

    def build(self, prepared: Prepared) -> Problem:
        return build_problem(
            prepared,
            printer=self.printer,
            terms=self.terms,
            max_angle_deg=self.max_angle_deg,
            max_translation=self.max_translation,
            limits=self.limits,
            pivot=self.pivot,
        )


@dataclass(frozen=True)
class Budget:
    """What a solve may spend.

    Attributes
    ----------
    termination : Termination
        The limits. Evaluations and seconds bound the orientation search too
        when ``shared``; iterations, stall and target concern the deformation's
        optimizer only (the orientation search has iterations of its own).
    shared : bool
        True: the orientation search and the deformation share the limits, the
        deformation gets what the search left (the app's ``budget``). False: the
        limits are the deformation's alone and the search runs to its own end
        (the benchmarks' PSO budget).
    """

    termination: Termination
    shared: bool = True


@dataclass(frozen=True, eq=False)
class Oriented:
    """A prepared shape turned by the orientation search.

    prepared : the turned rig and full-resolution surface (weights kept)
    orientation : the rotation found, its energies before and after
    search : the search's OptimizeResult (evaluations, seconds, status)
    seconds : wall time of the search and of turning the shape
    judged : the orientations the slicer judged (:func:`judge_orientation`), if any
    """

    prepared: Prepared
    orientation: OrientationResult
    search: OptimizeResult
    seconds: float
    judged: tuple = ()

    @property
    def evaluations(self) -> int:
        return int(self.search.nfev)


def orient(
    prepared: Prepared,
    printer: Printer,
    term: TermSpec,
    *,
    seed: int = 0,
    termination: Termination | None = None,
    options: OrientationOptions | Mapping[str, Any] | None = None,
) -> Oriented:
    """The prepared rig turned to its best orientation for ``term``.

    The rotation is searched on the volume mesh's boundary (the surface the
    energies see); the weights are kept (a rigid motion does not change them)
    and the full-resolution output surface is turned with the rig.

    Raises
    ------
    KeyboardInterrupt, or the objective's exception, when the search was cut short by them.
    """
    started = time.perf_counter()
    rig = prepared.rig
    printer = printer.for_dim(rig.dim)
    solid = rig.solid
    given = dataclasses.asdict(options) if isinstance(options, OrientationOptions) else dict(options or {})
    found, search = search_orientation(
        solid.vertices, solid.boundary, printer, elements=solid.elements, seed=seed,
        energy=term.name, energy_params=dict(term.params), termination=termination, **given,
    )
    if search.status == Status.INTERRUPTED:
        raise KeyboardInterrupt("interrupted during the orientation search")
    if search.status == Status.ERROR and search.exception is not None:
        raise search.exception
    turned = rotate_rig(rig, found)
    output = OutputSurface(found.apply(prepared.output.vertices), prepared.output.faces, prepared.output.weights)
    notices = (f"oriented: {term.name} {found.energy_before:.4g} -> {found.energy_after:.4g}",)
    if search.status in (Status.MAX_EVALUATIONS, Status.MAX_SECONDS):
        # The limits were shared with the run and too small for the whole search.
        notices = (f"the orientation search was cut short: {search.message}",) + notices
    moved = Prepared(prepared.name, turned, output, prepared.notices + notices)
    return Oriented(moved, found, search, time.perf_counter() - started)


@dataclass(frozen=True)
class Judge:
    """How a deformation's result is chosen after the run (:mod:`.select`).

    top_k : candidates the slicer judges besides the rest pose (0: the optimum,
        stepped back into the limits, is returned)
    archive : distinct candidates the optimizer keeps for it
    slice_fn : support filament of meshes at one scale and given turns (None: no slicer)
    turns : S, the turns about the print direction each compared figure is the mean of
    finalists : candidates sliced at every turn after the one-turn first pass
    """

    top_k: int = 0
    archive: int = 16
    slice_fn: SliceFunction | None = None
    turns: int = 1
    finalists: int = DEFAULT_FINALISTS


@dataclass(eq=False)
class Solution:
    """What a solve found.

    mode : the mode solved
    problem : the Problem ``result.x`` is a point of (the turned rig's in the orient modes)
    result : the deformation's OptimizeResult; for ``orient``, the turned shape at x = 0
    oriented : the orientation search's outcome (None for ``deform``)
    evaluations, seconds : everything the solve spent, the orientation search included
    selection : the final judge's pick among the candidates (None for ``orient``);
        ``x`` is the point returned: the pick, within every limit
    placements : the joint search's placements (:mod:`.joint`), each as result.json lists it
        (empty for the other modes)
    """

    mode: Mode
    problem: Problem
    result: OptimizeResult
    oriented: Oriented | None
    evaluations: int
    seconds: float
    selection: Selection | None = None
    placements: tuple = ()

    @property
    def x(self) -> np.ndarray:
        if self.selection is not None:
            return np.asarray(self.selection.chosen.x, dtype=float)
        return np.asarray(self.result.x, dtype=float)


@dataclass(frozen=True, eq=False)
class Plan:
    """A solve after its orientation search, before its deformation (see :func:`plan`).

    problem : the Problem the deformation optimises (the turned rig's in the orient modes;
        the shape as given's in the joint search)
    oriented : the orientation search's outcome, or None
    termination : the deformation's share of the budget (None for ``orient``; in the joint
        search, every placement's together)
    placements : the joint search's placements (:func:`.joint.choose_placements`); empty
        unless ``orient_deform`` deforms more than one
    """

    mode: Mode
    problem: Problem
    oriented: Oriented | None
    termination: Termination | None
    seed: int
    placements: tuple = ()

    def run(
        self,
        optimizer: Optimizer | None,
        *,
        callbacks: Iterable[Callable[[IterationInfo], Any]] = (),
        resume: Any = None,
        judge: Judge | None = None,
        restarts: int = 1,
    ) -> Solution:
        """Optimise the deformation (or, for ``orient``, take the turned shape itself),
        then let the ``judge`` pick the result among the candidates, each within
        the limits on the written surface (:mod:`.select`). ``restarts`` independent
        searches share the deformation's budget, and every one's optimum goes
        to the judge (optimizers/restarts.py)."""
        if not self.mode.deforms:
            result = _orientation_only(self.problem, self.oriented)
            return Solution(self.mode, self.problem, result, self.oriented, result.nfev, result.seconds)
        if optimizer is None:
            raise ConfigError(f"mode {self.mode.value} optimises a deformation but no optimizer was given", "pass an optimizer")
        judge = judge if judge is not None else Judge()
        if self.placements:
            return self._run_joint(optimizer, callbacks, judge, restarts)
        problem = self.problem
        searches = minimize_restarts(
            optimizer, problem, problem.lower, problem.upper, termination=self.termination, seed=self.seed,
            count=restarts, callbacks=callbacks, archive_size=judge.archive, resume=resume,
        )
        result = searches.result
        searched = (self.oriented.evaluations, self.oriented.seconds) if self.oriented is not None else (0, 0.0)
        # An interrupted run is stepped back into the limits but not sliced: it stops now.
        top_k = 0 if result.status in (Status.INTERRUPTED, Status.ERROR) else judge.top_k
        candidates = with_every_search(candidate_points(result, problem), searches)
        try:
            selection = select(problem, candidates, top_k=top_k, slice_fn=judge.slice_fn, turns=judge.turns, finalists=judge.finalists)
        except (KeyboardInterrupt, SystemError) as error:
            if isinstance(error, SystemError) and not interrupt_inside(error):
                raise
            # Ctrl-C or SIGTERM while the judge slices: keep what was found, stepped back
            # into the limits (quick), and report the run as interrupted.
            selection = select(problem, candidate_points(result, problem), top_k=0, slice_fn=None)
            result = dataclasses.replace(
                result, status=Status.INTERRUPTED, success=False,
                message=f"interrupted while the final judge sliced the candidates; {result.message}",
            )
        return Solution(self.mode, problem, result, self.oriented, result.nfev + searched[0], result.seconds + searched[1], selection)

    def _run_joint(self, optimizer: Optimizer, callbacks, judge: Judge, restarts: int = 1) -> Solution:
        """The joint search (:mod:`.joint`): deform every placement, judge them all, keep the best."""
        from .joint import deform_placements, judge_placements


        outcomes = deform_placements(
            self.placements, optimizer, self.termination, seed=self.seed, callbacks=callbacks, archive=judge.archive,
            slice_fn=judge.slice_fn if judge.top_k > 0 else None, restarts=restarts,
        )
        results = [o.result for o in outcomes if o.result is not None]
        interrupted = next((r for r in results if r.status in (Status.INTERRUPTED, Status.ERROR)), None)
        top_k = 0 if interrupted is not None else judge.top_k
        try:
            index, selection = judge_placements(outcomes, top_k=top_k, slice_fn=judge.slice_fn, turns=judge.turns, finalists=judge.finalists)
        except (KeyboardInterrupt, SystemError) as error:
            if isinstance(error, SystemError) and not interrupt_inside(error):
                raise
            for o in outcomes:
                o.deformed.clear()
            index, selection = judge_placements(outcomes, top_k=0, slice_fn=None, turns=judge.turns, finalists=judge.finalists)
            interrupted = dataclasses.replace(
                results[-1], status=Status.INTERRUPTED, success=False,
                message=f"interrupted while the final judge sliced the candidates; {results[-1].message}",
            )
        # The judge's slicing time includes the slices that chose the placement for the budget's second half.
        selection.seconds += sum(o.ranking_seconds for o in outcomes)
        chosen = outcomes[index]
        placement = chosen.placement
        result = chosen.result if chosen.result is not None else results[-1]
        if interrupted is not None:
            result = dataclasses.replace(result, status=interrupted.status, success=False, message=interrupted.message)
        up = placement.problem.printer.up
        listed = tuple(o.as_dict(up) for o in outcomes)
        searched = self.oriented
        notice = f"placement judged by the slicer: {placement.label} ({listed[index]['turn']})"
        oriented = Oriented(
            dataclasses.replace(placement.prepared, notices=placement.prepared.notices + (notice,)),
            placement.orientation, searched.search, searched.seconds, listed,
        )
        evaluations = searched.evaluations + sum(int(r.nfev) for r in results)
        seconds = searched.seconds + sum(float(r.seconds) for r in results)
        return Solution(self.mode, placement.problem, result, oriented, evaluations, seconds, selection, listed)


def plan(
    prepared: Prepared,
    spec: ProblemSpec,
    mode: Mode | str,
    budget: Budget,
    *,
    seed: int,
    orientation_term: TermSpec | None = None,
    orientation_options: OrientationOptions | Mapping[str, Any] | None = None,
    problem: Problem | None = None,
    oriented: Oriented | None = None,
    judge: "Judge | None" = None,
    candidates: int = 1,
) -> Plan:
    """Run the orientation search the mode needs and split the budget.

    Parameters
    ----------
    prepared : the shape as given
    spec : how to build its Problem (and the turned one's)
    mode : deform, orient or orient_deform
    budget : the limits, and whether the orientation search shares them
    seed : of the orientation search and of the optimizer
    orientation_term : the energy term the orientation search minimises (the orient modes need it)
    orientation_options : :class:`OrientationOptions` of the search
    problem : ``spec.build(prepared)``, when the caller has built it already
    oriented : an orientation searched earlier for this shape, term and seed (reused, not searched
        again; judged here unless it was judged already)
    judge : with a slicer (``top_k > 0``), the orientation found is kept only when the
        slicer agrees it needs less support than the shape as given (:func:`judge_orientation`)
    candidates : orient_deform's placements (``orientation.candidates``): 1 deforms the one
        orientation the judge kept (the sequential search); k > 1 deforms the shape as given
        and the best k - 1 distinct turns and judges them all (:mod:`.joint`)
    """
    mode = Mode(mode)
    if not mode.orients:
        return Plan(mode, problem if problem is not None else spec.build(prepared), None, budget.termination, seed)
    if candidates < 1:
        raise ConfigError(f"orientation.candidates = {candidates} deforms no placement", "give orientation.candidates >= 1, e.g. 3")
    termination = budget.termination
    if oriented is None:
        if orientation_term is None:
            raise ConfigError(f"mode {mode.value} searches an orientation but no energy term was given for it", "pass orientation_term")
        oriented = orient(
            prepared, spec.printer, orientation_term, seed=seed,
            termination=_search_limits(termination, mode) if budget.shared else None,
            options=orientation_options,
        )
    if mode.deforms and candidates > 1:
        from .joint import choose_placements

        given_problem = problem if problem is not None else spec.build(prepared)
        placements = choose_placements(
            prepared, oriented.search, oriented.orientation, spec.build, candidates, spec.printer.for_dim(prepared.rig.dim).up, given_problem,
        )
        if budget.shared:
            termination = _after_orientation(termination, oriented)
        return Plan(mode, given_problem, oriented, termination, seed, placements)
    if not oriented.judged:  # a reused orientation is judged once, like a fresh one
        oriented = judge_orientation(prepared, oriented, judge, spec.printer.up)
    turned = spec.build(oriented.prepared)
    if not mode.deforms:
        return Plan(mode, turned, oriented, None, seed)
    if budget.shared:
        termination = _after_orientation(termination, oriented)
    return Plan(mode, turned, oriented, termination, seed)


def solve(
    prepared: Prepared,
    spec: ProblemSpec,
    mode: Mode | str,
    budget: Budget,
    optimizer: Optimizer | None,
    *,
    seed: int,
    callbacks: Iterable[Callable[[IterationInfo], Any]] = (),
    resume: Any = None,
    judge: Judge | None = None,
    **plan_options: Any,
) -> Solution:
    """:func:`plan`, then :meth:`Plan.run`: the whole solve in one call.

    ``callbacks`` and ``resume`` are the deformation optimizer's; ``plan_options``
    go to :func:`plan` (orientation_term, orientation_options, problem, oriented).

    Example::

        prepared = prepare("builtin:mushroom")
        spec = ProblemSpec(Printer.default(3), DEFAULT_TERMS, 15.0, 0.05)
        solution = solve(prepared, spec, "orient_deform", Budget(Termination(max_evaluations=3000)),
                         OPTIMIZERS.create("pso"), seed=0, orientation_term=TermSpec("overhang", 1.0, {"variant": "area"}))
    """
    return plan(prepared, spec, mode, budget, seed=seed, judge=judge, **plan_options).run(optimizer, callbacks=callbacks, resume=resume, judge=judge)


def judge_orientation(prepared: Prepared, oriented: Oriented, judge: "Judge | None", up: np.ndarray | None = None) -> Oriented:
    """The orientation PrusaSlicer prefers among the shape as given and the search's best few.

    The orientation search minimises a proxy. With a slicer (``judge.top_k``
    > 0) the ``top_k`` best distinct orientations it found
    (:func:`optimizers.orientation.distinct_orientations`, best first) are
    judged against the shape as given by :func:`experiments.select.judge_by_slicer`:
    a one-turn first pass, then the shape as given and the finalists at every
    turn, and an orientation replaces the shape as given only when its
    turn-averaged support is lower by more than the two spreads allow (ties:
    the better proxy value), so orienting never makes a part worse by a gain
    that is the slicer's noise. Every sliced orientation is recorded in
    ``Oriented.judged``.
    """
    if judge is None or judge.top_k <= 0 or judge.slice_fn is None or prepared.rig.dim != 3:
        return oriented
    found = oriented.orientation
    up = np.asarray(up if up is not None else (0.0, 0.0, 1.0), dtype=float)
    choices = [
        orientation_at(x, energy, found.center, found.energy_before, found.evaluations)
        for x, energy in distinct_orientations(oriented.search, up, judge.top_k)
    ] or [found]
    faces = prepared.output.faces
    given = prepared.output.vertices
    verdict = judge_by_slicer([(given, faces)] + [(o.apply(given), faces) for o in choices], judge.slice_fn, judge.turns, judge.finalists, "orientation", "the shape as given")
    plain = lambda v: float(v) if math.isfinite(v) else None  # noqa: E731
    judged = tuple(
        {"orientation": "as given" if i == 0 else f"found {i}", "angles": (np.zeros_like(found.angles) if i == 0 else o.angles).tolist(),
         "energy": found.energy_before if i == 0 else o.energy_after, "slicer_support_mm": plain(verdict.mean(i)),
         "slicer_turns_mm": [plain(v) for v in verdict.supports[i]], "turns_deg": list(verdict.turns_deg)}
        for i, o in enumerate([None] + choices)
    )
    if verdict.chosen is None:
        return dataclasses.replace(oriented, judged=judged)
    best = verdict.chosen
    given_mm = verdict.mean(0)
    if best == 0:
        from .joint import identity_of

        identity = identity_of(found)
        notice = f"orientation judged by the slicer: {verdict.note}; the shape is kept as given ({given_mm:.0f} mm of support filament over {len(verdict.turns_deg)} turns)"
        kept = Prepared(prepared.name, prepared.rig, prepared.output, oriented.prepared.notices + (notice,))
        return Oriented(kept, identity, oriented.search, oriented.seconds, judged)
    chosen = choices[best - 1]
    if best == 1 and np.array_equal(chosen.rotation, found.rotation):
        return dataclasses.replace(oriented, judged=judged)
    notice = (
        f"orientation judged by the slicer: found {best} of {len(choices)} needs the least support "
        f"({verdict.mean(best):.0f} mm of filament over {len(verdict.turns_deg)} turns; as given {given_mm:.0f} mm, "
        f"noise allowance {verdict.allowances[best]:.0f} mm)"
    )
    turned = Prepared(
        prepared.name, rotate_rig(prepared.rig, chosen),
        OutputSurface(chosen.apply(given), faces, prepared.output.weights), oriented.prepared.notices + (notice,),
    )
    return Oriented(turned, chosen, oriented.search, oriented.seconds, judged)


#: In orient_deform the orientation search may spend at most this share of shared limits
#: (its own size, 561 evaluations in 3D, whenever the budget allows), so a small budget
#: still leaves the deformation most of it.
SEARCH_SHARE = 0.5


def _search_limits(termination: Termination, mode: Mode = Mode.orient) -> Termination | None:
    """The orientation search's share of shared limits: the evaluations and seconds
    (None, the search's own bound, when neither is set); in orient_deform at most
    :data:`SEARCH_SHARE` of them."""
    if termination.max_evaluations is None and termination.max_seconds is None:
        return None
    share = SEARCH_SHARE if mode.deforms else 1.0
    evaluations = termination.max_evaluations
    if evaluations is not None:
        evaluations = max(int(share * evaluations), 1)
    seconds = None if termination.max_seconds is None else share * termination.max_seconds
    return Termination(max_evaluations=evaluations, max_seconds=seconds)


def _after_orientation(termination: Termination, oriented: Oriented) -> Termination:
    """The deformation's share of shared limits once the orientation search has spent its part."""
    used = oriented.evaluations
    changes: dict[str, Any] = {}
    if termination.max_evaluations is not None:
        left = termination.max_evaluations - used
        if left < 1:
            raise ConfigError(
                f"budget = {termination.max_evaluations} is spent by the orientation search alone ({used} evaluations)",
                f"raise the budget above {used}, or only orient (mode=orient)",
            )
        changes["max_evaluations"] = left
    if termination.max_seconds is not None:
        # A search that used up the time leaves the deformation one iteration.
        changes["max_seconds"] = max(termination.max_seconds - oriented.search.seconds, 1e-9)
    return dataclasses.replace(termination, **changes)


def _orientation_only(problem: Problem, oriented: Oriented) -> OptimizeResult:
    """The result of mode=orient: the turned shape itself, x = 0 on the turned rig."""
    x = np.zeros(problem.num_parameters)
    total, terms = problem.evaluate_terms(x[None])
    return OptimizeResult(
        x=x, fun=float(total[0]), terms={k: float(v[0]) for k, v in terms.items()},
        nfev=oriented.evaluations, nit=0, seconds=oriented.seconds, status=Status.CONVERGED,
        message="orientation only: the best rigid rotation, no deformation", success=True,
    )
