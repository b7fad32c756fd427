"""The optimizer interface shared by every method: bounds, budget, result, callbacks.

An optimizer minimises a *batched* objective ``f(X) -> F`` with ``X`` of shape
``(P, k)`` (P candidate parameter vectors) and ``F`` of shape ``(P,)`` over a box
``lower <= x <= upper``. When the objective also has a method
``evaluate_terms(X) -> (total (P,), {name: (P,)})`` it is used instead, so the
value of every energy term at the best point is known.

One driver, :meth:`Optimizer.minimize`, owns everything that is not the search
itself (SciPy's ``OptimizeResult``, pymoo's ``minimize``):

* :class:`CountingObjective` counts evaluations (rows), never evaluates more rows
  than the budget has left (it truncates the batch), keeps the best point, value
  and terms ever seen, checks the output shape and turns NaN into +inf;
* :class:`Termination` stops on evaluations, iterations, seconds, stall or a
  target, in any combination;
* callbacks run once per iteration with an :class:`IterationInfo` and may stop
  the run by returning True or raising StopIteration; :class:`HistoryWriter`
  writes JSON lines of scalars and :class:`CheckpointWriter` pickles a resumable
  :class:`Checkpoint` every few iterations;
* Ctrl-C (KeyboardInterrupt) and an exception in the objective return the best
  result found so far (status ``"interrupted"`` / ``"error"``) instead of losing it.

An optimizer only implements ``_search(run, state)``. Population methods derive
from :class:`AskTellOptimizer` and implement ``init_state`` / ``ask`` / ``tell``
on an explicit, picklable state; methods that own their loop (nlopt) call
``run.evaluate`` and ``run.end_iteration`` from inside it.
"""

from __future__ import annotations

import abc
import dataclasses
import enum
import json
import math
import os
import pickle
import secrets
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, ClassVar, Iterable, Protocol, runtime_checkable

import numpy as np

from supportless.framework.errors import ConfigError

__all__ = [
    "Bounds",
    "Termination",
    "DEFAULT_TERMINATION",
    "Status",
    "OptimizeResult",
    "IterationInfo",
    "Callback",
    "CountingObjective",
    "BudgetExhausted",
    "StopRun",
    "Run",
    "Checkpoint",
    "save_checkpoint",
    "load_checkpoint",
    "HistoryWriter",
    "CheckpointWriter",
    "Optimizer",
    "AskTellOptimizer",
    "minimize",
    "resume",
    "resolve_seed",
    "choose",
]


# --------------------------------------------------------------------------- options


def choose(enum_type: type[enum.Enum], value: Any, option: str) -> Any:
    """Convert a configured string to a member of ``enum_type``.

    Raises
    ------
    ConfigError
        One line naming the option and listing the valid values.
    """
    if isinstance(value, enum_type):
        return value
    try:
        return enum_type(value)
    except ValueError:
        valid = ", ".join(repr(member.value) for member in enum_type)
        raise ConfigError(f"invalid {option} {value!r}; valid values: {valid}", f"set {option} to one of {valid}") from None


def _check_positive_int(name: str, value: Any, allow_none: bool = True) -> None:
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"{name} must be a positive integer, got {value!r}", f"set {name} to an integer >= 1")


def resolve_seed(seed: int | np.random.Generator | None) -> int:
    """The integer seed of a run: ``seed`` itself, one drawn from a Generator, or fresh entropy.

    The returned integer is stored in the result so that any run, even one started
    with ``seed=None``, can be repeated exactly.
    """
    if seed is None:
        return secrets.randbits(63)
    if isinstance(seed, np.random.Generator):
        return int(seed.integers(0, 2**63))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**63:
        raise ConfigError(f"seed must be an integer in [0, 2**63), got {seed!r}", "set seed to a non-negative integer")
    return int(seed)


# --------------------------------------------------------------------------- bounds


