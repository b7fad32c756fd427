"""The Energy protocol, the shared per-batch quantities, and weighted sums.

An energy is built once for a rig (its constructor precomputes everything that
does not depend on the deformation) and then evaluates a whole batch: P
deformations in, P values out::

    energy = ENERGIES.create("overhang", context, variant="area")
    values = energy(batch)            # (P,)

Terms never recompute what another term already computed for the same batch:
the deformed surface, facet normals, areas and centroids and the heights above
the build plate are lazily computed, once, on the :class:`DeformationBatch`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Mapping, Protocol, runtime_checkable

import numpy as np
from numba import njit, prange

from . import skinning

if TYPE_CHECKING:  # pragma: no cover
    from .rig import Rig


DEFAULT_ALPHA_MAX = 45.0
#: The part's largest rest extent as printed, mm: the scale of the support
#: model's layers and of the slicer that judges the result (50 mm, like the
#: outcome judge in ../shared/tools; a small print also slices fast).
DEFAULT_PRINT_SIZE_MM = 50.0
"""Degrees: the largest self-supported angle when none is configured (a slicer's common 45-degree overhang)."""


def check_alpha_max(value, name: str = "alpha_max", fix: str | None = None) -> float:
    """``value`` as float degrees in the open interval (0, 90): the one range check of an overhang angle.

    Raises
    ------
    ConfigError
        ``"{name} = {value} is outside (0, 90) degrees"``, with ``fix`` (default:
        set ``name`` between 0 and 90).
    """
    from .errors import ConfigError

    try:
        angle = float(value)
    except (TypeError, ValueError):
        angle = float("nan")
    if isinstance(value, bool) or not 0.0 < angle < 90.0:
        raise ConfigError(
            f"{name} = {value} is outside (0, 90) degrees",
            fix or f"set {name} between 0 and 90 ({DEFAULT_ALPHA_MAX:g} is common)",
        )
    return angle


@dataclass(frozen=True)
class Printer:
    """Print setup: the build direction d_p (unit), the overhang angle and the print size.

    alpha_max is the largest self-supported angle between a facet's tangent
    plane and d_p, in degrees; tau = sin(alpha_max) (METHOD section 6).
    size_mm is the rest shape's largest extent as printed: where the slicer's
    layers fall, so the support model and the slicer judge both use it.
    """

    direction: tuple[float, ...]
    alpha_max: float = DEFAULT_ALPHA_MAX
    size_mm: float = DEFAULT_PRINT_SIZE_MM

    def __post_init__(self):
        d = np.asarray(self.direction, dtype=float)
        norm = float(np.linalg.norm(d))
        if d.ndim != 1 or d.size not in (2, 3) or not np.isfinite(norm) or norm < 1e-12:
            from .errors import ConfigError

            raise ConfigError(
                f"print direction {list(self.direction)} is not a non-zero 2D or 3D vector",
                "set printer.direction to e.g. [0, 0, 1] (3D) or [0, 1] (2D)",
            )
        check_alpha_max(self.alpha_max, fix=f"set printer.alpha_max between 0 and 90 ({DEFAULT_ALPHA_MAX:g} is common)")
        size = self.size_mm
        if isinstance(size, bool) or not isinstance(size, (int, float, np.integer, np.floating)) or not (np.isfinite(size) and size > 0):
            from .errors import ConfigError

            raise ConfigError(
                f"printer.size_mm = {size!r} is not a positive length", f"give the part's printed size in mm, e.g. {DEFAULT_PRINT_SIZE_MM:g}"
            )
        object.__setattr__(self, "size_mm", float(size))
        object.__setattr__(self, "direction", tuple(float(v) for v in d / norm))

    @classmethod
    def default(cls, dim: int, alpha_max: float = DEFAULT_ALPHA_MAX, size_mm: float = DEFAULT_PRINT_SIZE_MM) -> "Printer":
        """+z in 3D, +y in 2D."""
        return cls((0.0, 0.0, 1.0) if dim == 3 else (0.0, 1.0), alpha_max, size_mm)

    @property
    def up(self) -> np.ndarray:
        return np.asarray(self.direction)

    @property
    def tau(self) -> float:
        """sin(alpha_max): a facet with n . d_p < -tau needs support (METHOD section 6)."""
        return float(np.sin(np.radians(self.alpha_max)))

    def for_dim(self, dim: int) -> "Printer":
        if len(self.direction) != dim:
            from .errors import ConfigError

            raise ConfigError(
                f"print direction {list(self.direction)} has {len(self.direction)} components but the shape is {dim}D",
                f"give printer.direction {dim} components",
            )
        return self


@dataclass(frozen=True)
class EnergyContext:
    """What an energy may precompute from: the rig and the printer."""

    rig: "Rig"
    printer: Printer

    @property
    def dim(self) -> int:
        return self.rig.dim


class DeformationBatch:
    """P deformations of one rig, with lazily computed shared quantities.

    Every cached property is computed at most once per batch, whichever term
    asks first. Arrays are shaped (P, ...).
    """

    def __init__(self, context: EnergyContext, X: np.ndarray):
        self.context = context
        self.rig = context.rig
        self.printer = context.printer
        self.X = np.atleast_2d(np.asarray(X, dtype=float))
        self._memo: dict = {}

    def shared(self, key, compute):
        """``compute()`` once per batch and key: what two terms (or a term and a
        limit) need alike, such as one ray cast for the overlap, is computed once."""
        if key not in self._memo:
            self._memo[key] = compute()
        return self._memo[key]

    def __len__(self) -> int:
        return len(self.X)

    @cached_property
    def transforms(self) -> np.ndarray:
        """(P, (d+1) m, d) stacked transposed handle transforms."""
        return skinning.transforms(self.X, self.rig.handles.centroids)

    @cached_property
    def surface_vertices(self) -> np.ndarray:
        """(P, s, d) deformed positions of the volume mesh's boundary vertices."""
        return skinning.deform(self.rig.surface_lbs, self.transforms)

    @cached_property
    def volume_vertices(self) -> np.ndarray:
        """(P, n, d) deformed positions of all volume-mesh vertices."""
        return skinning.deform(self.rig.lbs, self.transforms)

    @cached_property
    def _facet_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """Unit outward normals (P, f, d) and areas (P, f)."""
        V = self.surface_vertices
        F = self.rig.surface_faces
        if self.rig.dim == 3:
            return _facet_frame_3d(V, F)
        edge = V[:, F[:, 1]] - V[:, F[:, 0]]
        # Boundary edges run counter-clockwise: outward is the edge turned right.
        scaled = np.stack([edge[..., 1], -edge[..., 0]], axis=-1)
        length = np.sqrt(np.einsum("pfi,pfi->pf", scaled, scaled))
        return scaled / np.where(length > 0, length, 1.0)[..., None], length

    @cached_property
    def facet_areas(self) -> np.ndarray:
        """(P, f) facet areas (edge lengths in 2D)."""
        return self._facet_frame[1]

    @cached_property
    def facet_normals(self) -> np.ndarray:
        """(P, f, d) unit outward normals (zero for degenerate facets)."""
        return self._facet_frame[0]

    @cached_property
    def facet_centroids(self) -> np.ndarray:
        """(P, f, d) facet centroids."""
        return self.surface_vertices[:, self.rig.surface_faces].mean(axis=2)

    @cached_property
    def vertex_heights(self) -> np.ndarray:
        """(P, s) height of each surface vertex above the build plate.

        The plate passes through the lowest point of each deformed shape.
        """
        h = self.surface_vertices @ self.printer.up
        return h - h.min(axis=1, keepdims=True)

    @cached_property
    def facet_heights(self) -> np.ndarray:
        """(P, f) height of each facet centroid above the plate."""
        h, F = self.vertex_heights, self.rig.surface_faces
        # Column gathers: (P, f, d) fancy indexing plus a mean is 3x slower.
        total = h[:, F[:, 0]].copy()
        for corner in range(1, F.shape[1]):
            total += h[:, F[:, corner]]
        return total / F.shape[1]

    @cached_property
    def up_dot_normals(self) -> np.ndarray:
        """(P, f) n_f . d_p."""
        return self.facet_normals @ self.printer.up


@njit(parallel=True, cache=True)
def _facet_frame_3d(V, F):
    """Unit normals (P, f, 3) and areas (P, f) of triangles, in one pass.

    NumPy needs a dozen (P, f, 3) temporaries for the same thing, and this is
    the hottest shared quantity of a batch. ``prange`` is a compiled parallel
    loop over the batch, not a Python loop.
    """
    P = V.shape[0]
    nf = F.shape[0]
    normals = np.empty((P, nf, 3))
    area = np.empty((P, nf))
    for p in prange(P):
        for f in range(nf):
            a, b, c = F[f, 0], F[f, 1], F[f, 2]
            ux = V[p, b, 0] - V[p, a, 0]
            uy = V[p, b, 1] - V[p, a, 1]
            uz = V[p, b, 2] - V[p, a, 2]
            wx = V[p, c, 0] - V[p, a, 0]
            wy = V[p, c, 1] - V[p, a, 1]
            wz = V[p, c, 2] - V[p, a, 2]
            nx = uy * wz - uz * wy
            ny = uz * wx - ux * wz
            nz = ux * wy - uy * wx
            length = np.sqrt(nx * nx + ny * ny + nz * nz)
            area[p, f] = 0.5 * length
            inv = 1.0 / length if length > 0.0 else 0.0
            normals[p, f, 0] = nx * inv
            normals[p, f, 1] = ny * inv
            normals[p, f, 2] = nz * inv
    return normals, area


@runtime_checkable
class Energy(Protocol):
    """A term of the objective. Construct with ``(context, **params)``."""

    name: str

    def __call__(self, batch: DeformationBatch) -> np.ndarray:
        """Values for the whole batch, shape (P,)."""
        ...


def check_values(name: str, values: np.ndarray, batch_size: int) -> np.ndarray:
    """The framework's one check of what a term returned."""
    values = np.asarray(values, dtype=float)
    if values.shape != (batch_size,):
        raise ValueError(f"energy {name!r} returned shape {values.shape}, expected ({batch_size},)")
    return values


@dataclass
class WeightedSum:
    """sum_i w_i E_i: itself an energy, and it reports every term."""

    terms: Mapping[str, Energy]
    weights: Mapping[str, float]
    name: str = "total"
    _order: tuple[str, ...] = field(init=False)

    def __post_init__(self):
        if set(self.terms) != set(self.weights):
            raise ValueError("terms and weights must name the same energies")
        for key, weight in self.weights.items():
            if not np.isfinite(weight) or weight < 0:
                from .errors import ConfigError

                raise ConfigError(f"weight of energy {key!r} is {weight}", "use a finite weight >= 0")
        self._order = tuple(self.terms)

    def evaluate_terms(self, batch: DeformationBatch) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Total and each term's (unweighted) values, all shaped (P,)."""
        values = {k: check_values(k, self.terms[k](batch), len(batch)) for k in self._order}
        total = np.zeros(len(batch))
        for k in self._order:
            if self.weights[k] != 0.0:
                total += self.weights[k] * values[k]
        return total, values

    def __call__(self, batch: DeformationBatch) -> np.ndarray:
        return self.evaluate_terms(batch)[0]
