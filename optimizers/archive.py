"""An archive of the best distinct feasible points a run evaluated, for a final judge.

The objective is a proxy (the support model, not the slicer); the best few
*different* candidates it found are kept so that a slower, truer measure can
pick among them after the run (``select.slicer_top_k``). Two points are the
same candidate when their distance, in box-normalised coordinates
(``(x - lower) / width``) divided by sqrt(k), is below ``radius``; the better
one stays.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Archive"]


@dataclass
class Archive:
    """The ``size`` best distinct feasible points seen, best first.

    Parameters
    ----------
    lower, upper : (k,) arrays, the box (for the distance)
    size : int, how many to keep
    radius : float, the distance under which two points are one candidate
    """

    lower: np.ndarray
    upper: np.ndarray
    size: int = 16
    radius: float = 0.02
    points: list[np.ndarray] = field(default_factory=list)
    values: list[float] = field(default_factory=list)

    def __post_init__(self):
        self.lower = np.asarray(self.lower, dtype=float)
        self.upper = np.asarray(self.upper, dtype=float)
        width = self.upper - self.lower
        self._scale = np.where(width > 0, 1.0 / np.where(width > 0, width, 1.0), 0.0) / np.sqrt(max(len(width), 1))
        if self.size < 1:
            raise ValueError("an archive keeps at least one point")

    def update(self, X: np.ndarray, values: np.ndarray, violations: np.ndarray) -> None:
        """Offer a batch: rows (k,) with their values and total violations."""
        feasible = np.flatnonzero((violations == 0) & np.isfinite(values))
        if feasible.size == 0:
            return
        if len(self.values) >= self.size:
            feasible = feasible[values[feasible] < self.values[-1]]
        for row in feasible[np.argsort(values[feasible], kind="stable")]:
            self._offer(X[row], float(values[row]))

    def _offer(self, x: np.ndarray, value: float) -> None:
        if self.points:
            gaps = np.linalg.norm((np.asarray(self.points) - x) * self._scale, axis=1)
            near = np.flatnonzero(gaps < self.radius)
            # It stands for every kept point near it, so it must beat them all;
            # then they go (the kept points stay pairwise distinct).
            if near.size:
                if value >= min(self.values[i] for i in near):
                    return
                for i in near[::-1]:
                    del self.points[i], self.values[i]
        position = int(np.searchsorted(self.values, value, side="right"))
        self.points.insert(position, np.array(x, dtype=float))
        self.values.insert(position, value)
        del self.points[self.size :], self.values[self.size :]

    def __len__(self) -> int:
        return len(self.points)
