"""The search box ``lower <= x <= upper`` every optimizer works in."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from supportless.framework.errors import ConfigError

__all__ = ["Bounds"]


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
