"""When a run stops (:class:`Termination`) and why it stopped (:class:`Status`)."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from supportless.framework.errors import ConfigError

from .options import check_positive_int

__all__ = ["Status", "Termination", "DEFAULT_TERMINATION", "StallTracker"]


class Status(enum.StrEnum):
    """Why a run stopped. Compares equal to its string value (``status == "target"``)."""

    MAX_EVALUATIONS = "max_evaluations"
    MAX_ITERATIONS = "max_iterations"
    MAX_SECONDS = "max_seconds"
    STALLED = "stalled"
    TARGET = "target"
    CONVERGED = "converged"
    CALLBACK = "callback"
    INTERRUPTED = "interrupted"
    ERROR = "error"

    @property
    def success(self) -> bool:
        """False only when the run was cut short by Ctrl-C or an exception."""
        return self not in (Status.INTERRUPTED, Status.ERROR)


@dataclass(frozen=True)
class Termination:
    """When to stop; every criterion that is set applies (the first one met stops the run).

    Parameters
    ----------
    max_evaluations : int, optional
        Objective evaluations (rows of X), the budget unit of every optimizer. The
        last batch is truncated so that the budget is met exactly.
    max_iterations : int, optional
        Iterations (PSO: swarm updates; nlopt: evaluations, as nlopt has no other unit).
    max_seconds : float, optional
        Wall-clock time, checked after every iteration.
    stall_iterations : int, optional
        Stop when the best value has not decreased by more than ``stall_tolerance``
        (absolute) below its value at the last such improvement for this many iterations.
    stall_tolerance : float
        See ``stall_iterations``; 0 means any decrease counts as an improvement.
    target : float, optional
        Stop as soon as the best value is <= target.
    """

    max_evaluations: int | None = None
    max_iterations: int | None = None
    max_seconds: float | None = None
    stall_iterations: int | None = None
    stall_tolerance: float = 0.0
    target: float | None = None

    def __post_init__(self) -> None:
        for name in ("max_evaluations", "max_iterations", "stall_iterations"):
            value = getattr(self, name)
            check_positive_int(name, value)
            if value is not None:
                # numpy integers are accepted; Python ints keep counters and JSON plain.
                object.__setattr__(self, name, int(value))
        if self.max_seconds is not None and not (isinstance(self.max_seconds, (int, float)) and self.max_seconds > 0):
            raise ConfigError(f"max_seconds must be a positive number, got {self.max_seconds!r}", "set max_seconds > 0")
        if not (isinstance(self.stall_tolerance, (int, float)) and self.stall_tolerance >= 0):
            raise ConfigError(
                f"stall_tolerance must be a number >= 0, got {self.stall_tolerance!r}", "set stall_tolerance >= 0"
            )
        if self.target is not None and not isinstance(self.target, (int, float)):
            raise ConfigError(f"target must be a number, got {self.target!r}", "set target to a float or leave it unset")

    def require_bound(self) -> None:
        """Raise ConfigError unless the run is sure to end (evaluations, iterations or seconds)."""
        if self.max_evaluations is None and self.max_iterations is None and self.max_seconds is None:
            raise ConfigError(
                "termination sets no bound on the run",
                "set max_evaluations, max_iterations or max_seconds (stall and target alone may never trigger)",
            )

    def progress(self, nfev: int, nit: int, seconds: float = 0.0) -> float:
        """Fraction of the run done, in [0, 1]: the largest of the fractions of each bound.

        Evaluations and iterations are used when set, so that a schedule driven by
        this fraction is reproducible; seconds only when neither is set.
        """
        fractions = []
        if self.max_evaluations is not None:
            fractions.append(nfev / self.max_evaluations)
        if self.max_iterations is not None:
            fractions.append(nit / self.max_iterations)
        if not fractions and self.max_seconds is not None:
            fractions.append(seconds / self.max_seconds)
        return min(1.0, max(fractions, default=0.0))


DEFAULT_TERMINATION = Termination(max_evaluations=24_000)
"""The budget when none is given: the original paper's 200 particles x 120 iterations."""


@dataclass
class StallTracker:
    """Best value at the last improvement and the iteration it happened (picklable)."""

    reference: float = math.inf
    iteration: int = 0

    def update(self, best: float, iteration: int, tolerance: float) -> None:
        if best < self.reference - tolerance or (self.reference == math.inf and best < math.inf):
            self.reference = best
            self.iteration = iteration
