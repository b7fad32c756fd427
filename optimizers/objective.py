"""The counted objective: evaluations against the budget, the best point seen, shape checks."""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from supportless.framework.errors import ConfigError

from .archive import Archive
from .constraints import better, best_index, total_violation

__all__ = ["CountingObjective", "BudgetExhausted"]


class BudgetExhausted(Exception):
    """Raised by :class:`CountingObjective` when asked to evaluate with no budget left."""


class CountingObjective:
    """Wraps a batched objective: counts rows, enforces the budget, keeps the best.

    Parameters
    ----------
    objective : callable
        ``objective(X (r, k)) -> (r,)``; if it has ``evaluate_terms(X) -> (total
        (r,), {name: (r,)})``, that is called instead, and if it has
        ``evaluate_constrained(X) -> (total, terms, c (r, q))`` that is called
        (``c <= 0`` feasible; :mod:`.constraints`).
    dim : int
        k, the number of parameters.
    max_evaluations : int, optional
        Rows that may be evaluated in total; a batch is truncated to what remains.

    Attributes
    ----------
    nfev : int
        Rows evaluated (counted when the objective returns).
    best_x : (k,) numpy array or None
        Best row seen by the feasibility rules (a private copy), ``best_fun`` its
        value, ``best_terms`` its terms, ``best_violation`` its total violation
        (0: feasible; always 0 without constraints).
    constrained : bool
        Whether the objective has constraints.
    """

    def __init__(
        self,
        objective: Callable[[np.ndarray], np.ndarray],
        dim: int,
        max_evaluations: int | None = None,
        archive: "Archive | None" = None,
    ):
        if not callable(objective):
            raise ConfigError(f"objective {objective!r} is not callable", "pass a function f(X (P, k)) -> (P,)")
        self.objective = objective
        self._evaluate_terms = getattr(objective, "evaluate_terms", None)
        self._evaluate_constrained = getattr(objective, "evaluate_constrained", None)
        self.constrained = self._evaluate_constrained is not None
        self.dim = int(dim)
        self.max_evaluations = max_evaluations
        self.nfev = 0
        self.best_x: np.ndarray | None = None
        self.best_fun = math.inf
        self.best_terms: dict[str, float] = {}
        self.best_violation = 0.0
        #: The best distinct feasible points seen (optional; :mod:`.archive`).
        self.archive = archive
        #: (r, q) constraint values of the last batch (None without constraints).
        self.last_constraints: np.ndarray | None = None

    @property
    def remaining(self) -> int | None:
        """Rows the budget still allows (None when unlimited)."""
        return None if self.max_evaluations is None else self.max_evaluations - self.nfev

    def __call__(self, X: np.ndarray) -> np.ndarray:
        """Values of the first ``r = min(P, remaining)`` rows of ``X`` (see :meth:`evaluate`)."""
        return self.evaluate(X)[0]

    def evaluate(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Evaluate the first ``r = min(P, remaining)`` rows of ``X``.

        Parameters
        ----------
        X : (P, k) array-like

        Returns
        -------
        values : (r,) float64 numpy array
            Values of the evaluated rows, NaN replaced by +inf.
        violations : (r,) float64 numpy array
            Total constraint violation of each row (zeros without constraints).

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
        constraints = None
        if self._evaluate_constrained is not None:
            total, terms, constraints = self._evaluate_constrained(batch)
        elif self._evaluate_terms is not None:
            total, terms = self._evaluate_terms(batch)
        else:
            total, terms = self.objective(batch), None
        values = self._check("objective", total, rows)
        violations = total_violation(constraints, rows)
        if constraints is not None:
            self.last_constraints = np.asarray(constraints, dtype=np.float64).reshape(rows, -1)
        self.nfev += rows
        if self.archive is not None and rows:
            self.archive.update(batch, values, violations)
        if rows:
            best = best_index(values, violations)
            if self.best_x is None or better(values[best], violations[best], self.best_fun, self.best_violation):
                self.best_fun = float(values[best])
                self.best_violation = float(violations[best])
                self.best_x = np.array(batch[best])
                self.best_x.flags.writeable = False
                self.best_terms = (
                    {name: float(self._check(f"term {name!r}", v, rows)[best]) for name, v in terms.items()}
                    if terms
                    else {}
                )
        return values, violations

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
