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
from ..rigging import skinning
from ..geometry.facets import facet_normals_3d, surface_geometry_3d, surface_heights_3d

if TYPE_CHECKING:  # pragma: no cover
    from ..rigging.rig import Rig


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
    from ..errors import ConfigError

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
            from ..errors import ConfigError

            raise ConfigError(
                f"print direction {list(self.direction)} is not a non-zero 2D or 3D vector",
                "set printer.direction to e.g. [0, 0, 1] (3D) or [0, 1] (2D)",
            )
        check_alpha_max(self.alpha_max, fix=f"set printer.alpha_max between 0 and 90 ({DEFAULT_ALPHA_MAX:g} is common)")
        size = self.size_mm
        if isinstance(size, bool) or not isinstance(size, (int, float, np.integer, np.floating)) or not (np.isfinite(size) and size > 0):
            from ..errors import ConfigError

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
            from ..errors import ConfigError

            raise ConfigError(
                f"print direction {list(self.direction)} has {len(self.direction)} components but the shape is {dim}D",
                f"give printer.direction {dim} components",
            )
        return self


@dataclass(frozen=True)
class EnergyContext:
    """What an energy may precompute from: the rig, the printer, and where the
    handles turn (``pivot``: ``centroid``, ``joint`` or ``chain``, :mod:`framework.rigging.pivots`)."""

    rig: "Rig"
    printer: Printer
    pivot: str = "centroid"

    def __post_init__(self):
        from ..rigging.pivots import check_pivot

        check_pivot(self.pivot)

    @property
    def dim(self) -> int:
        return self.rig.dim

    @cached_property
    def rotation_centres(self) -> np.ndarray:
        """(m, d) each handle's centre of rotation, once per context (the joints
        depend on the print direction, so an oriented rig gets its own)."""
        from ..rigging.pivots import rotation_centres

        return rotation_centres(self.rig.handles, self.printer.up, self.pivot)

    @cached_property
    def chain(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(parents, order) of ``pivot=chain`` (:func:`framework.rigging.pivots.joint_parents`), else None."""
        if self.pivot != "chain":
            return None
        from ..rigging.pivots import joint_parents

        return joint_parents(self.rig.handles, self.printer.up)


class DeformationBatch:
    """P deformations of one rig, with lazily computed shared quantities.

    Every cached property is computed at most once per batch, whichever term
    asks first. Arrays are shaped (P, ...).

    ``skin_volume=True`` (the problem sets it when a limit reads the volume
    mesh) skins every volume-mesh vertex in one product, boundary vertices
    first (:attr:`surface_first_vertices`), and the surface is a view of it:
    no vertex is skinned twice.
    """

    def __init__(self, context: EnergyContext, X: np.ndarray, *, skin_volume: bool = False):
        self.context = context
        self.rig = context.rig
        self.printer = context.printer
        self.X = np.atleast_2d(np.asarray(X, dtype=float))
        self.skin_volume = bool(skin_volume)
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
        return skinning.transforms(self.X, self.context.rotation_centres, self.context.chain)

    @cached_property
    def surface_first_vertices(self) -> np.ndarray:
        """(P, n, d) every volume-mesh vertex deformed, in ``rig.surface_first``
        order: the s boundary vertices first, then the interior."""
        return skinning.deform(self.rig.surface_first_lbs, self.transforms)

    @property
    def volume_skinned(self) -> bool:
        """Whether this batch skins (or has skinned) the whole volume mesh surface first."""
        return self.skin_volume or "surface_first_vertices" in self.__dict__

    @cached_property
    def surface_vertices(self) -> np.ndarray:
        """(P, s, d) deformed positions of the volume mesh's boundary vertices
        (a view of :attr:`surface_first_vertices` when the volume is skinned)."""
        if self.volume_skinned:
            return self.surface_first_vertices[:, : len(self.rig.surface_vertex_ids)]
        return skinning.deform(self.rig.surface_lbs, self.transforms)

    @property
    def surface_rows(self) -> np.ndarray:
        """(P, n' >= s, d) C-contiguous array whose first s rows per shape are
        :attr:`surface_vertices`: what compiled kernels read (a strided view
        would keep them from vectorising)."""
        if self.volume_skinned:
            return self.surface_first_vertices
        return self.surface_vertices

    @cached_property
    def volume_vertices(self) -> np.ndarray:
        """(P, n, d) deformed positions of all volume-mesh vertices, in the mesh's order."""
        if self.volume_skinned:
            return self.surface_first_vertices[:, self.rig.surface_first[1]]
        return skinning.deform(self.rig.lbs, self.transforms)

    @property
    def has_facet_geometry(self) -> bool:
        """Whether the shared facet geometry (areas, n . d_p, heights; 3D) is
        computed already. While it is not, a term that needs only a sum over it
        may make the sum straight from the vertices instead (the default
        overhang does), so the pass and its (P, f) arrays are never made."""
        return "_geometry_3d" in self.__dict__

    @cached_property
    def _geometry_3d(self) -> tuple[np.ndarray, ...]:
        """(areas, n . d_p, vertex heights, facet heights) of a 3D batch, one compiled pass."""
        F = np.ascontiguousarray(self.rig.surface_faces, dtype=np.int64)
        s = len(self.rig.surface_vertex_ids)
        return surface_geometry_3d(self.surface_rows, s, F, np.ascontiguousarray(self.printer.up, dtype=np.float64))

    @cached_property
    def _facet_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """Unit outward normals (P, f, d) and areas (P, f)."""
        if self.rig.dim == 3:
            F = np.ascontiguousarray(self.rig.surface_faces, dtype=np.int64)
            return facet_normals_3d(self.surface_rows, F), self._geometry_3d[0]
        V = self.surface_vertices
        F = self.rig.surface_faces
        edge = V[:, F[:, 1]] - V[:, F[:, 0]]
        # Boundary edges run counter-clockwise: outward is the edge turned right.
        scaled = np.stack([edge[..., 1], -edge[..., 0]], axis=-1)
        length = np.sqrt(np.einsum("pfi,pfi->pf", scaled, scaled))
        return scaled / np.where(length > 0, length, 1.0)[..., None], length

    @cached_property
    def facet_areas(self) -> np.ndarray:
        """(P, f) facet areas (edge lengths in 2D)."""
        if self.rig.dim == 3:
            return self._geometry_3d[0]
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
        if self.rig.dim == 3:
            if self.has_facet_geometry:
                return self._geometry_3d[2]
            # The intersection term reads only these: not the whole facet pass.
            s = len(self.rig.surface_vertex_ids)
            return surface_heights_3d(self.surface_rows, s, np.ascontiguousarray(self.printer.up, dtype=np.float64))
        h = self.surface_vertices @ self.printer.up
        return h - h.min(axis=1, keepdims=True)

    @cached_property
    def facet_heights(self) -> np.ndarray:
        """(P, f) height of each facet centroid above the plate."""
        if self.rig.dim == 3:
            return self._geometry_3d[3]
        h, F = self.vertex_heights, self.rig.surface_faces
        # Column gathers: (P, f, d) fancy indexing plus a mean is 3x slower.
        total = h[:, F[:, 0]].copy()
        for corner in range(1, F.shape[1]):
            total += h[:, F[:, corner]]
        return total / F.shape[1]

    @cached_property
    def up_dot_normals(self) -> np.ndarray:
        """(P, f) n_f . d_p."""
        if self.rig.dim == 3:
            return self._geometry_3d[1]
        return self.facet_normals @ self.printer.up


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
                from ..errors import ConfigError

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