@dataclass(frozen=True, eq=False)
class Bounds:
    """The search box ``lower <= x <= upper``.

    Attributes
    ----------
    lower, upper : (k,) float64 numpy arrays, finite, ``lower <= upper``
        (equal entries fix a parameter).
    """

    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def of(cls, lower: Any, upper: Any) -> "Bounds":
        """Validate and copy ``lower`` and ``upper`` (array-likes of length k)."""
        lo = np.array(lower, dtype=np.float64).reshape(-1) if np.ndim(lower) <= 1 else None
        hi = np.array(upper, dtype=np.float64).reshape(-1) if np.ndim(upper) <= 1 else None
        if lo is None or hi is None or lo.shape != hi.shape or lo.size == 0:
            raise ConfigError(
                f"bounds must be two 1-D arrays of equal length k >= 1, got shapes {np.shape(lower)} and {np.shape(upper)}",
                "pass lower and upper as arrays of length k (one entry per parameter)",
            )
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ConfigError("bounds must be finite", "give every parameter a finite lower and upper bound")
        if np.any(lo > hi):
            bad = int(np.argmax(lo > hi))
            raise ConfigError(
                f"lower bound {lo[bad]} exceeds upper bound {hi[bad]} for parameter {bad}",
                "swap or correct the bounds so that lower <= upper",
            )
        lo.flags.writeable = False
        hi.flags.writeable = False
        return cls(lo, hi)

    @property
    def dim(self) -> int:
        return int(self.lower.size)

    @property
    def width(self) -> np.ndarray:
        """(k,) ``upper - lower``."""
        return self.upper - self.lower

    def clip(self, X: np.ndarray) -> np.ndarray:
        """(..., k) -> (..., k): ``X`` projected into the box (a new array)."""
        return np.clip(X, self.lower, self.upper)

    def contains(self, X: np.ndarray) -> bool:
        """True when every row of ``X`` (..., k) lies in the box."""
        return bool(np.all(X >= self.lower) and np.all(X <= self.upper))

    def rest_point(self) -> np.ndarray:
        """(k,) the rest pose ``x = 0``, clipped into the box when 0 lies outside."""
        return np.clip(np.zeros(self.dim), self.lower, self.upper)

    def same_as(self, other: "Bounds") -> bool:
        return bool(np.array_equal(self.lower, other.lower) and np.array_equal(self.upper, other.upper))


# --------------------------------------------------------------------------- termination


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
            _check_positive_int(name, value)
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
class _StallTracker:
    """Best value at the last improvement and the iteration it happened (picklable)."""

    reference: float = math.inf
    iteration: int = 0

    def update(self, best: float, iteration: int, tolerance: float) -> None:
        if best < self.reference - tolerance or (self.reference == math.inf and best < math.inf):
            self.reference = best
            self.iteration = iteration


