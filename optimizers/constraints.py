"""Constraint handling shared by every optimizer: Deb's feasibility rules and the penalty wrapper.

A constrained objective returns, besides its values, constraint values
``c (P, q)`` with ``c <= 0`` feasible (see
:meth:`supportless.framework.problems.problem.Problem.evaluate_constrained`). Their total
violation ``v = sum(max(c, 0))`` ranks points by Deb's feasibility rules
(Deb 2000, "An efficient constraint handling method for genetic algorithms"):

1. a feasible point (v = 0) beats an infeasible one;
2. of two infeasible points, the smaller total violation wins;
3. of two feasible points, the smaller objective wins.

That is the lexicographic order on ``(v, f)``, which is what every comparison
below implements. With no constraints, v = 0 everywhere and the order is the
plain order on f (the same comparisons, bit for bit, as before constraints).

An optimizer that declares ``handles_constraints = False`` (a plugin, or an
nlopt algorithm without native constraints) sees the penalised value
:func:`penalised` instead: ``f + PENALTY * (1 + v)`` for an infeasible point, so
that any infeasible point is worse than any feasible one whose objective is
below ``PENALTY`` (the normalised energies are of order 1) and a smaller
violation is better. The driver still keeps the best point by the rules above.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PENALTY", "total_violation", "better", "best_index", "ranks", "penalised"]

#: Weight of the penalty wrapper (see the module docstring).
PENALTY = 1e3


def total_violation(constraints: np.ndarray | None, rows: int) -> np.ndarray:
    """(rows,) sum of the positive parts of ``constraints`` (rows, q); NaN counts as infinitely violated."""
    if constraints is None:
        return np.zeros(rows)
    c = np.asarray(constraints, dtype=np.float64)
    if c.ndim == 1:
        c = c[:, None]
    if c.shape[0] != rows:
        raise ValueError(f"constraints have {c.shape[0]} rows for a batch of {rows}")
    if c.shape[1] == 0:
        return np.zeros(rows)
    c = np.where(np.isnan(c), np.inf, c)
    return np.maximum(c, 0.0).sum(axis=1)


def better(f_new: np.ndarray, v_new: np.ndarray, f_old: np.ndarray, v_old: np.ndarray) -> np.ndarray:
    """Where ``(f_new, v_new)`` beats ``(f_old, v_old)`` by the feasibility rules (strictly)."""
    return (v_new < v_old) | ((v_new == v_old) & (f_new < f_old))


def best_index(f: np.ndarray, v: np.ndarray) -> int:
    """Index of the best point (the first of equals, like ``np.argmin``)."""
    if not np.any(v):
        return int(np.argmin(f))
    smallest = v.min()
    candidates = np.flatnonzero(v == smallest)
    return int(candidates[np.argmin(f[candidates])])


def ranks(f: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(P,) rank of each point in the feasibility order (0 = best; ties by index)."""
    order = np.lexsort((np.arange(len(f)), f, v))
    out = np.empty(len(f), dtype=np.int64)
    out[order] = np.arange(len(f))
    return out


def penalised(f: np.ndarray, v: np.ndarray, weight: float = PENALTY) -> np.ndarray:
    """``f`` where feasible, ``f + weight * (1 + v)`` where not."""
    f = np.asarray(f, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    return np.where(v > 0, f + weight * (1.0 + v), f)
