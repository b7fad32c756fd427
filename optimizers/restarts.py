"""Several independent searches in one run (``optimizer.restarts``), sharing its budget.

One seed is one sample: the same bunny pose gave -38.5, -42.0 and -48.1 % for
seeds 0, 1 and 2 (issue 27). Running R independent searches and letting the
final judge (the slicer, :mod:`experiments.select`) pick among all their
optima narrows that spread at no extra evaluations: the budget and the time
limit are split evenly between them, and every search's optimum is offered to
the judge (:attr:`Restarts.optima`), not only the best by the proxy.

Search 0 uses the run's seed itself, so ``restarts=1`` is the plain run, bit
for bit; search r > 0 uses a seed derived from (seed, r) by
:class:`numpy.random.SeedSequence`, so the whole run repeats from its seed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

import numpy as np

from .archive import Archive
from .result import IterationInfo, OptimizeResult
from .termination import Status, Termination


def restart_seed(seed: int, index: int) -> int:
    """The seed of search ``index`` of a run seeded ``seed`` (search 0: ``seed`` itself)."""
    if index == 0:
        return int(seed)
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1, dtype=np.uint32)[0])


def split_termination(termination: Termination, count: int) -> list[Termination]:
    """``termination`` shared by ``count`` searches: evaluations, iterations and seconds
    split evenly (the first searches take the remainder), stall and target kept."""
    def share(total, i, integer=True):
        if total is None:
            return None
        if not integer:
            return total / count
        return total // count + (1 if i < total % count else 0)

    return [
        dataclasses.replace(
            termination,
            max_evaluations=share(termination.max_evaluations, i),
            max_iterations=share(termination.max_iterations, i),
            max_seconds=share(termination.max_seconds, i, integer=False),
        )
        for i in range(count)
    ]


@dataclass
class Restarts:
    """What :func:`minimize_restarts` found: ``result`` (the best search's, with every
    search's evaluations, iterations and seconds) and each search's own optimum."""

    result: OptimizeResult
    optima: list[OptimizeResult] = field(default_factory=list)


class _Offset:
    """A callback seen by search r as if the run had not restarted: evaluations and
    seconds count from the run's start, and ``close`` waits for the last search."""

    def __init__(self, callback: Callable[[IterationInfo], Any]):
        self.callback = callback
        self.nfev = 0
        self.iterations = 0
        self.seconds = 0.0

    def __call__(self, info: IterationInfo):
        return self.callback(dataclasses.replace(
            info, nfev=info.nfev + self.nfev, iteration=info.iteration + self.iterations, seconds=info.seconds + self.seconds,
        ))


def best_of(optima: list[OptimizeResult], lower, upper, archive_size: int, what: str = "independent searches") -> OptimizeResult:
    """One result for several searches of one problem: the best (feasible first, then the
    lowest objective, the optimizers' own order) with every search's evaluations,
    iterations and seconds, their archives merged, and the status of a search that
    was interrupted or failed (it ended the run)."""
    best = min(optima, key=lambda r: (r.violation > 0, r.violation, r.fun))
    stopped = next((r for r in optima if r.status in (Status.INTERRUPTED, Status.ERROR)), None)
    merged = Archive(lower, upper, size=archive_size)
    for r in optima:
        if r.archive is not None and r.archive.points:
            merged.update(np.asarray(r.archive.points), np.asarray(r.archive.values), np.zeros(len(r.archive.values)))
    ended = stopped if stopped is not None else best
    return dataclasses.replace(
        best,
        nfev=sum(int(r.nfev) for r in optima),
        nit=sum(int(r.nit) for r in optima),
        seconds=sum(float(r.seconds) for r in optima),
        status=ended.status,
        message=ended.message + f" (best of {len(optima)} {what})",
        success=stopped is None and best.success,
        exception=ended.exception,
        archive=merged,
        checkpoint=None,  # several searches: nothing to resume bit for bit
    )


def minimize_restarts(
    optimizer, problem, lower, upper, *, termination: Termination, seed: int, count: int,
    callbacks: Iterable[Callable[[IterationInfo], Any]] = (), archive_size: int = 16, resume: Any = None,
) -> Restarts:
    """``count`` independent runs of ``optimizer`` sharing ``termination``; see the module docstring.

    An interrupted or failed search ends the run (its result is the run's status).
    """
    callbacks = list(callbacks)
    if count <= 1:
        result = optimizer.minimize(
            problem, lower, upper, termination=termination, seed=seed, callbacks=callbacks, resume=resume,
            archive=Archive(lower, upper, size=archive_size),
        )
        return Restarts(result, [result])
    wrapped = [_Offset(c) for c in callbacks]
    optima: list[OptimizeResult] = []
    for index, share in enumerate(split_termination(termination, count)):
        result = optimizer.minimize(
            problem, lower, upper, termination=share, seed=restart_seed(seed, index), callbacks=wrapped,
            archive=Archive(lower, upper, size=archive_size),
        )
        optima.append(result)
        for w in wrapped:
            w.nfev += int(result.nfev)
            w.iterations += int(result.nit)
            w.seconds += float(result.seconds)
        if result.status in (Status.INTERRUPTED, Status.ERROR):
            break
    # The run's own seed repeats it (search r's is derived from it).
    combined = dataclasses.replace(best_of(optima, lower, upper, archive_size, f"of {count} independent searches"), seed=int(seed))
    for callback in callbacks:
        close = getattr(callback, "close", None)
        if close is not None:
            close(combined)
    return Restarts(combined, optima)
