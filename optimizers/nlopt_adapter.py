"""nlopt baselines behind the common interface (registered as ``"nlopt"``).

nlopt calls a function of one point; the adapter feeds that point through the
batched objective as a (1, k) batch, so the shared :class:`~optimizers.run.Run`
counts it, keeps the best point and values of the terms, runs callbacks and
checks termination. nlopt has no iterations of its own that all algorithms
share, so one iteration here is one evaluation.

Things nlopt's Python interface leaves to the caller, handled here:

* ``x`` passed to the objective is nlopt's buffer: it is copied (and clipped into
  the box, since not every algorithm stays exactly inside);
* the returned value must be a Python float;
* an exception inside the objective is caught, nlopt is stopped with
  ``force_stop`` and the exception is handed to the driver, which keeps the
  best point seen; a roundoff-limited stop also keeps it (nlopt's own
  ``optimize`` return value is not used at all);
* ``nlopt.srand(seed)`` seeds the stochastic algorithms (nlopt's generator is
  global to the process);
* ``set_maxeval`` is given exactly the evaluations the budget has left, and the
  counting wrapper refuses to evaluate past it.

Constraints (the distortion limits, ``c(x) <= 0``), per algorithm (``ALGORITHMS[..].constraints``):

* ``native``: LN_COBYLA and GN_ISRES take them as nlopt inequality constraints;
* ``auglag``: LN_BOBYQA, LN_NELDERMEAD and LN_SBPLX run inside nlopt's augmented
  Lagrangian (AUGLAG) as its local optimizer;
* ``penalty``: GN_DIRECT_L, GN_CRS2_LM and the MLSL variants have no constraint
  support in nlopt; they minimise the driver's penalised value
  (:mod:`.constraints`).

nlopt asks for the objective and the constraints in two calls at one point;
both come from one evaluation of the batch (the constraints of the last point
are kept), so the budget counts points, not calls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import nlopt
import numpy as np

from supportless.framework.errors import ConfigError
from supportless.framework.registry import OPTIMIZERS

from .optimizer import Optimizer
from .options import build_options
from .run import Run, StopRun
from .termination import Status

__all__ = ["NloptOptimizer", "NloptOptions", "ALGORITHMS", "NloptAlgorithm"]


class NloptAlgorithm(NamedTuple):
    code: int
    is_global: bool
    needs_local: bool
    uses_population: bool
    deterministic: bool
    summary: str
    constraints: str = "penalty"  # "native", "auglag" or "penalty" (module docstring)


ALGORITHMS: dict[str, NloptAlgorithm] = {
    "LN_BOBYQA": NloptAlgorithm(nlopt.LN_BOBYQA, False, False, False, True, "quadratic trust-region model (Powell)", "auglag"),
    "LN_COBYLA": NloptAlgorithm(nlopt.LN_COBYLA, False, False, False, True, "linear trust-region model (Powell)", "native"),
    "LN_NELDERMEAD": NloptAlgorithm(nlopt.LN_NELDERMEAD, False, False, False, True, "Nelder-Mead simplex", "auglag"),
    "LN_SBPLX": NloptAlgorithm(nlopt.LN_SBPLX, False, False, False, True, "Nelder-Mead on subspaces (Subplex)", "auglag"),
    "GN_DIRECT_L": NloptAlgorithm(nlopt.GN_DIRECT_L, True, False, False, True, "locally biased DIRECT"),
    "GN_CRS2_LM": NloptAlgorithm(nlopt.GN_CRS2_LM, True, False, True, False, "controlled random search, local mutation"),
    "GN_ISRES": NloptAlgorithm(nlopt.GN_ISRES, True, False, True, False, "improved stochastic ranking evolution strategy", "native"),
    # The Sobol sequence of the LDS variant does not depend on nlopt.srand (checked in the tests).
    "G_MLSL_LDS": NloptAlgorithm(nlopt.G_MLSL_LDS, True, True, False, True, "multi-level single linkage, low-discrepancy starts"),
    "G_MLSL": NloptAlgorithm(nlopt.G_MLSL, True, True, False, False, "multi-level single linkage, random starts"),
}
LOCAL_ALGORITHMS = tuple(name for name, a in ALGORITHMS.items() if not a.is_global)


@dataclass(frozen=True)
class NloptOptions:
    """Options of :class:`NloptOptimizer` (see its docstring)."""

    algorithm: str = "LN_BOBYQA"
    population: int | None = None
    initial_step: float | None = None
    xtol_rel: float = 0.0
    ftol_rel: float = 0.0
    local_algorithm: str = "LN_BOBYQA"
    local_xtol_rel: float = 1e-6
    local_ftol_rel: float = 1e-9

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            valid = ", ".join(ALGORITHMS)
            raise ConfigError(f"unknown nlopt algorithm {self.algorithm!r}; valid values: {valid}", f"set algorithm to one of {valid}")
        if self.local_algorithm not in LOCAL_ALGORITHMS:
            valid = ", ".join(LOCAL_ALGORITHMS)
            raise ConfigError(
                f"invalid local_algorithm {self.local_algorithm!r}; valid values: {valid}",
                f"set local_algorithm to one of {valid}",
            )
        if self.population is not None and (
            isinstance(self.population, bool) or not isinstance(self.population, int) or self.population < 1
        ):
            raise ConfigError(f"population must be a positive integer or null, got {self.population!r}", "set population >= 1")
        if self.initial_step is not None and not (
            isinstance(self.initial_step, (int, float)) and 0 < self.initial_step <= 1
        ):
            raise ConfigError(
                f"initial_step must be a fraction of the range in (0, 1] or null, got {self.initial_step!r}",
                "set initial_step to e.g. 0.1, or null for nlopt's default",
            )
        for name in ("xtol_rel", "ftol_rel", "local_xtol_rel", "local_ftol_rel"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not value >= 0:
                raise ConfigError(f"{name} must be a number >= 0, got {value!r}", f"set {name} >= 0 (0 disables it)")


class _ForcedStop(Exception):
    """Carries what stopped nlopt from inside the objective out of ``optimize``."""


@OPTIMIZERS.register("nlopt", batched=False, supports_resume=False)
class NloptOptimizer(Optimizer):
    """A derivative-free nlopt algorithm chosen by name (registered as ``"nlopt"``).

    All options are keyword-only.

    Parameters
    ----------
    algorithm : str
        One of LN_BOBYQA (default), LN_COBYLA, LN_NELDERMEAD, LN_SBPLX (local,
        started at the rest pose x = 0 clipped into the box), GN_DIRECT_L,
        GN_CRS2_LM, GN_ISRES, G_MLSL_LDS, G_MLSL (global).
    population : int, optional
        Population of GN_CRS2_LM / GN_ISRES and points per MLSL round (nlopt's
        default when None).
    initial_step : float, optional
        Initial step of local methods as a fraction of each coordinate's range
        (nlopt's heuristic when None).
    xtol_rel, ftol_rel : float
        nlopt's relative tolerances on x and f (0: off; the budget ends the run).
    local_algorithm : str
        Local optimizer inside MLSL (a local name above).
    local_xtol_rel, local_ftol_rel : float
        Tolerances that end each MLSL local search.
    """

    registry_name = "nlopt"
    batched = False
    supports_resume = False

    def __init__(self, **options: Any):
        self.options: NloptOptions = build_options(NloptOptions, self.registry_name, options)
        spec = ALGORITHMS[self.options.algorithm]
        # Per-instance capabilities: they depend on the algorithm chosen.
        self.is_global = spec.is_global
        self.deterministic = spec.deterministic
        self.handles_constraints = spec.constraints != "penalty"

    def _build(self, run: Run, constrained: bool) -> "nlopt.opt":
        o = self.options
        spec = ALGORITHMS[o.algorithm]
        bounds = run.bounds
        if constrained and spec.constraints == "auglag":
            # The local method minimises each augmented Lagrangian subproblem.
            opt = nlopt.opt(nlopt.AUGLAG, bounds.dim)
            inner = nlopt.opt(spec.code, bounds.dim)
            inner.set_xtol_rel(o.local_xtol_rel)
            inner.set_ftol_rel(o.local_ftol_rel)
            if o.initial_step is not None:
                inner.set_initial_step(np.where(bounds.width > 0, o.initial_step * bounds.width, 1.0).tolist())
            opt.set_local_optimizer(inner)
        else:
            opt = nlopt.opt(spec.code, bounds.dim)
        opt.set_lower_bounds(bounds.lower.tolist())
        opt.set_upper_bounds(bounds.upper.tolist())
        remaining = run.counter.remaining
        if remaining is not None:
            opt.set_maxeval(int(remaining))
        if o.xtol_rel:
            opt.set_xtol_rel(o.xtol_rel)
        if o.ftol_rel:
            opt.set_ftol_rel(o.ftol_rel)
        if o.population is not None and (spec.uses_population or spec.needs_local):
            opt.set_population(o.population)
        if o.initial_step is not None:
            # nlopt rejects a zero step, which a fixed parameter (lower == upper) would get.
            opt.set_initial_step(np.where(bounds.width > 0, o.initial_step * bounds.width, 1.0).tolist())
        if spec.needs_local:
            local = nlopt.opt(ALGORITHMS[o.local_algorithm].code, bounds.dim)
            local.set_xtol_rel(o.local_xtol_rel)
            local.set_ftol_rel(o.local_ftol_rel)
            opt.set_local_optimizer(local)
        return opt

    def _search(self, run: Run, state: Any) -> tuple[Status, str]:
        # nlopt's generator is process-global: seed it right before the run.
        nlopt.srand(run.seed % 2**32)
        constrained = run.counter.constrained and self.handles_constraints
        opt = self._build(run, constrained)
        bounds = run.bounds
        lower, upper = bounds.lower, bounds.upper
        stopped: list[BaseException] = []
        # The last point evaluated, its value and its constraints: nlopt asks for
        # the constraints of a point in a call of their own.
        last: dict[str, Any] = {"x": None}

        def evaluate(x: np.ndarray) -> float:
            point = np.array(x, dtype=np.float64)
            if not np.isfinite(point).all():
                # COBYLA proposes NaN points once its steps underflow (seen
                # with nlopt 2.11 on a sphere): it has converged, and the
                # objective must never see such a point.
                raise StopRun(Status.CONVERGED, "nlopt proposed a non-finite point: converged to roundoff")
            point = np.clip(point, lower, upper)
            if last["x"] is not None and np.array_equal(point, last["x"]):
                return last["value"]
            value = float(run.evaluate(point[None, :])[0])
            last.update(x=point, value=value, c=None if run.counter.last_constraints is None else run.counter.last_constraints[0].copy())
            run.end_iteration(None, value)
            return value

        def objective(x: np.ndarray, grad: np.ndarray) -> float:
            if stopped:  # some algorithms evaluate once more after force_stop
                return math.inf
            try:
                return evaluate(x)
            except BaseException as exc:  # also KeyboardInterrupt: handed to the driver below
                stopped.append(exc)
                opt.force_stop()
                return math.inf

        def constraints(result: np.ndarray, x: np.ndarray, grad: np.ndarray) -> None:
            if stopped:
                result[:] = math.inf
                return
            try:
                evaluate(x)
                c = last["c"]
                result[:] = np.where(np.isnan(c), math.inf, c)
            except BaseException as exc:
                stopped.append(exc)
                opt.force_stop()
                result[:] = math.inf

        opt.set_min_objective(objective)
        x0 = bounds.rest_point()
        if constrained:
            # The number of constraints comes from one evaluation of the start point.
            try:
                evaluate(x0)
            except StopRun as stop:
                return stop.status, stop.message
            q = 0 if last["c"] is None else len(last["c"])
            if q:
                opt.add_inequality_mconstraint(constraints, [0.0] * q)
        try:
            opt.optimize(x0.tolist())
        except nlopt.RoundoffLimited:
            if not stopped:
                return Status.CONVERGED, "nlopt stopped: roundoff limited progress (the best point is kept)"
        except nlopt.ForcedStop:
            pass
        except Exception:
            # nlopt re-raises the objective's exception itself in some versions;
            # the one recorded in ``stopped`` is the original.
            if not stopped:
                raise
        if stopped:
            raise stopped[0]
        code = opt.last_optimize_result()
        if code == nlopt.MAXEVAL_REACHED:
            return Status.MAX_EVALUATIONS, f"used the budget of {run.termination.max_evaluations} evaluations"
        return Status.CONVERGED, f"nlopt stopped with code {code} ({_RESULT_NAMES.get(code, 'unknown')})"


_RESULT_NAMES = {
    nlopt.SUCCESS: "success",
    nlopt.STOPVAL_REACHED: "stopval reached",
    nlopt.FTOL_REACHED: "ftol reached",
    nlopt.XTOL_REACHED: "xtol reached",
    nlopt.MAXEVAL_REACHED: "maxeval reached",
    nlopt.MAXTIME_REACHED: "maxtime reached",
}
