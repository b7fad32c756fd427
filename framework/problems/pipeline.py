"""mesh -> solid -> handles -> weights -> rig -> problem, with the disk cache.

This is the one place that strings the geometry stages together; the Hydra
app, the benchmarks and the tests all build problems through it.
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping

import numpy as np

from ..rigging import skinning, small_parts
from ..plumbing.cache import Cache, digest
from .energy import EnergyContext, Printer, WeightedSum
from ..errors import ConfigError, HandleError
from ..rigging.handles import Handles, farthest_point_handles, read_handles
from .limits import Limits, LimitSet
from .problem import OutputSurface, Problem
from ..registry import ENERGIES
from ..rigging.rig import Rig
from ..geometry.solid import Solid
from ..rigging.volume import VolumeOptions, check_element_limit, estimated_elements, interpolate_weights, solid_from_elements, tetrahedralize
from ..rigging.weights import bbw_weights, connected_parts

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class HandleSpec:
    """Where handles come from.

    source : "auto" (farthest-point sampling inside the solid), "skeleton"
        (about ``count`` bones along the solid's curve skeleton,
        framework/rigging/skeleton.py), "default" (the built-in shape's own set; "auto"
        for files), or a .json/.tgf path.
    count : number of automatic handles (bones for "skeleton").
    """

    source: str = "default"
    count: int = 10


@dataclass(frozen=True)
class TermSpec:
    """One energy term: its registered name, weight and parameters."""

    name: str
    weight: float = 1.0
    params: Mapping[str, Any] = field(default_factory=dict)


#: The Hydra app's default energy (experiments/conf/energy/default.yaml).
DEFAULT_TERMS = (
    TermSpec("arap", 4.0),
    TermSpec("overhang", 1.0, {"variant": "prism", "margin": 10.0}),
    TermSpec("intersection", 10.0),
)


@dataclass(frozen=True, eq=False)
class Prepared:
    """Everything upstream of the energies, for one mesh and handle set."""

    name: str
    rig: Rig
    output: OutputSurface
    notices: tuple[str, ...]
    #: Wall seconds of each stage of :func:`prepare` (load, volume mesh, small parts,
    #: handles, weights), cache reads included: what the benchmarks report.
    seconds: Mapping[str, float] = field(default_factory=dict)
    #: What a replay needs (experiments.replay): the volume mesh as meshed (before
    #: small parts are taken out), the handles as chosen, in the input's frame.
    inputs: "RunInputs | None" = None


@dataclass(frozen=True, eq=False)
class RunInputs:
    """The volume mesh and handles a prepared shape was built from, with their digests.

    fTetWild returns a different volume mesh on every call (fTetWild issue 72),
    so a run is repeatable only from the volume mesh it used: the app writes
    these into the run folder and ``volume.path=`` reads them back.
    """

    volume_vertices: np.ndarray
    volume_elements: np.ndarray
    handles: Handles
    #: Where the volume mesh came from: "fTetWild" (or its cache), "built-in grid",
    #: "input" (a 2D or tet mesh is its own), "file <path>" or "sweep <dir>".
    volume_source: str

    def digests(self) -> dict[str, str]:
        """The digests result.json records: equal digests, equal arrays."""
        return {
            "volume_mesh": digest(self.volume_vertices, self.volume_elements),
            "handles": digest(self.handles.starts, self.handles.ends),
        }


def load_input(spec: str, cache: Cache | None = None):
    """(InputMesh, default Handles or None, built-in shape name or None) for a
    path or ``builtin:NAME[2d]``; a file's parsed arrays come from ``cache`` when it has them."""
    from ..meshes.mesh import load_mesh, parse_builtin_spec

    builtin = parse_builtin_spec(spec)
    if builtin is not None:
        from ..meshes.shapes import builtin_shape

        name, dim = builtin
        shape = builtin_shape(name, dim=dim)
        defaults = Handles(np.asarray(shape.handle_starts, float), np.asarray(shape.handle_ends, float))
        return shape.mesh, defaults, name
    return load_mesh(spec, cache=cache), None, None


