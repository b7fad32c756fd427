"""The orientation search: an optimizer over the rigid turns of a shape, counted and stopped like every other.

The orientation baseline (what Tweaker-style tools do) turns the whole shape
rigidly and deforms nothing. Its search is an :class:`~optimizers.optimizer.Optimizer`
over the parameters ``x = [t, angles]`` of a one-handle rig (see
:func:`framework.rigging.orientation.rigid_rig`): every evaluation goes through the
shared :class:`~optimizers.run.Run`, so it is counted, limited by the same
:class:`~optimizers.termination.Termination` and reported in the same
:class:`~optimizers.result.OptimizeResult` as a PSO or nlopt run. The
translation never matters (the plate follows the lowest point), so its bounds
are 0.

Search (deterministic for a given seed):

1. candidates, evaluated as batches (one iteration each): the current
   orientation; every orientation that lays a convex-hull facet flat on the
   plate (the largest ``hull_candidates`` of them by area, coplanar hull
   triangles merged) -- the only orientations where a facet is supported by
   the plate, which an overhang energy rewards discontinuously, so no local
   method would find them; and ``samples`` directions of a Fibonacci sphere
   (an even fan of angles in 2D), turned by a random rotation drawn from the seed;
2. local refinement of the best ``refine`` candidates by nlopt's LN_BOBYQA
   over the two tilts about horizontal axes (the spin about the print
   direction changes no overhang energy: it depends only on n.d_p and
   heights along d_p); one iteration per evaluation, as in the nlopt adapter.

The result's ``x`` is the best point evaluated; :func:`search_orientation`
turns it into a :class:`~framework.rigging.orientation.OrientationResult`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from supportless.framework.rigging import skinning
from supportless.framework.problems.energy import DeformationBatch, EnergyContext, Printer
from supportless.framework.geometry.frames import axis_angle, plane_basis
from supportless.framework.rigging.orientation import (
    OrientationResult,
    fibonacci_sphere,
    rigid_rig,
    rotation_to_angles,
    rotations_taking,
)

from .archive import Archive
from .optimizer import Optimizer
from .options import build_options
from .result import IterationInfo
from .run import Run
from .termination import Status, Termination

__all__ = [
    "OrientationOptions", "OrientationSearch", "OrientationState", "best_orientation", "distinct_orientations",
    "orientation_at", "search_orientation", "rigid_bounds",
]

#: Orientations the search keeps for a final judge (the archive), and the least
#: angle between the shape directions two of them turn up for them to differ.
KEPT_ORIENTATIONS = 32
DISTINCT_DEGREES = 10.0


@dataclass(frozen=True)
class OrientationOptions:
    """How hard the orientation search looks.

    samples : Fibonacci-sphere directions (angles in 2D) of the global sampling
    hull_candidates : largest convex-hull facets tried flat on the plate
    refine : how many of the best candidates are refined locally
    refine_evaluations : BOBYQA budget per refined candidate
    batch_size : candidates per batch (None: about 2 million vertex positions per batch)
    """

    samples: int = 256
    hull_candidates: int = 64
    refine: int = 4
    refine_evaluations: int = 60
    batch_size: int | None = None

    def max_evaluations(self) -> int:
        """An upper bound on the evaluations the search makes when nothing stops it earlier."""
        return 1 + self.hull_candidates + self.samples + self.refine * self.refine_evaluations


@dataclass(frozen=True)
class OrientationState:
    """What the search knows after an iteration: the energy of the shape as given (candidate 0)."""

    start_value: float


def rigid_bounds(dim: int) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) of a one-handle rig's x = [t, angles]: no translation, every angle in [-pi, pi]."""
    per = skinning.dofs_per_handle(dim)
    lower, upper = np.zeros(per), np.zeros(per)
    lower[dim:], upper[dim:] = -np.pi, np.pi
    return lower, upper


