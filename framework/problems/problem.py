"""The problem: a rig, a weighted energy and box bounds, evaluated in batches."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..rigging import skinning
from .energy import DeformationBatch, EnergyContext, WeightedSum
from .limits import LimitSet


@dataclass(frozen=True, eq=False)
class OutputSurface:
    """The full-resolution surface that is written and measured.

    Attributes
    ----------
    vertices : (q, d) rest positions
    faces : (g, 3) triangles (the planar triangles in 2D)
    weights : (q, m) skinning weights, interpolated off the volume mesh
    """

    vertices: np.ndarray
    faces: np.ndarray
    weights: np.ndarray

    @cached_property
    def lbs(self) -> np.ndarray:
        """Its LBS matrix, (q, (d+1) m)."""
        return skinning.lbs_matrix(self.vertices, self.weights)


class Problem:
    """Ties solid, handles, weights, energy and bounds together.

    ``evaluate(X)`` maps (P, k) parameters to (P,) objective values;
    ``evaluate_terms(X)`` also returns each term's (unweighted) values; and
    ``deform(x)`` gives the full-resolution deformed surface on the plate.
    """

    def __init__(
        self,
        context: EnergyContext,
        energy: WeightedSum,
        lower: np.ndarray,
        upper: np.ndarray,
        output: OutputSurface,
        limits: "LimitSet | None" = None,
    ):
        self.context = context
        self.limits = limits
        self.energy = energy
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.output = output
        if self.lower.shape != (self.num_parameters,) or self.upper.shape != (self.num_parameters,):
            raise ValueError(f"bounds must have {self.num_parameters} entries")

    @property
    def rig(self):
        return self.context.rig

    @property
    def printer(self):
        return self.context.printer

    @property
    def dim(self) -> int:
        return self.rig.dim

    @property
    def num_parameters(self) -> int:
        return self.rig.num_parameters

    @property
    def term_names(self) -> tuple[str, ...]:
        return tuple(self.energy.terms)

    def batch(self, X: np.ndarray) -> DeformationBatch:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.shape[1] != self.num_parameters:
            raise ValueError(f"expected (P, {self.num_parameters}) parameters, got {X.shape}")
        # A limit that reads the volume mesh gets it from the same skinning as the surface.
        skin_volume = self.limits is not None and self.limits.reads_volume
        return DeformationBatch(self.context, X, skin_volume=skin_volume)

    def evaluate_terms(self, X: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        return self.energy.evaluate_terms(self.batch(X))

    def evaluate(self, X: np.ndarray) -> np.ndarray:
        return self.evaluate_terms(X)[0]

    @property
    def constraint_names(self) -> tuple[str, ...]:
        """Names of the columns of :meth:`violations` (the active limits)."""
        return self.limits.names if self.limits is not None else ()

    def evaluate_constrained(self, X: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
        """Total (P,), each term (P,) and the limits' constraint values (P, c),
        all from one skinned batch (0 on a limit, > 0 breaks it)."""
        batch = self.batch(X)
        total, terms = self.energy.evaluate_terms(batch)
        if self.limits is None:
            return total, terms, np.zeros((len(batch), 0))
        return total, terms, self.limits(batch)

    def violations(self, X: np.ndarray) -> np.ndarray:
        """(P, c) constraint values of the active limits (0 on a limit, > 0 breaks it)."""
        if self.limits is None:
            return np.zeros((len(np.atleast_2d(X)), 0))
        return self.limits(self.batch(X))

    __call__ = evaluate

    def terms(self, X: np.ndarray) -> dict[str, np.ndarray]:
        return self.evaluate_terms(X)[1]

    def _placed(self, V: np.ndarray) -> np.ndarray:
        """Translate along the print direction so the lowest point is on the plate."""
        up = self.printer.up
        return V - (V @ up).min() * up

    def deform(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Full-resolution deformed surface on the build plate: (vertices, faces)."""
        T = skinning.transforms(np.asarray(x, dtype=float)[None], self.context.rotation_centres, self.context.chain)
        V = skinning.deform(self.output.lbs, T)[0]
        return self._placed(V), self.output.faces

    def rest(self) -> tuple[np.ndarray, np.ndarray]:
        """Full-resolution rest surface on the build plate."""
        return self._placed(self.output.vertices), self.output.faces

    def rest_point(self) -> np.ndarray:
        """(k,) the rest pose ``x = 0``, clipped into the box when 0 lies outside it."""
        return np.clip(np.zeros(self.num_parameters), self.lower, self.upper)

    def deform_volume(self, x: np.ndarray) -> np.ndarray:
        """Deformed volume-mesh vertices (n, d) on the plate."""
        return self._placed(self.batch(x).volume_vertices[0])

    @cached_property
    def diagonal(self) -> float:
        return self.rig.solid.diagonal