def build_solid(
    mesh, volume: VolumeOptions, cache: Cache, *, builtin: str | None = None,
    given: "tuple[np.ndarray, np.ndarray] | None" = None, shared: Cache | None = None,
) -> tuple[Solid, str]:
    """The volume mesh for an input mesh, from the cache when possible;
    ``builtin`` names the built-in shape the mesh was generated as.

    ``given`` (vertices, elements) is used instead of meshing (a replay);
    ``shared`` is a store that every job of a sweep reads first (a volume mesh
    is made once per sweep, by whichever job asks first, and the others wait
    for it), so that all jobs see the same draw even with separate caches.
    """
    import pytetwild

    if given is not None:
        vertices, elements = given
        check_element_limit(len(elements), volume, f"the volume mesh given for {mesh.name}")
        return solid_from_elements(vertices, elements), digest("tetwild-mesh", vertices, elements)
    if mesh.dim == 2:
        check_element_limit(len(mesh.faces), volume, f"the 2D mesh {mesh.name}")
        return solid_from_elements(mesh.vertices, mesh.faces), digest("2d", mesh.vertices, mesh.faces)
    if mesh.tets is not None:
        check_element_limit(len(mesh.tets), volume, f"the volume mesh {mesh.name}")
        return solid_from_elements(mesh.vertices, mesh.tets), digest("tets", mesh.vertices, mesh.tets)
    if builtin is not None:
        # Built-in shapes are grids: their structured tet mesh is exact,
        # instant and the same on every run, unlike fTetWild's.
        from ..meshes.shapes import builtin_volume

        # Estimated first: the grid itself would not fit in memory at a tiny edge length.
        estimate = estimated_elements(mesh.vertices, mesh.faces, volume.edge_length)
        check_element_limit(estimate, volume, f"at VolumeOptions.edge_length = {volume.edge_length:g} the built-in shape {mesh.name} (estimated)")
        vertices, tets = builtin_volume(builtin, cell=volume.edge_length * mesh.diagonal)
        check_element_limit(len(tets), volume, f"the built-in shape {mesh.name}")
        return solid_from_elements(vertices, tets), digest("builtin-grid", vertices, tets)
    # The limit does not change the result, so it is not part of the key.
    options = {k: v for k, v in asdict(volume).items() if k != "max_elements"}
    key = digest(
        "tetwild",
        mesh.vertices,
        mesh.faces,
        options,
        getattr(pytetwild, "__version__", "0.2"),
    )

    def compute():
        log.info("tetrahedralizing %d facets (fTetWild; cached afterwards)", len(mesh.faces))
        solid = tetrahedralize(mesh.vertices, mesh.faces, volume)
        log.info("volume mesh: %d vertices, %d tetrahedra", len(solid.vertices), len(solid.elements))
        return {"vertices": solid.vertices, "elements": solid.elements}

    if shared is not None:
        arrays = shared.get_or_compute("solid", key, lambda: cache.get_or_compute("solid", key, compute))
    else:
        arrays = cache.get_or_compute("solid", key, compute)
    # Keyed downstream by what fTetWild returned, not by what it was given: a
    # lost or corrupt entry is recomputed into another mesh (fTetWild differs
    # run to run), and weights cached for the old one must not be reused.
    return solid_from_elements(arrays["vertices"], arrays["elements"]), digest("tetwild-mesh", arrays["vertices"], arrays["elements"])


#: Handle sources placed by the code (not read from a file or a built-in's own set).
AUTOMATIC_SOURCES = ("auto", "skeleton")