# --------------------------------------------------------------------------- results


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
    exception: BaseException | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (non-finite floats become None, as JSON has no infinity)."""
        return {
            "x": [float(v) for v in np.asarray(self.x, dtype=float)],
            "fun": _json_float(self.fun),
            "terms": {name: _json_float(v) for name, v in self.terms.items()},
            "nfev": int(self.nfev),
            "nit": int(self.nit),
            "seconds": float(self.seconds),
            "status": str(self.status),
            "message": self.message,
            "success": bool(self.success),
            "optimizer": self.optimizer,
            "seed": self.seed,
        }


def _json_float(value: float) -> float | None:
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
        Best value so far; ``best_x`` (k,) read-only array and ``best_terms`` at it.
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


@runtime_checkable
class Callback(Protocol):
    """Called once per iteration; return True (or raise StopIteration) to stop.

    A callback may also define ``close(result)``, called once when the run ends
    (also after Ctrl-C or an error), e.g. to close a file.
    """

    def __call__(self, info: IterationInfo) -> bool | None: ...


# --------------------------------------------------------------------------- objective wrapper


class BudgetExhausted(Exception):
    """Raised by :class:`CountingObjective` when asked to evaluate with no budget left."""


class StopRun(Exception):
    """Raised by :meth:`Run.end_iteration` to end the search with ``status``."""

    def __init__(self, status: Status, message: str):
        super().__init__(message)
        self.status = status
        self.message = message


class CountingObjective:
    """Wraps a batched objective: counts rows, enforces the budget, keeps the best.

    Parameters
    ----------
    objective : callable
        ``objective(X (r, k)) -> (r,)``; if it has ``evaluate_terms(X) -> (total
        (r,), {name: (r,)})``, that is called instead.
    dim : int
        k, the number of parameters.
    max_evaluations : int, optional
        Rows that may be evaluated in total; a batch is truncated to what remains.

    Attributes
    ----------
    nfev : int
        Rows evaluated (counted when the objective returns).
    best_x : (k,) numpy array or None
        Best row seen (a private copy), ``best_fun`` its value, ``best_terms`` its terms.
    """

    def __init__(self, objective: Callable[[np.ndarray], np.ndarray], dim: int, max_evaluations: int | None = None):
        if not callable(objective):
            raise ConfigError(f"objective {objective!r} is not callable", "pass a function f(X (P, k)) -> (P,)")
        self.objective = objective
        self._evaluate_terms = getattr(objective, "evaluate_terms", None)
        self.dim = int(dim)
        self.max_evaluations = max_evaluations
        self.nfev = 0
        self.best_x: np.ndarray | None = None
        self.best_fun = math.inf
        self.best_terms: dict[str, float] = {}

    @property
    def remaining(self) -> int | None:
        """Rows the budget still allows (None when unlimited)."""
        return None if self.max_evaluations is None else self.max_evaluations - self.nfev

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Evaluate the first ``r = min(P, remaining)`` rows of ``X``.

        Parameters
        ----------
        X : (P, k) array-like

        Returns
        -------
        (r,) float64 numpy array
            Values of the evaluated rows, NaN replaced by +inf.

        Raises
        ------
        BudgetExhausted
            When no evaluation remains.
        """
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.dim:
            raise ValueError(f"expected a batch of shape (P, {self.dim}), got {X.shape}")
        rows = X.shape[0]
        remaining = self.remaining
        if remaining is not None:
            if remaining <= 0:
                raise BudgetExhausted(f"the budget of {self.max_evaluations} evaluations is spent")
            rows = min(rows, remaining)
        batch = X[:rows]
        # A read-only view: an objective that writes into X would corrupt the
        # optimizer's state silently; this makes it fail loudly instead, for free.
        batch = batch.view()
        batch.flags.writeable = False
        if self._evaluate_terms is not None:
            total, terms = self._evaluate_terms(batch)
        else:
            total, terms = self.objective(batch), None
        values = self._check("objective", total, rows)
        self.nfev += rows
        if rows:
            best = int(np.argmin(values))
            if values[best] < self.best_fun or self.best_x is None:
                self.best_fun = float(values[best])
                self.best_x = np.array(batch[best])
                self.best_x.flags.writeable = False
                self.best_terms = (
                    {name: float(self._check(f"term {name!r}", v, rows)[best]) for name, v in terms.items()}
                    if terms
                    else {}
                )
        return values

    @staticmethod
    def _check(what: str, values: Any, rows: int) -> np.ndarray:
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (rows,):
            raise ConfigError(
                f"{what} returned shape {values.shape} for a batch of {rows} points",
                f"return one value per row of X, an array of shape ({rows},)",
            )
        if np.isnan(values).any():
            # NaN compares false with everything; as +inf it is simply never the best.
            values = np.where(np.isnan(values), np.inf, values)
        return values


# --------------------------------------------------------------------------- checkpoints


CHECKPOINT_FORMAT = 1


@dataclass(frozen=True)
class Checkpoint:
    """Everything needed to continue a run exactly where it was (picklable).

    ``optimizer`` / ``options`` identify the method; ``state`` is its own state
    (PSO: :class:`optimizers.pso.SwarmState`, including the generator state);
    the rest is the driver's progress at the end of iteration ``nit``.
    """

    optimizer: str
    options: dict[str, Any]
    lower: np.ndarray
    upper: np.ndarray
    seed: int
    state: Any
    nfev: int
    nit: int
    seconds: float
    best_x: np.ndarray | None
    best_fun: float
    best_terms: dict[str, float]
    stall: _StallTracker
    termination: "Termination | None" = None
    format: int = CHECKPOINT_FORMAT


