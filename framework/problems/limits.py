"""Distortion limits as batched constraints: c(X) <= 0 means within every limit.

A deformation that lowers the support by shrinking or squashing the part is not
a result, so distortion is bounded, not only discouraged. Each limit is one
constraint value per particle, normalised so that 0 is on the limit, negative
is inside it and positive breaks it (``value / limit - 1``):

``hausdorff``
    The largest distance between corresponding proxy-surface vertices after
    the best rigid alignment (Kabsch), over the rest bounding-box diagonal.
    For vertex correspondences this bounds the point-to-surface Hausdorff
    distance under the same alignment from above (a point of a deformed facet
    is a convex combination of its corners, and so is its counterpart on the
    rest facet).
``volume``
    |volume / rest volume - 1| (area in 2D): the sum of the volume mesh's
    signed element volumes, which is the enclosed volume of its boundary
    (the written surface is measured by the divergence theorem).
``stretch``
    The largest edge strain of the volume mesh, max over its edges of
    |l' / l - 1|: an edge along any direction of an element sees a stretch
    between that element's smallest and largest singular value, so this is
    the local stretch along the mesh's own edges.
``strain``
    A high quantile (``strain_quantile``, default 0.99) of the surface's edge
    strain |l' / l - 1|, area-weighted: what a person sees, where ``stretch``
    is one edge's maximum (and linear blend skinning always concentrates
    strain at a joint). Each edge of the surface weighs a share of its
    adjacent facets' rest areas: a triangle gives a third of its area to each
    of its three edges (in 2D a boundary segment is its own edge and gives it
    its length), so the weights sum to the surface area. The weighted
    q-quantile is the smallest edge strain s such that the edges with strain
    <= s weigh at least q of the total (q = 1: the largest strain), to within
    ``TIE_TOLERANCE`` of the total (on a grid the cumulative weight can meet q
    exactly, and the order of summation must not decide). Measured
    on the proxy surface in the optimizer's loop (a compiled selection per
    particle, :func:`framework.problems.limit_kernels.batch_strain_quantiles`) and
    on the written full-resolution surface after the run.
``inverted``
    No element turned inside out: the constraint is -min_e(vol'_e / vol_e),
    0 when the flattest element is flat.
``overlap``
    The doubly covered volume over the rest volume (the intersection energy's
    normalised value).

``check_full_resolution`` measures the same limits on the written result (the
full-resolution surface and the volume mesh), and ``step_back`` scales a
result towards the rest pose until it keeps them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Callable, Mapping

import numpy as np
from ..errors import ConfigError
from .limit_kernels import TET_EDGES, aligned_deviations, element_limits, batch_strain_quantiles, tet_limits
from ..geometry.solid import boundary_facets, simplex_volumes

#: Constraint names in the order of the columns of ``LimitSet.__call__``.
NAMES = ("hausdorff", "volume", "stretch", "strain", "inverted", "overlap")


@dataclass(frozen=True)
class Limits:
    """The largest distortion a result may have; ``None`` switches a limit off.

    Attributes
    ----------
    hausdorff : fraction of the rest bounding-box diagonal (aligned deviation)
    volume : |volume change| / rest volume
    stretch : largest edge strain |l'/l - 1| of the volume mesh
    strain : bound on the ``strain_quantile`` quantile of the surface's
        area-weighted edge strain (module docstring); off by default
    strain_quantile : q in (0, 1] of ``strain``
    inverted : forbid inverted elements
    overlap : doubly covered volume / rest volume
    """

    hausdorff: float | None = 0.05
    volume: float | None = 0.01
    stretch: float | None = 0.10
    strain: float | None = None
    strain_quantile: float = 0.99
    inverted: bool = True
    overlap: float | None = 1e-6

    def __post_init__(self):
        q = self.strain_quantile
        if isinstance(q, bool) or not isinstance(q, (int, float)) or not 0.0 < q <= 1.0:
            raise ConfigError(f"limit strain_quantile = {q!r} is outside (0, 1]", "give strain_quantile in (0, 1], e.g. 0.99 (1: the largest strain)")
        object.__setattr__(self, "strain_quantile", float(q))
        for name in ("hausdorff", "volume", "stretch", "strain", "overlap"):
            value = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ConfigError(f"limit {name} = {value!r} is not a positive number", f"give {name} a positive value, or null to switch it off")
            object.__setattr__(self, name, float(value))
        if not isinstance(self.inverted, bool):
            raise ConfigError(f"limit inverted = {self.inverted!r} is not true or false", "set inverted to true (forbid inverted elements) or false")

    @classmethod
    def none(cls) -> "Limits":
        """Every limit switched off."""
        return cls(hausdorff=None, volume=None, stretch=None, strain=None, inverted=False, overlap=None)

    @property
    def active(self) -> tuple[str, ...]:
        """Names of the limits that are on, in ``NAMES`` order."""
        return tuple(n for n in NAMES if (self.inverted if n == "inverted" else getattr(self, n) is not None))

    def bound(self, name: str) -> float:
        """The limit a measured value is compared with (0 for ``inverted``)."""
        return 0.0 if name == "inverted" else float(getattr(self, name))

    def as_dict(self) -> dict[str, float | bool | None]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


# --------------------------------------------------------------------------- geometry kernels


def aligned_deviation(rest: np.ndarray, deformed: np.ndarray) -> np.ndarray:
    """Largest corresponding-point distance after the best rigid alignment (Kabsch, no reflection).

    Parameters
    ----------
    rest : (s, d) array; deformed : (P, s, d) array of corresponding points

    Returns
    -------
    (P,) array, in the mesh's unit
    """
    rest = np.asarray(rest, dtype=float)
    V = np.ascontiguousarray(deformed, dtype=np.float64)
    return aligned_deviations(V, np.ascontiguousarray(rest - rest.mean(axis=0)))


def enclosed_volumes(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Signed enclosed volume (area in 2D) of each of P surfaces, divergence theorem.

    Parameters
    ----------
    vertices : (P, s, d) array; faces : (f, d) outward triangles (3D) or CCW edges (2D)

    Returns
    -------
    (P,) array
    """
    V = np.asarray(vertices, dtype=float)
    F = np.asarray(faces, dtype=np.int64)
    if V.shape[-1] == 3:
        a, b, c = V[:, F[:, 0]], V[:, F[:, 1]], V[:, F[:, 2]]
        return np.einsum("pfi,pfi->p", a, np.cross(b, c)) / 6.0
    a, b = V[:, F[:, 0]], V[:, F[:, 1]]
    return (a[..., 0] * b[..., 1] - b[..., 0] * a[..., 1]).sum(axis=1) / 2.0