def choose_handles(
    spec: HandleSpec, solid: Solid, defaults: Handles | None, cache: Cache | None = None, solid_key: str = "",
    surface: "tuple[np.ndarray, np.ndarray, float] | None" = None,
) -> Handles:
    """Handles as the spec says, validated against the solid's dimension.

    A skeleton of a surface that fTetWild meshed (``surface``: its vertices,
    faces and the volume mesh's target edge length) is made from that surface,
    so it is the same whatever volume mesh fTetWild returns, then fitted to
    ``solid`` (:func:`framework.rigging.skeleton.repaired_for`: the same handles unless
    a bone lost its vertices); any other solid's skeleton (a built-in's grid,
    a tet mesh: the same on every run) is made from the solid, cached under
    ``solid_key``."""
    if spec.source == "default" and defaults is not None:
        return defaults
    if spec.source == "skeleton":
        cache = cache if cache is not None else Cache(enabled=False)
        if surface is not None:
            return _surface_skeleton(solid, spec.count, cache, *surface)
        return _cached_skeleton(solid, spec.count, cache, solid_key)
    if spec.source in ("auto", "default"):
        if spec.count < 1:
            raise HandleError(f"HandleSpec.count = {spec.count} is below 1", "ask for at least one handle")
        interior = np.ones(len(solid.vertices), dtype=bool)
        interior[np.unique(solid.boundary)] = False
        parts, count = connected_parts(solid)
        return farthest_point_handles(solid.vertices, spec.count, prefer=interior, parts=parts if count > 1 else None)
    return read_handles(spec.source, solid.dim)


def _cached_skeleton(solid: Solid, count: int, cache: Cache, solid_key: str) -> Handles:
    from importlib.metadata import version

    from ..rigging.skeleton import SKELETON_VERSION, skeleton_handles

    if count < 1:
        raise HandleError(f"HandleSpec.count = {count} is below 1", "ask for at least one bone")
    key = digest("skeleton", solid_key or digest(solid.vertices, solid.elements), int(count), SKELETON_VERSION, version("pygel3d"))

    def compute():
        log.info("computing the curve skeleton of %d boundary facets (cached afterwards)", len(solid.boundary))
        handles = skeleton_handles(solid, count)
        return {"starts": handles.starts, "ends": handles.ends}

    arrays = cache.get_or_compute("skeleton", key, compute)
    return Handles(np.asarray(arrays["starts"], dtype=float), np.asarray(arrays["ends"], dtype=float))


def _surface_skeleton(solid: Solid, count: int, cache: Cache, vertices: np.ndarray, faces: np.ndarray, spacing: float) -> Handles:
    from importlib.metadata import version

    from ..rigging.skeleton import SKELETON_VERSION, repaired_for, surface_skeleton_handles

    if count < 1:
        raise HandleError(f"HandleSpec.count = {count} is below 1", "ask for at least one bone")
    key = digest(
        "surface-skeleton", vertices, faces, int(count), float(spacing), SKELETON_VERSION,
        version("pygel3d"), version("libigl"), version("fast_simplification"),
    )

    def compute():
        log.info("computing the curve skeleton of the %d-facet input surface (cached afterwards)", len(faces))
        handles = surface_skeleton_handles(vertices, faces, count, spacing)
        return {"starts": handles.starts, "ends": handles.ends}

    arrays = cache.get_or_compute("skeleton", key, compute)
    made = Handles(np.asarray(arrays["starts"], dtype=float), np.asarray(arrays["ends"], dtype=float))
    fitted = repaired_for(solid, made)
    if fitted is not made:
        log.info("the surface's skeleton was fitted to this volume mesh (a bone without volume vertices of its own merged or dropped)")
    return fitted


