"""Slicer-measured support: what PrusaSlicer would print under a shape.

METHOD section 9. The mesh is written as STL, rotated so that the print
direction is +z, scaled by a factor shared by every mesh that is compared
(rest and deformed, so their supports are comparable), put on the bed and
centred; ``prusa-slicer --export-gcode`` slices it with automatic supports at
the overhang threshold theta = 90 - alpha_max (METHOD 6); the G-code is parsed
for the filament extruded under ``;TYPE:Support material`` and
``;TYPE:Support material interface``.

PrusaSlicer's support pattern is axis-aligned, so the same part turned a few
degrees about the print direction gets 3-20 % more or less support
(``docs/bench/judge.md``). Every mesh is therefore sliced at S turns
k * 90 / S degrees about the print direction, k = 0 .. S-1 (the pattern
repeats every 90 degrees), and its support is the mean of those slices, with
the smallest and largest beside it (:class:`SliceResult`). The slices of one
call run in parallel, one PrusaSlicer process per core, each in a fresh
temporary directory with a fresh ``--datadir``.

Slices are deterministic: the same STL bytes sliced by the same PrusaSlicer
binary with the same command line (and the same profile file content) give
the same G-code. Their two figures (support and total filament) are therefore
kept in the preprocessing cache (:mod:`supportless.framework.plumbing.cache`, kind
``slice``), keyed by exactly those inputs and by the G-code parser's source,
so a sweep slices its rest shape once and a re-run of a config slices nothing,
while any change of mesh, turn, scale, option, profile, binary or parser
misses. ``SlicerSettings(cache=False)`` (``cache.enabled=false`` in the app)
slices always; a ``keep_dir`` call always slices (its files are wanted).

Without PrusaSlicer (Debian package ``prusa-slicer``) nothing fails:
:func:`slicer_available` says so, :func:`slicer_metrics` returns NaN values
and a message telling how to install it, and the command
``supportless slice`` exits with status 2 and that
message (:mod:`.slice_command`). 2D shapes cannot be sliced; they get NaN values and the reason.

Entry points
------------
* :func:`parse_gcode_filament` -- pure G-code parser;
* :func:`slice_meshes` -- slice several meshes at one common scale;
* :func:`slicer_metrics` -- rest against deformed, as flat JSON-able values;
* :func:`.slice_command.slice_command` -- ``supportless slice MESH [MESH ...]``.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from supportless.framework.errors import ConfigError, MeshError
from supportless.framework.geometry.frames import to_z_up
from supportless.framework.meshes.mesh_formats import write_stl

# The G-code parser has its own module; its names stay importable from here.
from .gcode import SUPPORT_TYPES, FilamentUse, parse_gcode_filament

__all__ = [
    "SUPPORT_TYPES",
    "INSTALL_HINT",
    "FilamentUse",
    "SlicerSettings",
    "SliceResult",
    "DEFAULT_TURNS",
    "turn_angles",
    "parse_gcode_filament",
    "slicer_executable",
    "slicer_available",
    "slicer_threshold",
    "common_scale",
    "slice_meshes",
    "slicer_metrics",
]

INSTALL_HINT = (
    "PrusaSlicer is not installed, so slicer-measured support is not available. "
    "Fix: install it with `apt-get install prusa-slicer` (Debian/Ubuntu) or put "
    "`prusa-slicer` on PATH (or set SUPPORTLESS_PRUSA_SLICER to its path)"
)


#: Turns per slice figure: the noise table in docs/bench/judge.md.
DEFAULT_TURNS = 4


def turn_angles(turns: int) -> tuple[float, ...]:
    """The S turns about the print direction every figure is averaged over:
    k * 90 / S degrees, k = 0 .. S-1 (PrusaSlicer's support grid repeats every 90)."""
    if isinstance(turns, bool) or not isinstance(turns, (int, np.integer)) or turns < 1:
        raise ConfigError(f"turns = {turns!r} is not a whole number >= 1", "slice at 1 or more turns, e.g. 4")
    return tuple(90.0 * k / int(turns) for k in range(int(turns)))


def _turned_about_z(vertices: np.ndarray, degrees: float) -> np.ndarray:
    if degrees == 0.0:
        return vertices
    a = math.radians(degrees)
    c, s = math.cos(a), math.sin(a)
    return vertices @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T


# --------------------------------------------------------------------------- slicer
def slicer_executable() -> str | None:
    """Path of the PrusaSlicer command line, or None.

    ``SUPPORTLESS_PRUSA_SLICER`` overrides the search of PATH (``prusa-slicer``,
    then ``PrusaSlicer``).
    """
    override = os.environ.get("SUPPORTLESS_PRUSA_SLICER")
    if override:
        return override if shutil.which(override) else None
    for name in ("prusa-slicer", "PrusaSlicer", "prusa-slicer-console"):
        path = shutil.which(name)
        if path:
            return path
    return None


def slicer_available() -> bool:
    """True when the PrusaSlicer command line is installed."""
    return slicer_executable() is not None


def slicer_threshold(alpha_max: float) -> int:
    """PrusaSlicer's ``support_material_threshold`` for our alpha_max.

    theta = 90 - alpha_max (the steepest slope from the horizontal that needs
    support, METHOD 6), rounded to whole degrees because PrusaSlicer stores it
    as an integer, and at least 1 because 0 means "automatic" there.
    """
    if not 0.0 < alpha_max < 90.0:
        raise ConfigError(f"alpha_max = {alpha_max} is outside (0, 90) degrees", "use e.g. 45")
    return max(1, int(round(90.0 - alpha_max)))


@dataclass(frozen=True)
class SlicerSettings:
    """How the meshes are sliced.

    Attributes
    ----------
    size_mm : the largest extent over all compared meshes is scaled to this
    bed_mm : square bed side; meshes are centred on it
    filament_diameter : mm, for the cm3 and gram figures
    layer_height : mm
    timeout_s : per slicer call
    extra : further ``--key=value`` options passed to PrusaSlicer as given
    config : a user's PrusaSlicer profile (.ini) loaded with ``--load``
        (:mod:`.slicer_profile`); its layer height and filament are then the
        profile's, and ``filament_diameter`` should be the profile's too
    filament_density : g/cm3, for the gram figures (PLA's 1.24 by default)
    cache : keep and reuse each slice's figures by its exact inputs (module docstring)
    cache_dir : where (None: ``$SUPPORTLESS_CACHE_DIR``, else the user cache directory)
    """

    size_mm: float = 120.0
    bed_mm: float = 200.0
    filament_diameter: float = 1.75
    layer_height: float = 0.2
    timeout_s: float = 300.0
    extra: tuple[str, ...] = field(default_factory=tuple)
    config: str | None = None
    filament_density: float = 1.24
    cache: bool = True
    cache_dir: str | None = None

    def __post_init__(self):
        for name in ("size_mm", "bed_mm", "filament_diameter", "layer_height", "timeout_s", "filament_density"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"slicer setting {name} = {value} is not positive", f"give {name} > 0")
        if self.size_mm > self.bed_mm:
            raise ConfigError(
                f"slicer size_mm = {self.size_mm} does not fit the {self.bed_mm} mm bed",
                "use size_mm <= bed_mm",
            )

    def filament_cm3(self, millimetres: float) -> float:
        return millimetres * math.pi * (0.5 * self.filament_diameter) ** 2 / 1000.0

    def filament_g(self, millimetres: float) -> float:
        return self.filament_cm3(millimetres) * self.filament_density


@dataclass(frozen=True)
class SliceResult:
    """Support measured by the slicer on one mesh (NaN values and a message when unavailable).

    ``support_mm``, ``support_cm3``, ``total_mm``, ``total_cm3`` and
    ``support_share`` are means over the turns ``turns_deg``;
    ``support_min_mm`` / ``support_max_mm`` are the least and most support of
    one turn and ``support_turns_mm`` every turn's, in the order of ``turns_deg``.
    """

    name: str
    support_mm: float
    support_cm3: float
    total_mm: float
    total_cm3: float
    support_share: float
    scale: float
    message: str | None = None
    support_min_mm: float = float("nan")
    support_max_mm: float = float("nan")
    support_g: float = float("nan")
    turns_deg: tuple[float, ...] = (0.0,)
    support_turns_mm: tuple[float, ...] = ()

    @classmethod
    def unavailable(cls, name: str, message: str, scale: float = float("nan"), turns_deg: Sequence[float] = (0.0,)) -> "SliceResult":
        nan = float("nan")
        return cls(name, nan, nan, nan, nan, nan, scale, message, turns_deg=tuple(turns_deg), support_turns_mm=(nan,) * len(turns_deg))

    @classmethod
    def over_turns(cls, name: str, turns: Sequence["SliceResult"], turns_deg: Sequence[float], scale: float) -> "SliceResult":
        """One mesh's result from its slices at ``turns_deg`` (one each): the means
        and the spread; unavailable with the first failure's message when a turn failed."""
        failed = [t for t in turns if not t.ok]
        if failed:
            return cls.unavailable(name, failed[0].message or "a turn failed", scale, turns_deg)
        support = np.array([t.support_mm for t in turns])
        mean = lambda attr: float(np.mean([getattr(t, attr) for t in turns]))  # noqa: E731
        return cls(
            name=name, support_mm=float(support.mean()), support_cm3=mean("support_cm3"), support_g=mean("support_g"),
            total_mm=mean("total_mm"), total_cm3=mean("total_cm3"), support_share=mean("support_share"),
            scale=scale, support_min_mm=float(support.min()), support_max_mm=float(support.max()),
            turns_deg=tuple(float(a) for a in turns_deg), support_turns_mm=tuple(float(v) for v in support),
        )

    @property
    def support_spread_mm(self) -> float:
        """Largest minus least support over the turns."""
        return self.support_max_mm - self.support_min_mm

    @property
    def ok(self) -> bool:
        return self.message is None

    def as_dict(self) -> dict:
        return asdict(self)


def common_scale(meshes: Sequence[np.ndarray], up: np.ndarray, size_mm: float) -> float:
    """One scale factor for all meshes: the largest bounding-box extent of any
    of them (in the print frame) becomes ``size_mm``.

    Parameters
    ----------
    meshes : vertex arrays (n_i, 3)
    """
    extent = max(float(np.ptp(to_z_up(np.asarray(V, float), up), axis=0).max()) for V in meshes)
    if not extent > 0:
        raise MeshError("the meshes to slice have zero extent", "pass a non-degenerate solid")
    return size_mm / extent


def _slicer_command(executable: str, alpha_max: float | None, settings: SlicerSettings, workdir: Path, stl: Path, gcode: Path) -> list[str]:
    """PrusaSlicer's command line for one slice.

    With a user profile (``settings.config``) it is loaded first and only what
    the measurement needs is set after it: the bed and the centre (so the part
    fits), supports on and automatic (so there is support to measure), no skirt
    or brim (they are not support), and the overhang threshold only when
    ``alpha_max`` is given. Its layer height, filament, support pattern and
    spacing, "support on build plate only" and bridge settings are the
    profile's own.
    """
    centre = 0.5 * settings.bed_mm
    command = [
        executable,
        "--datadir", str(workdir / "datadir"),  # never read or write the user's profiles
        "--loglevel", "1",
        "--export-gcode",
    ]
    if settings.config is not None:
        command += ["--load", str(settings.config)]
    command += [
        f"--bed-shape=0x0,{settings.bed_mm:g}x0,{settings.bed_mm:g}x{settings.bed_mm:g},0x{settings.bed_mm:g}",
        f"--center={centre:g},{centre:g}",
        "--support-material",
        "--support-material-auto",
    ]
    if alpha_max is not None:
        command.append(f"--support-material-threshold={slicer_threshold(alpha_max)}")
    if settings.config is None:
        command += [
            f"--filament-diameter={settings.filament_diameter:g}",
            f"--layer-height={settings.layer_height:g}",
            f"--first-layer-height={settings.layer_height:g}",
        ]
    # No skirt or brim: the share is of the part and its support.
    command += ["--skirts=0", "--brim-width=0", *settings.extra, "--output", str(gcode), str(stl)]
    return command


@functools.lru_cache(maxsize=8)
def _binary_identity(executable: str) -> str:
    """The slicer binary as the cache key sees it: its real path, size and date."""
    real = os.path.realpath(shutil.which(executable) or executable)
    stat = os.stat(real)
    return f"{real} {stat.st_size} {stat.st_mtime_ns}"


@functools.lru_cache(maxsize=1)
def _parser_identity() -> str:
    """The code that turns G-code into the cached figures: a changed parser misses."""
    import inspect

    return inspect.getsource(parse_gcode_filament) + repr(SUPPORT_TYPES)


def _slice_key(executable: str, alpha_max: float | None, settings: SlicerSettings, stl: Path) -> str:
    """Everything one slice's figures depend on: the STL bytes, the command line (with
    the run's own paths left out and a profile by its content), the binary and the parser."""
    from supportless.framework.plumbing.cache import digest

    command = _slicer_command(executable, alpha_max, dataclasses.replace(settings, config=None), Path("work"), Path("part.stl"), Path("part.gcode"))
    profile = hashlib.sha256(Path(settings.config).read_bytes()).hexdigest() if settings.config is not None else None
    return digest("prusaslicer-slice", _binary_identity(executable), command[1:], profile,
                  hashlib.sha256(stl.read_bytes()).hexdigest(), _parser_identity())


def _slice_store(settings: SlicerSettings):
    """The cache the slices' figures are kept in, or None when off."""
    if not settings.cache:
        return None
    from supportless.framework.plumbing.cache import Cache

    return Cache(settings.cache_dir)


def _slice_one(
    executable: str, vertices: np.ndarray, faces: np.ndarray, alpha_max: float | None, settings: SlicerSettings, workdir: Path, name: str,
    store=None,
) -> SliceResult:
    """One PrusaSlicer run, or its figures from ``store`` (a framework.plumbing.cache.Cache) when
    the same inputs were sliced before."""
    stl = workdir / f"{name}.stl"
    gcode = workdir / f"{name}.gcode"
    write_stl(stl, vertices, faces)
    key = None
    if store is not None:
        try:
            key = _slice_key(executable, alpha_max, settings, stl)
        except OSError:  # an unreadable profile or binary: slice, and let PrusaSlicer say why
            key = None
        found = store.lookup("slice", key) if key is not None else None
        if found is not None:
            return _filament_result(name, float(found["support"]), float(found["total"]), settings)
    command = _slicer_command(executable, alpha_max, settings, workdir, stl, gcode)
    try:
        run = subprocess.run(command, capture_output=True, text=True, timeout=settings.timeout_s)
    except subprocess.TimeoutExpired:
        return SliceResult.unavailable(name, f"prusa-slicer took longer than {settings.timeout_s:g} s on {name}")
    except OSError as error:
        return SliceResult.unavailable(name, f"prusa-slicer could not be started: {error}")
    if run.returncode != 0 or not gcode.exists():
        tail = " ".join((run.stderr or run.stdout or "").strip().splitlines()[-2:])
        return SliceResult.unavailable(name, f"prusa-slicer failed on {name} (exit {run.returncode}): {tail}")
    with gcode.open() as handle:
        use = parse_gcode_filament(handle)
    if key is not None:
        store.store("slice", key, {"support": np.float64(use.support), "total": np.float64(use.total)})
    return _filament_result(name, use.support, use.total, settings)


def _filament_result(name: str, support: float, total: float, settings: SlicerSettings) -> SliceResult:
    return SliceResult(
        name=name,
        support_mm=support,
        support_cm3=settings.filament_cm3(support),
        support_g=settings.filament_g(support),
        total_mm=total,
        total_cm3=settings.filament_cm3(total),
        support_share=support / total if total > 0 else float("nan"),
        scale=float("nan"),
    )


def slice_meshes(
    meshes: Sequence[tuple[np.ndarray, np.ndarray]],
    up: Sequence[float] = (0.0, 0.0, 1.0),
    alpha_max: float | None = 45.0,
    *,
    names: Sequence[str] | None = None,
    settings: SlicerSettings | None = None,
    keep_dir: str | os.PathLike | None = None,
    reference: int | None = None,
    turns: int | None = None,
    angles: Sequence[float] | None = None,
    scale: float | None = None,
) -> list[SliceResult]:
    """Slice several meshes at one common scale, each at several turns about the
    print direction, and measure their support.

    Parameters
    ----------
    meshes : (vertices (n, 3), faces (f, 3)) pairs, outward triangle surfaces in
        one length unit (2D meshes are not sliceable and come back unavailable)
    up : print direction (mapped to the slicer's +z)
    alpha_max : degrees; the slicer threshold is 90 - alpha_max; None: the
        profile's own (``settings.config``), or PrusaSlicer's default without one
    names : one label per mesh (default mesh0, mesh1, ...)
    settings : :class:`SlicerSettings`
    keep_dir : if given, the STL and G-code files are written there and kept
        (every shape is then sliced, never taken from the cache)
    reference : index of the mesh whose largest extent is printed at
        ``settings.size_mm`` (the rest shape: every other mesh at its scale,
        as the outcome judge does); None: the largest extent of all
    turns : S, the number of turns k * 90 / S degrees about the print
        direction each mesh is sliced at (default 1: as given)
    angles : the turns in degrees instead (each mesh at each of them); not with ``turns``
    scale : mm per mesh unit for every mesh, instead of ``settings.size_mm`` and ``reference``

    Returns
    -------
    one :class:`SliceResult` per mesh, in order, the mean over the turns with
    its spread; never raises because the slicer is missing, fails or times out
    (the result carries the message)
    """
    if turns is not None and angles is not None:
        raise ValueError("give turns or angles, not both")
    angles = tuple(float(a) for a in angles) if angles is not None else turn_angles(1 if turns is None else turns)
    if not angles:
        raise ValueError("give at least one turn")
    settings = settings or SlicerSettings()
    names = list(names) if names is not None else [f"mesh{i}" for i in range(len(meshes))]
    if len(names) != len(meshes):
        raise ValueError("give one name per mesh")
    not_3d = "2D shapes cannot be sliced (the slicer needs a 3D solid)"
    executable = slicer_executable()
    if executable is None:
        return [SliceResult.unavailable(n, INSTALL_HINT, turns_deg=angles) for n in names]
    up = np.asarray(up, dtype=float)
    if len(up) != 3:
        return [SliceResult.unavailable(n, not_3d, turns_deg=angles) for n in names]
    sliceable = [np.asarray(V).ndim == 2 and np.asarray(V).shape[1] == 3 for V, _ in meshes]
    frames = [to_z_up(np.asarray(V, float), up) for (V, _), ok in zip(meshes, sliceable) if ok]
    if not frames:
        return [SliceResult.unavailable(n, not_3d, turns_deg=angles) for n in names]
    if reference is not None and not (0 <= reference < len(meshes) and sliceable[reference]):
        raise ValueError(f"reference {reference} is not a sliceable mesh of the {len(meshes)} given")
    # The scale of the meshes as given, the same at every turn.
    if scale is None:
        scaled_by = frames if reference is None else [frames[sum(sliceable[:reference])]]
        scale = common_scale(scaled_by, (0.0, 0.0, 1.0), settings.size_mm)
    from concurrent.futures import ThreadPoolExecutor

    with tempfile.TemporaryDirectory(prefix="supportless-slice-") as tmp:
        workdir = Path(keep_dir) if keep_dir is not None else Path(tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        frames_iter = iter(frames)
        jobs = []  # (mesh index, vertices, faces, file stem), one per mesh and turn
        stems: set[str] = set()
        for index, ((V, F), ok, name) in enumerate(zip(meshes, sliceable, names)):
            if not ok:
                continue
            placed = next(frames_iter) * scale
            safe = re.sub(r"[^A-Za-z0-9_.-]", "_", name) or "mesh"
            if safe in stems:
                safe = f"{safe}-{index}"  # each slice its own files
            stems.add(safe)
            for k, degrees in enumerate(angles):
                turned = _turned_about_z(placed, degrees)
                turned = turned - [0.0, 0.0, turned[:, 2].min()]  # on the bed
                stem = safe if len(angles) == 1 else f"{safe}-turn{k}"
                jobs.append((index, turned, np.asarray(F, dtype=np.int64), stem))

        store = _slice_store(settings) if keep_dir is None else None

        def run(job):
            _, placed, F, stem = job
            return _slice_one(executable, placed, F, alpha_max, settings, workdir, stem, store)

        # PrusaSlicer runs as its own process (spawned, never a fork of this
        # one): one per core at a time, the threads here only wait for them.
        with ThreadPoolExecutor(max_workers=max(1, min(len(jobs), os.cpu_count() or 1))) as pool:
            done = list(pool.map(run, jobs))
    by_mesh: dict[int, list[SliceResult]] = {}
    for job, result in zip(jobs, done):
        by_mesh.setdefault(job[0], []).append(result)
    return [
        SliceResult.over_turns(name, by_mesh[i], angles, scale) if i in by_mesh else SliceResult.unavailable(name, not_3d, turns_deg=angles)
        for i, name in enumerate(names)
    ]


def slicer_metrics(
    rest_vertices: np.ndarray,
    deformed_vertices: np.ndarray,
    faces: np.ndarray,
    up: Sequence[float],
    alpha_max: float = 45.0,
    *,
    settings: SlicerSettings | None = None,
    keep_dir: str | os.PathLike | None = None,
    turns: int = 1,
) -> dict[str, float | str | None]:
    """Slicer-measured support of the rest and the deformed shape, at one scale,
    each the mean over ``turns`` turns about the print direction (the same turns for both).

    Parameters
    ----------
    rest_vertices, deformed_vertices : (n, d) arrays sharing ``faces``
    faces : (f, d) int array
    up : (d,) print direction; alpha_max : degrees

    Returns
    -------
    dict with float values (NaN when not measured) ``rest_slicer_support_mm``,
    ``slicer_support_mm``, ``rest_slicer_support_cm3``, ``slicer_support_cm3``,
    ``rest_slicer_total_mm``, ``slicer_total_mm``, ``rest_slicer_support_share``,
    ``slicer_support_share``, ``slicer_support_reduction`` (1 - deformed/rest),
    ``slicer_scale`` (mm per mesh unit), ``rest_slicer_support_min_mm`` /
    ``_max_mm`` and ``slicer_support_min_mm`` / ``_max_mm`` (the spread over
    the turns), ``rest_slicer_support_g`` / ``slicer_support_g`` (grams at the
    settings' filament), ``slicer_turns``, and ``slicer_message``: None, or why
    the values are NaN (slicer not installed, 2D shape, failure, timeout).
    """
    names = ("rest", "deformed")
    if np.asarray(rest_vertices).shape[1] != 3:
        results = [SliceResult.unavailable(n, "2D shapes cannot be sliced (the slicer needs a 3D solid)") for n in names]
    else:
        results = slice_meshes(
            [(rest_vertices, faces), (deformed_vertices, faces)], up, alpha_max,
            names=names, settings=settings, keep_dir=keep_dir, turns=turns, reference=0,
        )
    out: dict[str, float | str | None] = {}
    for prefix, r in zip(("rest_", ""), results):
        out[prefix + "slicer_support_mm"] = r.support_mm
        out[prefix + "slicer_support_min_mm"] = r.support_min_mm
        out[prefix + "slicer_support_max_mm"] = r.support_max_mm
        out[prefix + "slicer_support_g"] = r.support_g
        out[prefix + "slicer_support_cm3"] = r.support_cm3
        out[prefix + "slicer_total_mm"] = r.total_mm
        out[prefix + "slicer_support_share"] = r.support_share
    rest_support = results[0].support_mm
    out["slicer_support_reduction"] = (
        1.0 - results[1].support_mm / rest_support if rest_support > 0 else float("nan")
    )
    out["slicer_scale"] = results[0].scale
    out["slicer_turns"] = float(turns)
    messages = [r.message for r in results if r.message]
    out["slicer_message"] = messages[0] if messages else None
    return out