def mesh_edges(elements: np.ndarray) -> np.ndarray:
    """(e, 2) unique edges of simplices (tetrahedra or triangles)."""
    elements = np.asarray(elements, dtype=np.int64)
    k = elements.shape[1]
    pairs = np.concatenate([elements[:, [i, j]] for i in range(k) for j in range(i + 1, k)])
    return np.unique(np.sort(pairs, axis=1), axis=0)


class ElementGauge:
    """Edge strain and element inversion of a volume mesh, precomputed once.

    Parameters
    ----------
    vertices : (n, d) rest positions; elements : (e, d+1) positively oriented simplices
    """

    def __init__(self, vertices: np.ndarray, elements: np.ndarray):
        vertices = np.asarray(vertices, dtype=float)
        self.elements = np.ascontiguousarray(elements, dtype=np.int64)
        self.edges = np.ascontiguousarray(mesh_edges(self.elements))
        self.rest_lengths = np.linalg.norm(vertices[self.edges[:, 0]] - vertices[self.edges[:, 1]], axis=1)
        self.rest_volumes = simplex_volumes(vertices, self.elements)
        # Zero-length edges and flat elements (fTetWild's rare slivers) carry no strain information.
        keep = self.rest_lengths > 1e-12 * max(self.rest_lengths.max(initial=0.0), 1e-300)
        self.edges, self.rest_lengths = self.edges[keep], self.rest_lengths[keep]
        solid = self.rest_volumes > 1e-12 * max(np.abs(self.rest_volumes).max(initial=0.0), 1e-300)
        self.elements, self.rest_volumes = self.elements[solid], self.rest_volumes[solid]

        self._inverse_squared_lengths = 1.0 / self.rest_lengths**2
        self._inverse_volumes = 1.0 / self.rest_volumes
        self._tet_edges = self._element_edge_table()

    def _element_edge_table(self) -> np.ndarray | None:
        """(e, 6) inverse squared rest lengths of each tetrahedron's edges (``TET_EDGES``
        order), looked up in the edge list; None where the edge list is not exactly
        the kept elements' edges (a triangle mesh, a dropped zero-length edge of a
        kept element, an edge only flat elements have), which then keeps the edge pass."""
        if self.elements.shape[1] != 4 or not len(self.elements) or not len(self.edges):
            return None
        width = int(max(self.edges.max(), self.elements.max())) + 1
        keys = self.edges[:, 0] * width + self.edges[:, 1]  # sorted: mesh_edges is np.unique's
        table = np.empty((len(self.elements), len(TET_EDGES)))
        covered = np.zeros(len(keys), dtype=bool)
        for k, (a, b) in enumerate(TET_EDGES):
            i, j = self.elements[:, a], self.elements[:, b]
            wanted = np.minimum(i, j) * width + np.maximum(i, j)
            at = np.minimum(np.searchsorted(keys, wanted), len(keys) - 1)
            if not np.array_equal(keys[at], wanted):
                return None
            table[:, k] = self._inverse_squared_lengths[at]
            covered[at] = True
        return np.ascontiguousarray(table) if covered.all() else None

    def __call__(self, deformed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(strain (P,), flattest volume ratio (P,)) of deformed positions (P, n, d)."""
        return self.measure(deformed)[:2]

    def measure(self, deformed: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(strain, flattest volume ratio, total element volume), each (P,)."""
        V = np.ascontiguousarray(deformed, dtype=np.float64)
        if self._tet_edges is not None and V.shape[2] == 3:
            return tet_limits(V, self.elements, self._inverse_volumes, self._tet_edges)
        return element_limits(V, self.edges, self._inverse_squared_lengths, self.elements, self._inverse_volumes)


#: The strain quantile's cumulative weight may fall short of q by this fraction of the total (rounding).
TIE_TOLERANCE = 1e-12


class SurfaceStrainGauge:
    """Area-weighted edge strain of a surface, precomputed once (module docstring, ``strain``).

    Parameters
    ----------
    vertices : (s, d) rest positions
    facets : (f, d) surface facets: triangles in 3D, boundary segments in 2D
    """

    def __init__(self, vertices: np.ndarray, facets: np.ndarray):
        vertices = np.asarray(vertices, dtype=float)
        facets = np.asarray(facets, dtype=np.int64)
        k = facets.shape[1]
        # Every facet's edges (3 per triangle, 1 per segment), each with its share of the facet's area.
        pairs = np.concatenate([facets[:, [i, j]] for i in range(k) for j in range(i + 1, k)])
        corners = vertices[facets]
        if k == 3:  # a triangle's area
            measure = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
        else:  # a segment's length
            measure = np.linalg.norm(corners[:, 1] - corners[:, 0], axis=1)
        shares = np.tile(measure / (k * (k - 1) // 2), k * (k - 1) // 2)
        edges, inverse = np.unique(np.sort(pairs, axis=1), axis=0, return_inverse=True)
        weights = np.bincount(inverse.ravel(), weights=shares, minlength=len(edges))
        lengths = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
        # Zero-length edges have no strain, and edges of zero weight (of flat facets only) count for nothing.
        keep = (lengths > 1e-12 * max(lengths.max(initial=0.0), 1e-300)) & (weights > 0)
        self.edges = np.ascontiguousarray(edges[keep])
        self.weights = np.ascontiguousarray(weights[keep])
        self.rest_lengths = lengths[keep]
        self._inverse_lengths = np.ascontiguousarray(1.0 / self.rest_lengths)
        self.total_weight = float(self.weights.sum())

    def strains(self, deformed: np.ndarray) -> np.ndarray:
        """(P, e) edge strains |l'/l - 1| of deformed positions (P, n >= s, d)."""
        V = np.asarray(deformed, dtype=float)
        return np.abs(np.linalg.norm(V[:, self.edges[:, 0]] - V[:, self.edges[:, 1]], axis=2) * self._inverse_lengths - 1.0)

    def quantile(self, deformed: np.ndarray, q: float) -> np.ndarray:
        """(P,) the weighted q-quantile of the edge strains of deformed positions (P, n >= s, d)."""
        V = np.ascontiguousarray(deformed, dtype=np.float64)
        if not len(self.edges):
            return np.zeros(len(V))
        # TIE_TOLERANCE: on a grid the weights are exact multiples of each other and the
        # cumulative weight can meet q exactly; the order of summation must not decide then.
        target = (float(q) - TIE_TOLERANCE) * self.total_weight
        return batch_strain_quantiles(V, self.edges, self._inverse_lengths, self.weights, target)


#: Facets of the written surface whose strain the optimiser's loop measures: all of
#: them up to this many, else this many drawn at random once (a fixed seed). On the
#: bunny's pose (69k facets, 200 shapes a batch) 2,000 cost 15 ms a batch and their
#: p99 is within 2.8 % of the whole surface's (median; 8.3 % at most over 20 random
#: shapes), 4,000 cost 34 ms for 2.5 % (6.4 %); the written surface is measured
#: exactly after the run and stepped back, so the sample only steers the search.
LOOP_STRAIN_FACETS = 2000


class WrittenStrainSample:
    """The strain quantile of the written surface, measured in the optimiser's loop.

    The limit is on the written surface, so the loop measures that surface: its
    facets (or, past ``max_facets``, a fixed random sample of them, each with its
    own area) skinned from their own rows of the written surface's LBS matrix. The
    proxy surface's edges are longer and average a joint's strain over their
    length, so its quantile understates the written one: on the built-in figure
    re-posed through a skeleton the proxy's p99 was 0.199 where the written
    surface's was 0.273, and the step back then undid a third of the pose.

    Parameters
    ----------
    output : OutputSurface (``vertices``, ``faces``, ``lbs``)
    max_facets : the sample's size
    seed : of the sample
    """

    def __init__(self, output, max_facets: int = LOOP_STRAIN_FACETS, seed: int = 0):
        facets = surface_facets(output.faces, output.vertices.shape[1])
        self.exact = len(facets) <= max_facets
        if not self.exact:
            pick = np.random.default_rng(seed).choice(len(facets), size=max_facets, replace=False)
            facets = facets[np.sort(pick)]
        used, local = np.unique(facets, return_inverse=True)
        self.gauge = SurfaceStrainGauge(output.vertices[used], local.reshape(facets.shape))
        self.lbs = np.ascontiguousarray(output.lbs[used])

    def quantile(self, batch, q: float) -> np.ndarray:
        """(P,) the q-quantile of the sampled written facets' edge strain for a DeformationBatch."""
        from ..rigging import skinning

        return self.gauge.quantile(skinning.deform(self.lbs, batch.transforms), q)


def surface_facets(faces: np.ndarray, dim: int) -> np.ndarray:
    """The surface of a written mesh: its triangles in 3D, the boundary segments of its planar triangles in 2D."""
    faces = np.asarray(faces, dtype=np.int64)
    return faces if dim == 3 else boundary_facets(faces)


# --------------------------------------------------------------------------- batched constraints


class LimitSet:
    """The active limits of one rig as batched constraints.

    Parameters
    ----------
    context : EnergyContext
    limits : Limits
    overlap : callable ``batch -> (P,)`` doubly covered fraction, required when
        ``limits.overlap`` is on (the problem builder passes the objective's own
        intersection term, so a batch is ray-cast once for both)

    Calling it on a DeformationBatch returns (P, c) normalised constraint values
    (0 on the limit, > 0 breaks it), one column per ``names`` entry.
    """

    def __init__(self, context, limits: Limits, overlap: Callable | None = None, output=None):
        self.limits = limits
        self.names = limits.active
        rig = context.rig
        solid = rig.solid
        self.rest_surface = np.asarray(rig.rest_surface, dtype=float)
        self.surface_faces = rig.surface_faces
        self.diagonal = float(solid.diagonal)
        self._rest_centred = np.ascontiguousarray(self.rest_surface - self.rest_surface.mean(axis=0))
        # The volume of a tet mesh is its elements' sum (= the boundary's enclosed
        # volume), which the element pass computes anyway.
        self.reads_volume = bool({"volume", "stretch", "inverted"} & set(self.names))
        self.gauge = ElementGauge(solid.vertices, solid.elements) if self.reads_volume else None
        # The same gauge over the batch's surface-first vertex order
        # (DeformationBatch.surface_first_vertices), so a batch skins each vertex once.
        self._surface_first_gauge = None
        if self.gauge is not None:
            order, position = rig.surface_first
            self._surface_first_gauge = ElementGauge(solid.vertices[order], position[np.asarray(solid.elements)])
        self.rest_volume = float(self.gauge.rest_volumes.sum()) if self.gauge is not None else float(solid.volume)
        if ("volume" in self.names) and not abs(self.rest_volume) > 0:
            raise ConfigError("the solid encloses no volume, so its volume change has no meaning", "switch the volume limit off (limits.volume=null)")
        if "overlap" in self.names and overlap is None:
            raise ValueError("the overlap limit needs an overlap measure")
        self.overlap = overlap
        # The strain quantile: of the written surface (``output``, an OutputSurface) when
        # given, as measure_result measures it; else of the proxy surface.
        self.surface_strain = None
        self.written_strain_sample = None
        if "strain" in self.names:
            if output is not None:
                self.written_strain_sample = WrittenStrainSample(output)
            else:
                self.surface_strain = SurfaceStrainGauge(self.rest_surface, self.surface_faces)
        self._written_strain: tuple | None = None
        # An input that already overlaps itself keeps its rest pose feasible: the
        # limit bounds the overlap the deformation adds.
        self.rest_overlap = 0.0
        if "overlap" in self.names:
            from .energy import DeformationBatch

            self.rest_overlap = float(np.asarray(overlap(DeformationBatch(context, np.zeros((1, rig.num_parameters)))))[0])

    def measure(self, batch) -> dict[str, np.ndarray]:
        """Raw (P,) values of every active limit: deviation/diagonal, |dV|/V, strain,
        -(flattest volume ratio), overlap fraction."""
        out: dict[str, np.ndarray] = {}
        if "hausdorff" in self.names:
            out["hausdorff"] = aligned_deviations(batch.surface_rows, self._rest_centred) / self.diagonal
        if self.gauge is not None:
            if batch.volume_skinned:
                strain, flattest, volume = self._surface_first_gauge.measure(batch.surface_first_vertices)
            else:
                strain, flattest, volume = self.gauge.measure(batch.volume_vertices)
            out["volume"] = np.abs(volume / self.rest_volume - 1.0)
            if "stretch" in self.names:
                out["stretch"] = strain
            if "inverted" in self.names:
                out["inverted"] = -flattest
        if self.written_strain_sample is not None:
            out["strain"] = self.written_strain_sample.quantile(batch, self.limits.strain_quantile)
        elif self.surface_strain is not None:
            out["strain"] = self.surface_strain.quantile(batch.surface_rows, self.limits.strain_quantile)
        if "overlap" in self.names:
            out["overlap"] = np.asarray(self.overlap(batch), dtype=float)
        return {n: out[n] for n in self.names}

    def normalise(self, measured: Mapping[str, np.ndarray]) -> np.ndarray:
        """(P, c) constraint values from raw measurements: value / limit - 1 (value itself for ``inverted``)."""
        columns = []
        for name in self.names:
            value = np.asarray(measured[name], dtype=float)
            if name == "inverted":
                columns.append(value)
            elif name == "overlap":
                columns.append((value - self.rest_overlap) / self.limits.bound(name) - 1.0)
            else:
                columns.append(value / self.limits.bound(name) - 1.0)
        if not columns:
            return np.zeros((len(next(iter(measured.values()), ())), 0))
        return np.stack(columns, axis=1)

    def __call__(self, batch) -> np.ndarray:
        values = self.normalise(self.measure(batch))
        return values.reshape(len(batch), len(self.names))

    def written_strain_gauge(self, output) -> SurfaceStrainGauge:
        """The :class:`SurfaceStrainGauge` of the written surface ``output`` (an
        OutputSurface), made once: step_back measures it some twenty times."""
        if self._written_strain is None or self._written_strain[0] is not output:
            facets = surface_facets(output.faces, output.vertices.shape[1])
            self._written_strain = (output, SurfaceStrainGauge(output.vertices, facets))
        return self._written_strain[1]


# --------------------------------------------------------------------------- the written result


def describe(values: Mapping[str, Mapping[str, float]], strain_quantile: float = 0.99) -> str:
    """Which distortion a result was held to, and where it came out, in words.

    ``values`` maps each active limit to ``{"limit": bound, "value": measured}`` (as
    result.json's ``limits.values``), e.g. ``p99 surface strain <= 20% (19.9%),
    volume change <= 1% (0.97%), no inverted element, no added overlap``.
    """
    labels = {
        "hausdorff": "aligned deviation",
        "volume": "volume change",
        "stretch": "largest edge stretch",
        "strain": f"p{100 * strain_quantile:g} surface strain",
    }
    parts = []
    for name, entry in values.items():
        if name == "inverted":
            parts.append("no inverted element")
        elif name == "overlap":
            parts.append("no added overlap")
        else:
            parts.append(f"{labels.get(name, name)} <= {100 * entry['limit']:.3g}% ({100 * entry['value']:.3g}%)")
    return ", ".join(parts) if parts else "no distortion limit"




def measure_result(problem, x: np.ndarray) -> dict[str, float]:
    """Every active limit measured on what is written: the full-resolution surface
    (aligned deviation, volume, strain quantile) and the volume mesh (stretch,
    inversion, overlap).

    The deviation is the largest corresponding-vertex distance after Kabsch over
    all output vertices, an upper bound of the point-to-surface Hausdorff
    distance after the same alignment. Returns raw values (as ``LimitSet.measure``).
    """
    limit_set: LimitSet = problem.limits
    x = np.asarray(x, dtype=float)
    rest_V, faces = problem.rest()
    deformed_V, _ = problem.deform(x)
    used = np.unique(faces)
    out: dict[str, float] = {}
    names = limit_set.names
    if "hausdorff" in names:
        diagonal = float(np.linalg.norm(np.ptp(rest_V[used], axis=0)))
        out["hausdorff"] = float(aligned_deviation(rest_V[used], deformed_V[used][None])[0]) / diagonal
    if "volume" in names:
        rest_volume = _surface_volume(rest_V, faces)
        if rest_volume != 0.0:
            out["volume"] = abs(_surface_volume(deformed_V, faces) / rest_volume - 1.0)
        else:
            # An open written surface (a sheet that fTetWild closed) encloses nothing:
            # measure the volume mesh, which is closed by construction, instead.
            elements = problem.rig.solid.elements
            rest_solid = float(simplex_volumes(problem.rig.solid.vertices, elements).sum())
            out["volume"] = abs(float(simplex_volumes(problem.deform_volume(x), elements).sum()) / rest_solid - 1.0)
    if limit_set.gauge is not None:
        strain, flattest = limit_set.gauge(problem.deform_volume(x)[None])
        if "stretch" in names:
            out["stretch"] = float(strain[0])
        if "inverted" in names:
            out["inverted"] = float(-flattest[0])
    if "strain" in names:
        gauge = limit_set.written_strain_gauge(problem.output)
        out["strain"] = float(gauge.quantile(deformed_V[None], limit_set.limits.strain_quantile)[0])
    if "overlap" in names:
        out["overlap"] = float(np.asarray(limit_set.overlap(problem.batch(x[None])))[0])
    return out


def _surface_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Enclosed volume of a 3D surface; area of a planar triangle mesh in 2D."""
    if vertices.shape[1] == 2:
        return float(simplex_volumes(vertices, faces).sum())
    return float(enclosed_volumes(vertices[None], faces)[0])


def within(limit_set: LimitSet, measured: Mapping[str, float], slack: float = 0.0) -> bool:
    """Whether raw measurements keep every active limit."""
    values = limit_set.normalise({k: np.atleast_1d(v) for k, v in measured.items()})[0]
    return bool(np.all(values <= slack))


@dataclass(frozen=True)
class StepBack:
    """What :func:`step_back` did: the scale ``t`` of the result kept (1 = as found),
    the point ``t x``, and the limits measured on it."""

    t: float
    x: np.ndarray
    measured: dict[str, float]
    measured_found: dict[str, float]

    @property
    def stepped(self) -> bool:
        return self.t < 1.0


def step_back(problem, x: np.ndarray, *, iterations: int = 20) -> StepBack:
    """The largest t in [0, 1] (by bisection) whose ``t x`` keeps every limit
    on the written result.

    The optimizer keeps the limits on the proxy; the full-resolution surface
    follows it closely but not exactly, so a result on the edge of a limit may
    break it there. The rest pose (t = 0) keeps every limit by construction.
    """
    x = np.asarray(x, dtype=float)
    found = measure_result(problem, x)
    if problem.limits is None or not problem.limits.names or within(problem.limits, found):
        return StepBack(1.0, x, found, found)
    low, high = 0.0, 1.0
    best = measure_result(problem, 0.0 * x)
    for _ in range(iterations):
        t = 0.5 * (low + high)
        measured = measure_result(problem, t * x)
        if within(problem.limits, measured):
            low, best = t, measured
        else:
            high = t
    return StepBack(low, low * x, best, found)