def prepare(
    mesh_spec: str,
    *,
    handles: HandleSpec = HandleSpec(),
    volume: VolumeOptions = VolumeOptions(),
    cache: Cache | None = None,
    volume_mesh: "tuple[np.ndarray, np.ndarray] | None" = None,
    volume_label: str | None = None,
    shared: Cache | None = None,
) -> Prepared:
    """Load, mesh, place handles and solve weights (each cached).

    ``volume_mesh`` (vertices, elements; ``volume_label`` says where from) replaces
    the meshing of a 3D surface, for a replay; ``shared`` is a sweep's store
    of volume meshes (:func:`build_solid`).
    """
    cache = cache if cache is not None else Cache()
    lap = _Laps()
    mesh, defaults, builtin = load_input(mesh_spec, cache)
    lap("load")
    notices = list(getattr(mesh, "repairs", ()))
    if mesh.dim == 3 and mesh.tets is None and len(mesh.faces) > volume.max_input_facets:
        notices.append(
            f"{len(mesh.faces)} facets: the volume mesh is built from a copy decimated to {volume.max_input_facets} "
            "facets (VolumeOptions.max_input_facets); the result keeps the full resolution"
        )
    if volume_mesh is not None and (mesh.dim != 3 or mesh.tets is not None or builtin is not None):
        raise ConfigError(
            f"volume.path gives a volume mesh, but {getattr(mesh, 'name', mesh_spec)} is "
            + ("a 2D mesh" if mesh.dim != 3 else "a volume mesh" if mesh.tets is not None else "a built-in shape")
            + " whose volume mesh is its own and the same on every run",
            "drop volume.path (it is for a 3D surface file, which fTetWild meshes differently on every call)",
        )
    solid, solid_key = build_solid(mesh, volume, cache, builtin=builtin, given=volume_mesh, shared=shared)
    meshed = solid
    source = (
        (volume_label or "file") if volume_mesh is not None
        else "input" if mesh.dim == 2 or mesh.tets is not None
        else "built-in grid" if builtin is not None
        else "fTetWild" if shared is None else "fTetWild, shared by the sweep"
    )
    if volume_mesh is not None:
        _check_volume_fits(mesh, solid)
    lap("volume mesh")
    carried = None
    if mesh.dim == 3 and mesh.tets is None:
        # Parts too small for the volume mesh move as one piece (framework/rigging/small_parts.py).
        automatic = handles.source in AUTOMATIC_SOURCES or (handles.source == "default" and defaults is None)
        carried = small_parts.plan(mesh.vertices, mesh.faces, solid, volume.edge_length, automatic_handles=automatic)
        if carried.removed_elements:
            solid, solid_key = carried.solid, digest(solid_key, "without-small-parts", carried.removed_elements)
        notices.extend([carried.notice] if carried.notice else [])
    lap("small parts")
    meshed_by_tetwild = mesh.dim == 3 and mesh.tets is None and builtin is None
    surface = (mesh.vertices, mesh.faces, volume.edge_length * mesh.diagonal) if meshed_by_tetwild else None
    chosen = choose_handles(handles, solid, defaults, cache, solid_key, surface=surface)
    lap("handles")
    if chosen.dim != solid.dim:
        raise HandleError(f"handles are {chosen.dim}D but the shape is {solid.dim}D", f"give {solid.dim}D handles")
    output_vertices = mesh.vertices if mesh.tets is None else solid.vertices
    output_faces = mesh.faces if mesh.tets is None else solid.boundary
    key = digest("bbw", solid_key, chosen.starts, chosen.ends, output_vertices)

    def compute():
        log.info(
            "solving bounded biharmonic weights for %d handles on %d vertices (cached afterwards)", len(chosen), len(solid.vertices)
        )
        W = bbw_weights(solid, chosen)
        return {"weights": W, "output_weights": interpolate_weights(solid, W, output_vertices)}

    arrays = cache.get_or_compute("weights", key, compute)
    rig = Rig(solid, chosen, arrays["weights"])
    output = OutputSurface(
        np.asarray(output_vertices, dtype=float),
        np.asarray(output_faces, dtype=np.int64),
        arrays["output_weights"] if carried is None else carried.carry(arrays["weights"], arrays["output_weights"]),
    )
    parts = connected_parts(solid)[1]
    if parts > 1:
        notices.append(f"the solid has {parts} separate parts; each moves with its own handles only")
    lap("weights")
    inputs = RunInputs(np.asarray(meshed.vertices), np.asarray(meshed.elements), chosen, source)
    return Prepared(getattr(mesh, "name", str(mesh_spec)), rig, output, tuple(notices), lap.seconds, inputs)