def save_checkpoint(checkpoint: Checkpoint, path: str | os.PathLike) -> Path:
    """Pickle ``checkpoint`` to ``path`` atomically (temporary file, then ``os.replace``).

    A crash while writing leaves the previous checkpoint intact.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as stream:
            pickle.dump(checkpoint, stream, protocol=pickle.HIGHEST_PROTOCOL)
        # No fsync: os.replace is atomic against a crash of this process (the case
        # that matters: Ctrl-C, a killed job); an fsync cost ~5 ms per checkpoint
        # on a busy disk, for protection against power loss only.
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_checkpoint(path: str | os.PathLike) -> Checkpoint:
    """Read a checkpoint written by :func:`save_checkpoint` (trusted files only: it is a pickle)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"checkpoint {path} does not exist", "give the path of a checkpoint written by a run")
    with path.open("rb") as stream:
        checkpoint = pickle.load(stream)
    if not isinstance(checkpoint, Checkpoint) or checkpoint.format != CHECKPOINT_FORMAT:
        raise ConfigError(f"{path} is not a supportless checkpoint (format {CHECKPOINT_FORMAT})", "resume from a checkpoint of this version")
    return checkpoint


# --------------------------------------------------------------------------- built-in callbacks


class HistoryWriter:
    """Callback writing one JSON line of scalars per iteration, flushed each line.

    Each line: ``{"iteration", "nfev", "best", "mean", "seconds", "terms": {name: value at the best}}``
    (non-finite values as null). Positions are never written (history stays small).

    Parameters
    ----------
    path : str or PathLike
        The file, truncated when the run starts; parent folders are created.
    every : int
        Write every ``every``-th iteration (useful for nlopt, where an iteration is one evaluation).
    append : bool
        Append to an existing file instead of truncating it (to continue a resumed run's history).
    """

    def __init__(self, path: str | os.PathLike, every: int = 1, append: bool = False):
        _check_positive_int("every", every, allow_none=False)
        self.path = Path(path)
        self.every = int(every)
        self.append = bool(append)
        self._stream = None

    def __call__(self, info: IterationInfo) -> None:
        if info.iteration % self.every:
            return None
        if self._stream is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._stream = self.path.open("a" if self.append else "w", encoding="utf-8")
        record = {
            "iteration": info.iteration,
            "nfev": info.nfev,
            "best": _json_float(info.best),
            "mean": _json_float(info.mean),
            "seconds": round(info.seconds, 6),
            "terms": {name: _json_float(v) for name, v in info.best_terms.items()},
        }
        self._stream.write(json.dumps(record) + "\n")
        self._stream.flush()
        return None

    def close(self, result: OptimizeResult | None = None) -> None:
        if self._stream is not None:
            self._stream.close()
            self._stream = None


class CheckpointWriter:
    """Callback saving a resumable :class:`Checkpoint` every ``every`` iterations and at the end.

    The final checkpoint (also after Ctrl-C) is the last completed iteration, so
    ``optimizer.minimize(..., resume=path)`` continues the run bit for bit.
    Optimizers without ``supports_resume`` provide no checkpoint; nothing is written.
    """

    def __init__(self, path: str | os.PathLike, every: int = 10):
        _check_positive_int("every", every, allow_none=False)
        self.path = Path(path)
        self.every = int(every)

    def __call__(self, info: IterationInfo) -> None:
        if info.checkpoint is not None and info.iteration % self.every == 0:
            save_checkpoint(info.checkpoint, self.path)

    def close(self, result: OptimizeResult | None = None) -> None:
        if result is not None and result.checkpoint is not None:
            save_checkpoint(result.checkpoint, self.path)


# --------------------------------------------------------------------------- the run