class OrientationSearch(Optimizer):
    """The orientation search over x = [t, angles] of a one-handle rig (module docstring).

    Parameters
    ----------
    surface : (n, d) array
        The surface vertices relative to the handle (the centre of rotation):
        the convex-hull candidates come from it.
    up : (d,) unit print direction
    **options : see :class:`OrientationOptions`
    """

    registry_name = "orientation"
    batched = True
    supports_resume = False
    is_global = True
    deterministic = False

    def __init__(self, surface: np.ndarray, up: np.ndarray, **options: Any):
        self.options: OrientationOptions = build_options(OrientationOptions, self.registry_name, options)
        self.surface = np.asarray(surface, dtype=float)
        self.up = np.asarray(up, dtype=float)
        self.dim = self.surface.shape[1]

    def _angles(self, R: np.ndarray) -> np.ndarray:
        """(k, d, d) rotations -> (k, d + r) parameters x = [0, angles]."""
        X = np.zeros((len(R), skinning.dofs_per_handle(self.dim)))
        X[:, self.dim:] = rotation_to_angles(R)
        return X

    def _candidates(self, rng: np.random.Generator) -> np.ndarray:
        """(k, d, d): the shape as given, the hull facets laid flat, the turned sampling lattice."""
        o, dim, up = self.options, self.dim, self.up
        identity = np.eye(dim)[None]
        hull = _hull_down_directions(self.surface, o.hull_candidates)
        if dim == 3:
            from scipy.spatial.transform import Rotation

            turn = Rotation.random(random_state=rng).as_matrix()
            sampled = rotations_taking(fibonacci_sphere(o.samples) @ turn.T, up) if o.samples > 0 else np.zeros((0, 3, 3))
            snapped = rotations_taking(-hull, up) if len(hull) else np.zeros((0, 3, 3))
        else:
            phase = rng.uniform(0.0, 2 * np.pi / max(o.samples, 1))
            sampled = skinning.rotation_matrices((phase + 2 * np.pi * np.arange(o.samples) / max(o.samples, 1))[:, None], 2)
            # Turn the outward hull normal n onto -up: angle(-up) - angle(n).
            theta = np.arctan2(-up[1], -up[0]) - np.arctan2(hull[:, 1], hull[:, 0])
            snapped = skinning.rotation_matrices(theta[:, None], 2) if len(hull) else np.zeros((0, 2, 2))
        return np.concatenate([identity, snapped, sampled])

    def _search(self, run: Run, state: Any) -> tuple[Status, str]:
        o = self.options
        rng = np.random.default_rng(run.seed)
        candidates = self._candidates(rng)
        chunk = o.batch_size or max(1, 2_000_000 // max(len(self.surface), 1))
        X = self._angles(candidates)
        values = []
        start = None
        for s in range(0, len(X), chunk):
            batch = run.evaluate(X[s : s + chunk])
            values.append(batch)
            start = float(batch[0]) if start is None else start
            finite = batch[np.isfinite(batch)]
            run.end_iteration(OrientationState(start), float(finite.mean()) if finite.size else math.inf)
        values = np.concatenate(values)
        order = np.argsort(values, kind="stable")
        if o.refine > 0 and o.refine_evaluations > 0:
            for index in order[: o.refine]:
                self._refine(run, candidates[index], OrientationState(start))
        refined = min(o.refine, len(candidates)) if o.refine_evaluations > 0 else 0
        return Status.CONVERGED, f"searched {len(candidates)} orientations, refined the best {refined}"

    def _refine(self, run: Run, R0: np.ndarray, state: OrientationState) -> None:
        """BOBYQA over the tilts of ``R0``; the Run keeps the best point it evaluates."""
        import nlopt

        dim = self.dim
        tilt_axes = plane_basis(self.up) if dim == 3 else None
        n_params = 1 if dim == 2 else 2
        stopped: list[BaseException] = []

        def objective(params, grad) -> float:
            if stopped:
                return math.inf
            try:
                if dim == 2:
                    R = skinning.rotation_matrices(np.asarray(params)[None, :], 2)[0] @ R0
                else:
                    R = axis_angle(tilt_axes[0], params[0]) @ axis_angle(tilt_axes[1], params[1]) @ R0
                value = float(run.evaluate(self._angles(R[None]))[0])
                run.end_iteration(state, value)
                return value
            except BaseException as exc:  # StopRun, the budget, Ctrl-C: handed to the driver
                stopped.append(exc)
                optimizer.force_stop()
                return math.inf

        optimizer = nlopt.opt(nlopt.LN_BOBYQA, n_params)
        optimizer.set_lower_bounds(np.full(n_params, -np.pi / 2))
        optimizer.set_upper_bounds(np.full(n_params, np.pi / 2))
        optimizer.set_initial_step(np.radians(10.0))
        optimizer.set_maxeval(self.options.refine_evaluations)
        optimizer.set_xtol_abs(1e-6)
        optimizer.set_min_objective(objective)
        try:
            optimizer.optimize(np.zeros(n_params))
        except (nlopt.RoundoffLimited, nlopt.ForcedStop, ValueError):  # the Run keeps the best point seen
            pass
        if stopped:
            raise stopped[0]


def search_orientation(
    vertices: np.ndarray,
    faces: np.ndarray,
    printer: Printer,
    *,
    energy: str | None = None,
    energy_params: Mapping[str, Any] | None = None,
    energy_factory: Callable[[EnergyContext], Callable[[DeformationBatch], np.ndarray]] | None = None,
    elements: np.ndarray | None = None,
    seed: int = 0,
    termination: Termination | None = None,
    callbacks: Iterable[Callable[[IterationInfo], Any]] = (),
    **options: Any,
) -> tuple[OrientationResult, Any]:
    """Best rigid orientation of a shape for one energy term.

    Parameters
    ----------
    vertices : (n, d) rest vertices, d = 3 or 2
    faces : (f, d) outward surface facets (triangles, or CCW edges in 2D)
    printer : print direction and alpha_max
    energy, energy_params : the registered energy to minimise and its parameters
    energy_factory : or build the term from the context (for experiments with other terms)
    elements : (e, d+1) volume elements over ``vertices``, optional (see :func:`rigid_rig`)
    seed : seeds the random turn of the sampling lattice
    termination : limits of the search (default: :meth:`OrientationOptions.max_evaluations`,
        which never cuts it short)
    callbacks : per-iteration callbacks, as for any optimizer
    **options : :class:`OrientationOptions` (samples, hull_candidates, refine, ...)

    Returns
    -------
    (OrientationResult, OptimizeResult)
        The orientation, and the search's own result (evaluations, seconds, status).

    Examples
    --------
    On a prepared rig's own volume mesh, then "orient, then deform"::

        solid = rig.solid
        found, _ = search_orientation(solid.vertices, solid.boundary, printer, energy="overhang",
                                      energy_params={"variant": "area"}, elements=solid.elements)
        oriented = rotate_rig(rig, found)   # optimise the deformation on this one

    :func:`best_orientation` returns only the first.
    """
    if (energy is None) == (energy_factory is None):
        from supportless.framework.errors import ConfigError

        raise ConfigError("the orientation search needs one energy term", "pass energy=NAME (a registered term) or energy_factory=")
    rig = rigid_rig(vertices, faces, elements)
    dim = rig.dim
    printer = printer.for_dim(dim)
    context = EnergyContext(rig, printer)
    if energy_factory is not None:
        term = energy_factory(context)
    else:
        from supportless.framework.registry import ENERGIES

        term = ENERGIES.create(energy, context, **dict(energy_params or {}))
    center = rig.handles.centroids[0]
    search = OrientationSearch(rig.rest_surface - center, printer.up, **options)
    if termination is None:
        termination = Termination(max_evaluations=search.options.max_evaluations())

    def objective(X: np.ndarray) -> np.ndarray:
        return np.asarray(term(DeformationBatch(context, X)), dtype=float)

    lower, upper = rigid_bounds(dim)
    # The best distinct orientations, for a final judge (distinct_orientations).
    archive = Archive(lower, upper, size=KEPT_ORIENTATIONS, radius=1e-3)
    result = search.minimize(objective, lower, upper, termination=termination, seed=seed, callbacks=callbacks, archive=archive)
    state = result.state
    before = state.start_value if state is not None else math.nan
    return orientation_at(result.x, float(result.fun), center, before, int(result.nfev)), result


def orientation_at(x: np.ndarray, energy: float, center: np.ndarray, energy_before: float, evaluations: int) -> OrientationResult:
    """The :class:`OrientationResult` of the one-handle rig's parameters ``x = [0, angles]``."""
    x = np.asarray(x, dtype=float).copy()
    dim = len(center)
    angles = x[dim:].copy()
    return OrientationResult(
        rotation=skinning.rotation_matrices(angles, dim),
        angles=angles,
        center=np.asarray(center, dtype=float).copy(),
        energy_before=energy_before,
        energy_after=float(energy),
        evaluations=evaluations,
        parameters=x,
    )


def distinct_orientations(result: Any, up: np.ndarray, count: int, min_degrees: float = DISTINCT_DEGREES) -> list[tuple[np.ndarray, float]]:
    """The ``count`` best orientations of a search's result that differ, best first: (x, energy) pairs.

    Two orientations are one when the shape directions they turn up (R^T d_p)
    are within ``min_degrees``: a spin about the print direction changes
    neither the energy nor the slicer's support. The search's best point comes
    first; the rest come from its archive.
    """
    up = np.asarray(up, dtype=float)
    dim = up.size
    pool = [(np.asarray(result.x, dtype=float), float(result.fun))]
    archive = getattr(result, "archive", None)
    if archive is not None:
        pool += [(np.asarray(x, dtype=float), float(v)) for x, v in zip(archive.points, archive.values)]
    cos_min = math.cos(math.radians(min_degrees))
    kept: list[tuple[np.ndarray, float]] = []
    directions: list[np.ndarray] = []
    for x, value in pool:
        if len(kept) >= count:
            break
        if not math.isfinite(value):
            continue
        turned_up = skinning.rotation_matrices(x[None, dim:], dim)[0].T @ up
        if any(float(turned_up @ d) > cos_min for d in directions):
            continue
        kept.append((x, value))
        directions.append(turned_up)
    return kept


def best_orientation(vertices: np.ndarray, faces: np.ndarray, printer: Printer, **kwargs: Any) -> OrientationResult:
    """The :class:`OrientationResult` of :func:`search_orientation` (same parameters)."""
    return search_orientation(vertices, faces, printer, **kwargs)[0]


def _hull_down_directions(vertices: np.ndarray, count: int) -> np.ndarray:
    """Outward normals of the largest convex-hull facets (coplanar ones merged), (k, d).

    Laying hull facet f on the plate means turning its normal to -d_p.
    """
    if count <= 0:
        return np.zeros((0, vertices.shape[1]))
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(vertices)
    except (QhullError, ValueError):  # flat or degenerate point sets have no hull facets
        return np.zeros((0, vertices.shape[1]))
    normals = hull.equations[:, :-1]
    corners = vertices[hull.simplices]
    if vertices.shape[1] == 3:
        areas = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    else:
        areas = np.linalg.norm(corners[:, 1] - corners[:, 0], axis=1)
    # Coplanar hull triangles share (up to round-off) one plane: merge by plane.
    # A convex polytope has one facet per outward normal, so grouping by normal suffices.
    _, group = np.unique(np.round(normals, 6), axis=0, return_inverse=True)
    group = group.ravel()
    total = np.bincount(group, weights=areas)
    best = np.argsort(-total)[:count]
    representative = np.array([np.flatnonzero(group == g)[np.argmax(areas[group == g])] for g in best])
    return normals[representative]

