"""Control handles: points and bones (segments)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Handles:
    """m handles; a point handle has ``start == end``.

    Attributes
    ----------
    starts, ends : (m, d) arrays
    """

    starts: np.ndarray
    ends: np.ndarray

    @classmethod
    def from_points(cls, points: np.ndarray) -> "Handles":
        points = np.asarray(points, dtype=float)
        return cls(points.copy(), points.copy())

    def __len__(self) -> int:
        return len(self.starts)

    @property
    def dim(self) -> int:
        return int(self.starts.shape[1])

    @property
    def is_bone(self) -> np.ndarray:
        """(m,) bool: True for bone handles."""
        return np.linalg.norm(self.ends - self.starts, axis=1) > 0

    @property
    def centroids(self) -> np.ndarray:
        """(m, d) centres of rotation: the point, or the bone's midpoint."""
        return 0.5 * (self.starts + self.ends)