class Run:
    """One run's shared machinery: counted objective, termination, callbacks, clock.

    Optimizers call :meth:`evaluate` for a batch and :meth:`end_iteration` after
    each iteration; the latter raises :class:`StopRun` when the run must end.
    """

    def __init__(
        self,
        optimizer: "Optimizer",
        objective: Callable[[np.ndarray], np.ndarray],
        bounds: Bounds,
        termination: Termination,
        callbacks: Iterable[Callable[[IterationInfo], Any]],
        seed: int,
        resume: Checkpoint | None = None,
    ):
        self.optimizer = optimizer
        self.bounds = bounds
        self.termination = termination
        self.callbacks = tuple(callbacks)
        self.seed = seed
        self.counter = CountingObjective(objective, bounds.dim, termination.max_evaluations)
        self.nit = 0
        self.stall = _StallTracker()
        self.state: Any = None
        self._seconds_before = 0.0
        if resume is not None:
            self.counter.nfev = resume.nfev
            self.counter.best_x = resume.best_x
            self.counter.best_fun = resume.best_fun
            self.counter.best_terms = dict(resume.best_terms)
            self.nit = resume.nit
            self.stall = dataclasses.replace(resume.stall)
            self.state = resume.state
            self._seconds_before = resume.seconds
        self._boundary = self._boundary_fields(self.nit, dataclasses.replace(self.stall), self.state)
        self._start = time.perf_counter()

    # -- used by optimizers

    def evaluate(self, X: np.ndarray) -> np.ndarray:
        """(P, k) -> (r,) values of the first r <= P rows (the budget may truncate)."""
        return self.counter(X)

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
        if termination.target is not None and counter.best_fun <= termination.target:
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

    def _boundary_fields(self, nit: int, stall: "_StallTracker", state: Any) -> tuple:
        """What a checkpoint holds of an iteration boundary, with the counter's best so far."""
        c = self.counter
        return (c.nfev, nit, c.best_x, c.best_fun, dict(c.best_terms), stall, state)

    def checkpoint(self) -> Checkpoint | None:
        """Snapshot at the last completed iteration, or None when the optimizer cannot resume."""
        nfev, nit, best_x, best_fun, best_terms, stall, state = self._boundary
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


# --------------------------------------------------------------------------- optimizers