#: A given volume mesh's bounding box may differ from the surface's by this fraction
#: of the surface's diagonal (fTetWild's envelope is 1e-3 of it; a mesh of another
#: part, or in other units, is far outside).
VOLUME_FIT_TOLERANCE = 0.02


def _check_volume_fits(mesh, solid: Solid) -> None:
    """Refuse a given volume mesh that is not of this surface (another part, or
    another scale), before any weight is solved on it."""
    surface = np.asarray(mesh.vertices, dtype=float)
    corners = np.array([surface.min(axis=0), surface.max(axis=0)])
    theirs = np.array([solid.vertices.min(axis=0), solid.vertices.max(axis=0)])
    off = float(np.abs(corners - theirs).max()) / max(float(np.linalg.norm(corners[1] - corners[0])), 1e-300)
    if off > VOLUME_FIT_TOLERANCE:
        raise ConfigError(
            f"the volume mesh given (volume.path) does not fit {getattr(mesh, 'name', 'the surface')}: its bounding box is "
            f"{100 * off:.1f} % of the diagonal away from the surface's",
            "give the volume.npz written by a run on this same mesh, or drop volume.path",
        )


class _Laps:
    """Wall seconds since the previous lap, by name."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self._last = time.perf_counter()

    def __call__(self, name: str) -> None:
        now = time.perf_counter()
        self.seconds[name] = now - self._last
        self._last = now


def make_energy(context: EnergyContext, terms: tuple[TermSpec, ...] | list[TermSpec]) -> WeightedSum:
    """The weighted sum of the named, registered terms."""
    if not terms:
        raise ConfigError("no energy terms are configured", "enable at least one of: " + ", ".join(ENERGIES.names()))
    built, weights = {}, {}
    for term in terms:
        factory = ENERGIES.get(term.name)
        try:
            built[term.name] = factory(context, **dict(term.params))
        except TypeError as err:
            raise ConfigError(f"energy {term.name!r} rejected its parameters ({err})", "check the parameter names in the energy config") from None
        weights[term.name] = float(term.weight)
    return WeightedSum(built, weights)


def build_problem(
    prepared: Prepared,
    *,
    printer: Printer | None = None,
    terms: tuple[TermSpec, ...] | list[TermSpec] = DEFAULT_TERMS,
    max_angle_deg: float = 15.0,
    max_translation: float = 0.05,
    limits: Limits | None = None,
    pivot: str = "centroid",
) -> Problem:
    """A Problem over the prepared rig with box bounds for x, and the distortion
    ``limits`` as its constraints (None: unconstrained); the handles turn about
    ``pivot`` (``centroid`` or ``joint``, :mod:`framework.rigging.pivots`)."""
    rig = prepared.rig
    printer = (printer or Printer.default(rig.dim)).for_dim(rig.dim)
    context = EnergyContext(rig, printer, pivot)
    energy = make_energy(context, terms)
    lower, upper = skinning.parameter_bounds(
        len(rig.handles),
        rig.dim,
        max_angle=np.radians(max_angle_deg),
        max_translation=max_translation,
        diagonal=rig.solid.diagonal,
    )
    limit_set = None
    if limits is not None and limits.active:
        # The overlap limit measures what the intersection term measures; both read
        # one ray cast per batch (DeformationBatch.shared).
        overlap = ENERGIES.create("intersection", context) if limits.overlap is not None else None
        limit_set = LimitSet(context, limits, overlap=overlap, output=prepared.output)
    return Problem(context, energy, lower, upper, prepared.output, limits=limit_set)

