"""The fidelity benchmark's shapes: the rest pose, random poses and optimizer points, each within the limits.

A proxy is judged on the shapes it must rank. Three kinds per mesh, every one
kept within the default distortion limits (:class:`framework.problems.limits.Limits`):

``rest``
    x = 0, within every limit by construction.
``random-m<M>``
    a fraction M of the way from the rest point to a uniform point of the box
    bounds, then stepped back towards the rest (``t x``, the largest t found
    by bisection) until it keeps every limit.
``pso-default``, ``pso-support``
    the optimum and the distinct feasible points of the archive
    (:mod:`optimizers.archive`, the candidates the final judge chooses among)
    of short PSO runs with the default energy and with the ``support`` preset
    (arap 4, support 1, intersection 10): the shapes an optimizer proposes,
    where a proxy's blind spots show.

"Within the limits" is checked twice, as the app does: on the proxy (the
problem's constraint values, what the optimizer sees, all <= 0) and on the
written full-resolution result (:func:`framework.problems.limits.measure_result`, what
the final judge steps back to). A point breaking either is stepped back.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Fractions of the way from the rest point to a uniform point of the box.
MAGNITUDES = (0.25, 0.5, 1.0)
#: The energy presets the optimizer runs with (experiments/conf/energy/*.yaml).
ENERGIES = ("default", "support")
SOURCES = ("rest",) + tuple(f"random-m{m:g}" for m in MAGNITUDES) + tuple(f"pso-{e}" for e in ENERGIES)


@dataclass
class Shape:
    """One shape of the set.

    label : unique within the mesh; source : one of :data:`SOURCES`;
    x : the point (within the limits); t : the step-back's scale of the point
    as drawn or found (1: kept as it was); limits : raw limits measured on the written result
    """

    label: str
    source: str
    x: np.ndarray
    t: float = 1.0
    limits: dict[str, float] = field(default_factory=dict)


def energy_terms(name: str):
    """The TermSpecs of an energy preset: ``default`` (framework.problems.pipeline.DEFAULT_TERMS)
    or ``support`` (experiments/conf/energy/support.yaml: arap 4, support 1, intersection 10)."""
    from supportless.framework.problems.pipeline import DEFAULT_TERMS, TermSpec

    if name == "default":
        return DEFAULT_TERMS
    if name == "support":
        arap = next(t for t in DEFAULT_TERMS if t.name == "arap")
        intersection = next(t for t in DEFAULT_TERMS if t.name == "intersection")
        return (arap, TermSpec("support", 1.0), intersection)
    raise ValueError(f"unknown energy preset {name!r}: use one of {', '.join(ENERGIES)}")


def proxy_feasible(problem, X: np.ndarray) -> np.ndarray:
    """(P,) whether each row keeps every limit on the proxy (all constraint values <= 0)."""
    values = problem.violations(np.atleast_2d(X))
    return np.all(values <= 0.0, axis=1) if values.shape[1] else np.ones(len(values), bool)


def written_within(problem, x: np.ndarray) -> tuple[bool, dict[str, float]]:
    """Whether the written full-resolution result at x keeps every limit, and the measured values."""
    from supportless.framework.problems.limits import measure_result, within

    measured = measure_result(problem, np.asarray(x, float))
    return within(problem.limits, measured), measured


def step_into_limits(problem, X: np.ndarray, *, iterations: int = 14) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """Each row scaled towards the rest pose until it keeps every limit, proxy and written.

    The proxy's bisection runs batched over the rows; a row whose written result
    then breaks a limit is bisected again on both checks. ``t`` is the largest
    scale found that was measured within (the rest, t = 0, keeps every limit).

    Returns
    -------
    X' (P, k), t (P,), and the limits measured on each written result
    """
    X = np.atleast_2d(np.asarray(X, float))
    t = np.ones(len(X))
    inside = proxy_feasible(problem, X)
    rows = np.flatnonzero(~inside)
    if rows.size:
        low, high = np.zeros(rows.size), np.ones(rows.size)
        for _ in range(iterations):
            mid = 0.5 * (low + high)
            ok = proxy_feasible(problem, mid[:, None] * X[rows])
            low = np.where(ok, mid, low)
            high = np.where(ok, high, mid)
        t[rows] = low
    measured = []
    for i in range(len(X)):
        ok, values = written_within(problem, t[i] * X[i])
        if not ok:
            low, high = 0.0, t[i]
            _, values = written_within(problem, 0.0 * X[i])
            for _ in range(iterations):
                mid = 0.5 * (low + high)
                ok, trial = written_within(problem, mid * X[i])
                if ok and proxy_feasible(problem, mid * X[i])[0]:
                    low, values = mid, trial
                else:
                    high = mid
            t[i] = low
        measured.append(values)
    return t[:, None] * X, t, measured


def random_shapes(problem, per_magnitude: int, seed: int) -> list[Shape]:
    """The rest and ``per_magnitude`` random poses at each of :data:`MAGNITUDES`, within the limits."""
    rng = np.random.default_rng(seed)
    rest = problem.rest_point()
    drawn, labels, sources = [rest], ["rest"], ["rest"]
    for magnitude in MAGNITUDES:
        for i in range(per_magnitude):
            target = problem.lower + rng.random(rest.size) * (problem.upper - problem.lower)
            drawn.append(rest + magnitude * (target - rest))
            sources.append(f"random-m{magnitude:g}")
            labels.append(f"{sources[-1]}#{i}")
    X, t, measured = step_into_limits(problem, np.array(drawn))
    return [Shape(label, source, x, float(s), m) for label, source, x, s, m in zip(labels, sources, X, t, measured)]


def optimizer_shapes(
    prepared, printer, energy: str, *, seeds, evaluations: int, swarm_size: int = 30, archive: int = 16,
    candidates: int | None = None, log=print,
) -> list[Shape]:
    """The optimum and the archive's distinct feasible points of PSO runs with an energy preset
    (the first ``candidates`` of them by objective, None: all), each stepped into the limits
    on the written result (as the final judge does)."""
    from supportless.experiments.select import candidate_points
    from supportless.framework.problems.limits import Limits
    from supportless.framework.problems.pipeline import build_problem
    from supportless.framework.registry import OPTIMIZERS
    from supportless.optimizers import Archive, Termination

    problem = build_problem(prepared, printer=printer, terms=energy_terms(energy), limits=Limits())
    shapes: list[Shape] = []
    for seed in seeds:
        optimizer = OPTIMIZERS.create("pso", swarm_size=swarm_size)
        result = optimizer.minimize(
            problem, problem.lower, problem.upper, termination=Termination(max_evaluations=evaluations), seed=seed,
            archive=Archive(problem.lower, problem.upper, size=archive),
        )
        found = candidate_points(result, problem)[:candidates]
        X, t, measured = step_into_limits(problem, np.array([c.x for c in found]))
        log(f"    pso-{energy} seed {seed}: {result.nfev} evaluations, {len(found)} candidates, "
            f"{int((t < 1).sum())} stepped back, {result.seconds:.0f} s")
        for c, x, s, m in zip(found, X, t, measured):
            shapes.append(Shape(f"pso-{energy}-s{seed}-{c.source.replace(' ', '')}", f"pso-{energy}", x, float(s), m))
    return shapes


def distinct(shapes: list[Shape]) -> list[Shape]:
    """The shapes with the same point as an earlier one left out (two runs can find one point,
    and stepping back can map two points to the rest)."""
    kept: list[Shape] = []
    for shape in shapes:
        if not any(np.array_equal(shape.x, k.x) for k in kept):
            kept.append(shape)
    return kept