class Optimizer(abc.ABC):
    """Base class: subclasses implement :meth:`_search`; :meth:`minimize` does the rest.

    Capabilities (class attributes, for filtering in tests and configs):

    ``batched``
        Evaluates many points per objective call (True) or one (False).
    ``supports_resume``
        Can continue from a :class:`Checkpoint` bit for bit.
    ``is_global``
        Explores the whole box (True) or refines from the start point x = 0 (False).
    ``deterministic``
        Gives the same result whatever the seed.
    """

    registry_name: ClassVar[str] = ""
    batched: ClassVar[bool] = False
    supports_resume: ClassVar[bool] = False
    is_global: ClassVar[bool] = False
    deterministic: ClassVar[bool] = False

    def options_dict(self) -> dict[str, Any]:
        """The constructor options, as plain values (for checkpoints and records)."""
        options = getattr(self, "options", None)
        if options is None:
            return {}
        # Options are frozen dataclasses of scalars: a shallow read is enough (and
        # ~10x cheaper than dataclasses.asdict, which runs every iteration here).
        values = {f.name: getattr(options, f.name) for f in dataclasses.fields(options)}
        return {k: (v.value if isinstance(v, enum.Enum) else v) for k, v in values.items()}

    def describe(self) -> str:
        options = ", ".join(f"{k}={v!r}" for k, v in self.options_dict().items())
        return f"{self.registry_name}({options})"

    def __repr__(self) -> str:
        return self.describe()

    @abc.abstractmethod
    def _search(self, run: Run, state: Any) -> tuple[Status, str] | None:
        """Search until ``run.end_iteration`` raises StopRun, or return (status, message).

        ``state`` is the optimizer state to resume from, or None for a fresh start.
        """

    def minimize(
        self,
        objective: Callable[[np.ndarray], np.ndarray],
        lower: Any,
        upper: Any,
        *,
        termination: Termination | None = None,
        seed: int | np.random.Generator | None = None,
        callbacks: Iterable[Callable[[IterationInfo], Any]] = (),
        resume: Checkpoint | str | os.PathLike | None = None,
    ) -> OptimizeResult:
        """Minimise ``objective`` over the box ``[lower, upper]``.

        Parameters
        ----------
        objective : callable
            ``f(X (P, k)) -> (P,)``, optionally with ``evaluate_terms``.
        lower, upper : (k,) array-likes
            The box.
        termination : Termination, optional
            Defaults to the checkpoint's when resuming, else to
            :data:`DEFAULT_TERMINATION` (24,000 evaluations).
        seed : int or numpy.random.Generator, optional
            All randomness derives from it; None draws one (stored in ``result.seed``).
        callbacks : iterable of callables
            Each called with an :class:`IterationInfo` after every iteration.
        resume : Checkpoint or path, optional
            Continue a run from a checkpoint (only with ``supports_resume``); its
            seed is used and ``seed`` is ignored.

        Returns
        -------
        OptimizeResult
            Also when the run was interrupted by Ctrl-C (status ``"interrupted"``)
            or the objective raised after at least one successful evaluation
            (status ``"error"``, the exception in ``result.exception``).
        """
        bounds = Bounds.of(lower, upper)
        checkpoint = self._checkpoint_for(resume, bounds)
        if termination is None:
            # A resumed run keeps the termination it was started with.
            termination = checkpoint.termination if checkpoint is not None else DEFAULT_TERMINATION
        if not isinstance(termination, Termination):
            raise ConfigError(f"termination must be a Termination, got {type(termination).__name__}", "pass Termination(...)")
        termination.require_bound()
        run_seed = checkpoint.seed if checkpoint is not None else resolve_seed(seed)
        run = Run(self, objective, bounds, termination, callbacks, run_seed, resume=checkpoint)
        exception = None
        try:
            if checkpoint is not None:
                run.check_termination()
            outcome = self._search(run, None if checkpoint is None else checkpoint.state)
            status, message = outcome if outcome is not None else (Status.CONVERGED, "the optimizer stopped by itself")
        except StopRun as stop:
            status, message = stop.status, stop.message
        except BudgetExhausted as stop:
            status, message = Status.MAX_EVALUATIONS, str(stop)
        except KeyboardInterrupt:
            status, message = Status.INTERRUPTED, f"interrupted after {run.counter.nfev} evaluations; the best point so far is kept"
        except Exception as exc:
            if run.counter.best_x is None:
                raise  # nothing evaluated, nothing to save: the caller sees the real error
            status = Status.ERROR
            message = f"{type(exc).__name__}: {' '.join(str(exc).split())} (the best point so far is kept)"
            exception = exc
        result = run.result(status, message, exception)
        for callback in run.callbacks:
            close = getattr(callback, "close", None)
            if close is not None:
                close(result)
        return result

    def resume(
        self,
        objective: Callable[[np.ndarray], np.ndarray],
        checkpoint: Checkpoint | str | os.PathLike,
        *,
        termination: Termination | None = None,
        callbacks: Iterable[Callable[[IterationInfo], Any]] = (),
    ) -> OptimizeResult:
        """Continue the run saved in ``checkpoint`` (bounds, seed and by default termination from it).

        With the original termination, the result is bit-identical to the run
        that was never interrupted; pass a larger budget to extend a finished run.
        """
        checkpoint = checkpoint if isinstance(checkpoint, Checkpoint) else load_checkpoint(checkpoint)
        return self.minimize(
            objective,
            checkpoint.lower,
            checkpoint.upper,
            termination=termination if termination is not None else checkpoint.termination,
            callbacks=callbacks,
            resume=checkpoint,
        )

    def _checkpoint_for(self, resume: Any, bounds: Bounds) -> Checkpoint | None:
        if resume is None:
            return None
        if not self.supports_resume:
            raise ConfigError(f"{self.registry_name} cannot resume from a checkpoint", "start a fresh run or use pso")
        checkpoint = resume if isinstance(resume, Checkpoint) else load_checkpoint(resume)
        if checkpoint.optimizer != self.registry_name or checkpoint.options != self.options_dict():
            raise ConfigError(
                f"the checkpoint was written by {checkpoint.optimizer} with options {checkpoint.options}, "
                f"not by {self.describe()}",
                "resume with the optimizer and options that wrote the checkpoint",
            )
        if not bounds.same_as(Bounds(checkpoint.lower, checkpoint.upper)):
            raise ConfigError("the checkpoint was written for other bounds", "resume with the bounds of the original run")
        return checkpoint


