"""What a run reports: the final :class:`OptimizeResult` and the per-iteration :class:`IterationInfo`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .termination import Status

if TYPE_CHECKING:
    from .checkpoint import Checkpoint

__all__ = ["OptimizeResult", "IterationInfo", "json_float"]


@dataclass
class OptimizeResult:
    """The outcome of a run (SciPy-like).

    Attributes
    ----------
    x : (k,) numpy array
        Best point evaluated (the rest point when nothing was evaluated).
    fun : float
        Objective at ``x`` (+inf when nothing was evaluated).
    terms : dict of str to float
        Each energy term at ``x`` when the objective has ``evaluate_terms``, else empty.
    nfev, nit : int
        Objective evaluations (rows) and iterations.
    seconds : float
        Wall-clock time of the run (including earlier runs it resumed).
    status : Status
        Why it stopped; ``message`` says it in words.
    success : bool
        False when interrupted or failed; ``x`` is still the best point seen.
    optimizer : str
        Registry name and options, for the record.
    seed : int
        The seed used (also when ``seed=None`` was given): pass it again to repeat the run.
    state : object or None
        The optimizer's own state at the end (PSO: the swarm), None for nlopt.
    checkpoint : Checkpoint or None
        A resumable snapshot at the last completed iteration (optimizers with
        ``supports_resume``); save it with :func:`save_checkpoint`.
    exception : BaseException or None
        What the objective raised when ``status == "error"``.
    violation : float
        Total constraint violation at ``x`` (0: feasible, and always 0 for an
        objective without constraints).
    archive : Archive or None
        The best distinct feasible points, when one was asked for (:mod:`.archive`).
    """

    x: np.ndarray
    fun: float
    terms: dict[str, float]
    nfev: int
    nit: int
    seconds: float
    status: Status
    message: str
    success: bool
    optimizer: str = ""
    seed: int | None = None
    state: Any = field(default=None, repr=False)
    checkpoint: "Checkpoint | None" = field(default=None, repr=False)
    best_violation: float = 0.0
    exception: BaseException | None = field(default=None, repr=False)
    violation: float = 0.0
    archive: Any = field(default=None, repr=False)

    @property
    def feasible(self) -> bool:
        return self.violation == 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (non-finite floats become None, as JSON has no infinity)."""
        return {
            "x": [float(v) for v in np.asarray(self.x, dtype=float)],
            "fun": json_float(self.fun),
            "terms": {name: json_float(v) for name, v in self.terms.items()},
            "nfev": int(self.nfev),
            "nit": int(self.nit),
            "seconds": float(self.seconds),
            "status": str(self.status),
            "message": self.message,
            "success": bool(self.success),
            "optimizer": self.optimizer,
            "seed": self.seed,
            "violation": json_float(self.violation),
        }


def json_float(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


@dataclass(frozen=True)
class IterationInfo:
    """What a callback receives after every iteration (the intermediate result).

    Attributes
    ----------
    iteration : int
        Iterations completed (1 after the first).
    nfev : int
        Evaluations so far.
    best : float
        Best value so far; ``best_x`` (k,) read-only array and ``best_terms`` at it,
        ``best_violation`` its total constraint violation (0: feasible).
    mean : float
        Mean of the finite values evaluated in this iteration (+inf if none).
    seconds : float
        Time since the start of the run.
    state : object or None
        The optimizer's state after this iteration (PSO: the swarm).
    checkpoint : Checkpoint or None
        A resumable snapshot of the run at this iteration (when supported).
    """

    iteration: int
    nfev: int
    best: float
    mean: float
    best_terms: dict[str, float]
    seconds: float
    best_x: np.ndarray = field(repr=False)
    state: Any = field(default=None, repr=False)
    checkpoint: "Checkpoint | None" = field(default=None, repr=False)
    best_violation: float = 0.0
