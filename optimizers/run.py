"""One run's machinery shared by every optimizer: counted evaluations, termination, callbacks, clock, snapshots.

Optimizers call :meth:`Run.evaluate` for a batch and :meth:`Run.end_iteration`
after each iteration; the latter raises :class:`StopRun` when the run must end.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from typing import TYPE_CHECKING, Any, Callable, Iterable, Protocol

import numpy as np

from .bounds import Bounds
from .checkpoint import Checkpoint
from .constraints import penalised
from .objective import CountingObjective
from .result import IterationInfo, OptimizeResult
from .termination import StallTracker, Status, Termination

if TYPE_CHECKING:
    from .archive import Archive


class RunOwner(Protocol):
    """What a :class:`Run` reads of the optimizer that runs it (an
    :class:`~.optimizer.Optimizer`; named here by what is used, so that this
    module does not import the one that imports it)."""

    registry_name: str
    handles_constraints: bool
    supports_resume: bool

    def options_dict(self) -> dict[str, Any]: ...

    def describe(self) -> str: ...

__all__ = ["Run", "StopRun"]


class StopRun(Exception):
    """Raised by :meth:`Run.end_iteration` to end the search with ``status``."""

    def __init__(self, status: Status, message: str):
        super().__init__(message)
        self.status = status
        self.message = message


class Run:
    """One run's shared machinery: counted objective, termination, callbacks, clock.

    Optimizers call :meth:`evaluate` for a batch and :meth:`end_iteration` after
    each iteration; the latter raises :class:`StopRun` when the run must end.
    """

    def __init__(
        self,
        optimizer: RunOwner,
        objective: Callable[[np.ndarray], np.ndarray],
        bounds: Bounds,
        termination: Termination,
        callbacks: Iterable[Callable[[IterationInfo], Any]],
        seed: int,
        resume: Checkpoint | None = None,
        archive: "Archive | None" = None,
    ):
        self.optimizer = optimizer
        self.bounds = bounds
        self.termination = termination
        self.callbacks = tuple(callbacks)
        self.seed = seed
        if resume is not None and archive is not None and resume.archive is not None:
            archive = copy.deepcopy(resume.archive)  # the candidates kept before the interruption
        self.counter = CountingObjective(objective, bounds.dim, termination.max_evaluations, archive=archive)
        self.nit = 0
        self.stall = StallTracker()
        self.state: Any = None
        self._seconds_before = 0.0
        if resume is not None:
            self.counter.nfev = resume.nfev
            self.counter.best_x = resume.best_x
            self.counter.best_fun = resume.best_fun
            self.counter.best_terms = dict(resume.best_terms)
            self.counter.best_violation = resume.best_violation
            self.nit = resume.nit
            self.stall = dataclasses.replace(resume.stall)
            self.state = resume.state
            self._seconds_before = resume.seconds
        self._boundary = self._boundary_fields(self.nit, dataclasses.replace(self.stall), self.state)
        self._start = time.perf_counter()

    # -- used by optimizers

    def evaluate(self, X: np.ndarray) -> np.ndarray:
        """(P, k) -> (r,) values of the first r <= P rows (the budget may truncate).

        For an optimizer that does not handle constraints (``handles_constraints``
        False) the values of a constrained objective are penalised
        (:func:`.constraints.penalised`); the best point is kept by the
        feasibility rules either way.
        """
        values, violations = self.counter.evaluate(X)
        if self.counter.constrained and not self.optimizer.handles_constraints:
            return penalised(values, violations)
        return values

    def evaluate_with_violations(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P, k) -> (values (r,), total violations (r,)) for optimizers that rank by feasibility."""
        return self.counter.evaluate(X)

    def seconds(self) -> float:
        return self._seconds_before + (time.perf_counter() - self._start)

    def progress(self, iterations: int | None = None) -> float:
        """Fraction of the budget used, in [0, 1] (see :meth:`Termination.progress`)."""
        nit = self.nit if iterations is None else iterations
        return self.termination.progress(self.counter.nfev, nit, self.seconds())

    def end_iteration(self, state: Any = None, mean: float = math.nan) -> None:
        """Record a completed iteration; run callbacks; raise StopRun when a criterion is met.

        Parameters
        ----------
        state : object, optional
            The optimizer's state after the iteration (kept for checkpoints).
        mean : float
            Mean objective value of this iteration's batch.
        """
        counter = self.counter
        termination = self.termination
        nit = self.nit + 1
        stall = dataclasses.replace(self.stall)
        stall.update(counter.best_fun, nit, termination.stall_tolerance)
        boundary = self._boundary_fields(nit, stall, state)
        # Published by plain attribute stores with no call in between, where CPython
        # never runs a signal handler: a Ctrl-C arriving anywhere in this method
        # leaves the previous iteration's boundary whole, never this state paired
        # with the last iteration's counters (a resume would then diverge).
        self._boundary = boundary
        self.nit, self.state, self.stall = nit, state, stall
        seconds = self.seconds()
        if self.callbacks:
            info = IterationInfo(
                iteration=self.nit,
                nfev=counter.nfev,
                best=counter.best_fun,
                mean=float(mean),
                best_terms=dict(counter.best_terms),
                best_violation=counter.best_violation,
                seconds=seconds,
                best_x=counter.best_x,
                state=state,
                checkpoint=self.checkpoint(),
            )
            for callback in self.callbacks:
                try:
                    stop = callback(info)
                except StopIteration:
                    stop = True
                if stop:
                    raise StopRun(Status.CALLBACK, f"stopped by callback {type(callback).__name__} at iteration {self.nit}")
        self.check_termination(seconds)

    def check_termination(self, seconds: float | None = None) -> None:
        """Raise StopRun when a criterion of the termination is met at the last completed iteration.

        Called after every iteration, and once before a resumed run's first
        iteration: a checkpoint of a run that had already met a criterion (the
        final one, or one taken when Ctrl-C interrupted a callback) then stops
        without evaluating anything, as the uninterrupted run did.
        """
        counter = self.counter
        termination = self.termination
        seconds = self.seconds() if seconds is None else seconds
        if termination.target is not None and counter.best_violation == 0 and counter.best_fun <= termination.target:
            raise StopRun(Status.TARGET, f"best value {counter.best_fun:.6g} reached the target {termination.target:.6g}")
        if termination.max_evaluations is not None and counter.nfev >= termination.max_evaluations:
            raise StopRun(Status.MAX_EVALUATIONS, f"used the budget of {termination.max_evaluations} evaluations")
        if termination.max_iterations is not None and self.nit >= termination.max_iterations:
            raise StopRun(Status.MAX_ITERATIONS, f"completed {termination.max_iterations} iterations")
        if termination.max_seconds is not None and seconds >= termination.max_seconds:
            raise StopRun(Status.MAX_SECONDS, f"ran for {seconds:.3g} s (limit {termination.max_seconds:g} s)")
        if termination.stall_iterations is not None and self.nit - self.stall.iteration >= termination.stall_iterations:
            raise StopRun(
                Status.STALLED,
                f"no improvement greater than {termination.stall_tolerance:g} in {termination.stall_iterations} iterations",
            )

    # -- snapshots and result

    def _boundary_fields(self, nit: int, stall: "StallTracker", state: Any) -> tuple:
        """What a checkpoint holds of an iteration boundary, with the counter's best so far."""
        c = self.counter
        archive = copy.deepcopy(c.archive) if c.archive is not None else None
        return (c.nfev, nit, c.best_x, c.best_fun, dict(c.best_terms), c.best_violation, stall, state, archive)

    def checkpoint(self) -> Checkpoint | None:
        """Snapshot at the last completed iteration, or None when the optimizer cannot resume."""
        nfev, nit, best_x, best_fun, best_terms, best_violation, stall, state, archive = self._boundary
        if not self.optimizer.supports_resume or state is None:
            return None
        return Checkpoint(
            optimizer=self.optimizer.registry_name,
            options=self.optimizer.options_dict(),
            lower=self.bounds.lower,
            upper=self.bounds.upper,
            seed=self.seed,
            state=state,
            nfev=nfev,
            nit=nit,
            seconds=self.seconds(),
            best_x=best_x,
            best_fun=best_fun,
            best_terms=best_terms,
            best_violation=best_violation,
            archive=archive,
            stall=stall,
            termination=self.termination,
        )

    def result(self, status: Status, message: str, exception: BaseException | None = None) -> OptimizeResult:
        counter = self.counter
        x = counter.best_x if counter.best_x is not None else self.bounds.rest_point()
        return OptimizeResult(
            x=np.array(x),
            fun=float(counter.best_fun),
            terms=dict(counter.best_terms),
            violation=float(counter.best_violation),
            archive=counter.archive,
            nfev=counter.nfev,
            nit=self.nit,
            seconds=self.seconds(),
            status=status,
            message=message,
            success=status.success,
            optimizer=self.optimizer.describe(),
            seed=self.seed,
            state=self.state,
            checkpoint=self.checkpoint(),
            exception=exception,
        )