class AskTellOptimizer(Optimizer):
    """A population method as three functions on an explicit, picklable state.

    ``init_state(bounds, seed) -> state``; ``ask(state) -> X (P, k)`` (the points to
    evaluate next); ``tell(state, values (P,), bounds, progress) -> state`` (values
    of rows the budget did not allow are +inf). The loop lives here, once.
    """

    batched = True
    supports_resume = True

    @abc.abstractmethod
    def init_state(self, bounds: Bounds, seed: int) -> Any: ...

    @abc.abstractmethod
    def ask(self, state: Any) -> np.ndarray: ...

    @abc.abstractmethod
    def tell(self, state: Any, values: np.ndarray, bounds: Bounds, progress: float) -> Any: ...

    def _search(self, run: Run, state: Any) -> None:
        if state is None:
            state = self.init_state(run.bounds, run.seed)
        while True:
            X = self.ask(state)
            values = run.evaluate(X)
            if values.shape[0] < X.shape[0]:
                values = np.concatenate([values, np.full(X.shape[0] - values.shape[0], np.inf)])
            finite = values[np.isfinite(values)]
            mean = float(finite.mean()) if finite.size else math.inf
            state = self.tell(state, values, run.bounds, run.progress(iterations=run.nit + 1))
            run.end_iteration(state, mean)


def minimize(
    objective: Callable[[np.ndarray], np.ndarray],
    lower: Any,
    upper: Any,
    optimizer: str | Optimizer = "pso",
    *,
    termination: Termination | None = None,
    seed: int | np.random.Generator | None = None,
    callbacks: Iterable[Callable[[IterationInfo], Any]] = (),
    resume: Checkpoint | str | os.PathLike | None = None,
    **options: Any,
) -> OptimizeResult:
    """Minimise with a registered optimizer by name (options go to its constructor) or an instance.

    Example: ``minimize(f, lo, hi, "nlopt", algorithm="LN_BOBYQA",
    termination=Termination(max_evaluations=5000), seed=1)``.
    See :meth:`Optimizer.minimize` for the other parameters.
    """
    if isinstance(optimizer, str):
        from supportless.framework.registry import OPTIMIZERS

        optimizer = OPTIMIZERS.create(optimizer, **options)
    elif options:
        raise ConfigError(
            f"options {sorted(options)} were given with an optimizer instance",
            "pass options to the optimizer's constructor, or give the optimizer by name",
        )
    return optimizer.minimize(
        objective, lower, upper, termination=termination, seed=seed, callbacks=callbacks, resume=resume
    )


def resume(
    objective: Callable[[np.ndarray], np.ndarray],
    checkpoint: Checkpoint | str | os.PathLike,
    *,
    termination: Termination | None = None,
    callbacks: Iterable[Callable[[IterationInfo], Any]] = (),
) -> OptimizeResult:
    """Continue a checkpointed run with the optimizer (and options) that wrote it.

    Example: ``resume(f, "outputs/swarm.pkl")`` after Ctrl-C, or
    ``resume(f, path, termination=Termination(max_evaluations=48_000))`` to extend it.
    """
    from supportless.framework.registry import OPTIMIZERS

    checkpoint = checkpoint if isinstance(checkpoint, Checkpoint) else load_checkpoint(checkpoint)
    optimizer = OPTIMIZERS.create(checkpoint.optimizer, **checkpoint.options)
    return optimizer.resume(objective, checkpoint, termination=termination, callbacks=callbacks)


def build_options(options_type: type, registry_name: str, given: dict[str, Any]) -> Any:
    """Instantiate the frozen options dataclass ``options_type`` from keyword options.

    Unknown names raise ConfigError listing the valid ones (a TypeError would not
    tell a config author what to write).
    """
    valid = [f.name for f in dataclasses.fields(options_type)]
    unknown = sorted(set(given) - set(valid))
    if unknown:
        raise ConfigError(
            f"unknown option(s) {', '.join(unknown)} for optimizer {registry_name}; valid options: {', '.join(valid)}",
            "remove or rename the option",
        )
    return options_type(**given)
