"""The optimizer interface: :class:`Optimizer` (one driver, :meth:`~Optimizer.minimize`), :class:`AskTellOptimizer`, and :func:`minimize` / :func:`resume` by name.

An optimizer minimises a *batched* objective ``f(X) -> F`` with ``X`` of shape
``(P, k)`` (P candidate parameter vectors) and ``F`` of shape ``(P,)`` over a box
``lower <= x <= upper``. When the objective also has a method
``evaluate_terms(X) -> (total (P,), {name: (P,)})`` it is used instead, so the
value of every energy term at the best point is known.

One driver, :meth:`Optimizer.minimize`, owns everything that is not the search
itself (SciPy's ``OptimizeResult``, pymoo's ``minimize``):

* :class:`~.objective.CountingObjective` counts evaluations (rows), never evaluates
  more rows than the budget has left (it truncates the batch), keeps the best point,
  value and terms ever seen, checks the output shape and turns NaN into +inf;
* :class:`~.termination.Termination` stops on evaluations, iterations, seconds,
  stall or a target, in any combination;
* callbacks run once per iteration with an :class:`~.result.IterationInfo` and may
  stop the run by returning True or raising StopIteration;
  :class:`~.callbacks.HistoryWriter` writes JSON lines of scalars and
  :class:`~.callbacks.CheckpointWriter` pickles a resumable
  :class:`~.checkpoint.Checkpoint` every few iterations;
* Ctrl-C (KeyboardInterrupt) and an exception in the objective return the best
  result found so far (status ``"interrupted"`` / ``"error"``) instead of losing it.

An optimizer only implements ``_search(run, state)``. Population methods derive
from :class:`AskTellOptimizer` and implement ``init_state`` / ``ask`` / ``tell``
on an explicit, picklable state; methods that own their loop (nlopt) call
``run.evaluate`` and ``run.end_iteration`` from inside it (see :mod:`.run`).
"""

from __future__ import annotations

import abc
import dataclasses
import enum
import math
import os
from typing import Any, Callable, ClassVar, Iterable

import numpy as np

from supportless.framework.errors import ConfigError

from .archive import Archive
from .bounds import Bounds
from .checkpoint import Checkpoint, load_checkpoint
from .objective import BudgetExhausted
from .options import resolve_seed
from .result import IterationInfo, OptimizeResult
from .run import Run, StopRun
from .termination import DEFAULT_TERMINATION, Status, Termination

__all__ = ["Optimizer", "AskTellOptimizer", "minimize", "resume", "interrupt_inside"]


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
    ``handles_constraints``
        Ranks points of a constrained objective itself (True); otherwise the
        driver hands it penalised values (:mod:`.constraints`).
    """

    registry_name: ClassVar[str] = ""
    handles_constraints: ClassVar[bool] = False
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
        archive: Archive | None = None,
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
        archive : Archive, optional
            Filled with the best distinct feasible points evaluated (returned as
            ``result.archive``; a resumed run continues the checkpoint's).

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
        run = Run(self, objective, bounds, termination, callbacks, run_seed, resume=checkpoint, archive=archive)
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
        except SystemError as exc:
            # A signal handler that raises while a compiled (numba) kernel runs surfaces as
            # "SystemError: ... returned a result with an exception set", the KeyboardInterrupt chained.
            if not interrupt_inside(exc):
                if run.counter.best_x is None:
                    raise
                status, message, exception = Status.ERROR, f"SystemError: {' '.join(str(exc).split())} (the best point so far is kept)", exc
            else:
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


def interrupt_inside(error: BaseException) -> bool:
    """Whether a KeyboardInterrupt is chained into ``error``."""
    seen = set()
    while error is not None and id(error) not in seen:
        if isinstance(error, KeyboardInterrupt):
            return True
        seen.add(id(error))
        error = error.__cause__ or error.__context__
    return False


class AskTellOptimizer(Optimizer):
    """A population method as three functions on an explicit, picklable state.

    ``init_state(bounds, seed) -> state``; ``ask(state) -> X (P, k)`` (the points to
    evaluate next); ``tell(state, values (P,), bounds, progress) -> state`` (values
    of rows the budget did not allow are +inf). The loop lives here, once. A
    method with ``handles_constraints = True`` is told
    ``tell(..., violations=(P,))`` too: each row's total constraint violation.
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
        ranked = self.handles_constraints and run.counter.constrained
        while True:
            X = self.ask(state)
            if ranked:
                values, violations = run.evaluate_with_violations(X)
            else:
                values, violations = run.evaluate(X), None
            missing = X.shape[0] - values.shape[0]
            if missing:
                values = np.concatenate([values, np.full(missing, np.inf)])
                if violations is not None:
                    violations = np.concatenate([violations, np.full(missing, np.inf)])
            finite = values[np.isfinite(values)]
            mean = float(finite.mean()) if finite.size else math.inf
            progress = run.progress(iterations=run.nit + 1)
            if ranked:
                state = self.tell(state, values, run.bounds, progress, violations=violations)
            else:
                state = self.tell(state, values, run.bounds, progress)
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
    archive: Archive | None = None,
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
        objective, lower, upper, termination=termination, seed=seed, callbacks=callbacks, resume=resume, archive=archive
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
