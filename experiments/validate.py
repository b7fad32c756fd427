"""Config validation: a composed config -> Settings of framework objects, or a one-line error naming the key and the fix.

Composition already checked names and types against :mod:`experiments.schema`;
this checks ranges, registered names, files and optimizer options, before any
work starts. The framework raises errors in its own terms; where the app knows
the config key behind a value, the message here names it.
"""

from __future__ import annotations

import inspect
import math
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from supportless.experiments import schema
from supportless.experiments.schema import Mode, Pivot
from supportless.experiments.outputs import CHECKPOINT_PKL
from supportless.framework.errors import ConfigError, HandleError, MeshError, SupportlessError

@dataclass
class Settings:
    """A validated configuration, as the framework's own objects."""

    mesh_spec: str
    mesh_name: str
    handles: Any  # framework.problems.pipeline.HandleSpec
    volume: Any  # framework.rigging.volume.VolumeOptions
    cache: Any  # framework.plumbing.cache.Cache
    terms: list  # [framework.problems.pipeline.TermSpec]
    energy_label: str
    optimizer: Any  # optimizers.optimizer.Optimizer
    optimizer_name: str
    optimizer_label: str
    termination: Any  # optimizers.termination.Termination
    direction: tuple[float, ...] | None
    alpha_max: float
    max_angle_deg: float
    max_translation: float
    seed: int
    resume: Any  # optimizers.checkpoint.Checkpoint or None
    mode: Mode = Mode.orient_deform
    orientation_term: Any = None  # framework.problems.pipeline.TermSpec the orientation search minimises
    limits: Any = None  # framework.problems.limits.Limits
    slicer_top_k: int = 0  # the final judge's candidates (0: the optimum is returned)
    archive_size: int = 16
    size_mm: float | None = 50.0  # printer.size_mm: the support model's and the judge's print scale (None: the file's own, see at_size)
    orientation_candidates: int = 1  # orientation.candidates: the placements orient_deform deforms
    pivot: str = "centroid"  # handles.pivot: where the handles turn (framework.rigging.pivots)
    slicer_turns: int = 1  # select.turns
    slicer_finalists: int = 2  # select.finalists
    slicer_profile: Any = None  # experiments.measure.slicer_profile.SlicerProfile of printer.slicer_config
    alpha_explicit: bool = True  # printer.alpha_max was given (not the profile's or the default)
    volume_path: Any = None  # pathlib.Path of volume.path's .npz (a replay), or None
    restarts: int = 1  # optimizer.restarts: independent searches sharing the budget (optimizers/restarts.py)

    def at_size(self, size_mm: float) -> "Settings":
        """These settings with the print size resolved (printer.size_mm null: the file's own extent)."""
        return dataclasses.replace(self, size_mm=float(size_mm))

    def slicer_settings(self, size_mm: float | None = None):
        """The SlicerSettings of the judge and the slicer outcome (the profile's, if any),
        at ``size_mm`` (default printer.size_mm), with the run's cache."""
        from supportless.experiments.measure.slicer import SlicerSettings

        size_mm = self.size_mm if size_mm is None else size_mm
        # The bed is only the slicer's canvas: a part at its own size larger than it gets a larger one.
        bed = max(SlicerSettings.bed_mm, math.ceil(1.25 * size_mm))
        settings = self.slicer_profile.settings(size_mm, bed_mm=bed) if self.slicer_profile is not None else SlicerSettings(size_mm=size_mm, bed_mm=bed)
        # The slices' figures are kept where the preprocessing is (cache.dir, cache.enabled).
        return dataclasses.replace(settings, cache=bool(self.cache.enabled), cache_dir=str(self.cache.directory))

    @property
    def slicer_alpha_max(self) -> float | None:
        """The threshold the slicer is told: alpha_max, or None (the profile's own, PrusaSlicer's
        automatic 0 included) when a profile gives it and printer.alpha_max does not."""
        return None if (self.slicer_profile is not None and not self.alpha_explicit) else self.alpha_max

    def problem_spec(self, dim: int):
        """The experiments.solve.ProblemSpec of these settings for a shape of dimension ``dim``."""
        from supportless.experiments.solve import ProblemSpec
        from supportless.framework.problems.energy import Printer

        printer = (
            Printer(self.direction, self.alpha_max, self.size_mm)
            if self.direction is not None
            else Printer.default(dim, self.alpha_max, self.size_mm)
        )
        return ProblemSpec(printer, tuple(self.terms), self.max_angle_deg, self.max_translation, self.limits, self.pivot)


def _number(value: Any, name: str, *, low: float | None = None, high: float | None = None, open_low=False, open_high=False, fix: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{name} = {value!r} is not a finite number", fix)
    value = float(value)
    bad_low = low is not None and (value <= low if open_low else value < low)
    bad_high = high is not None and (value >= high if open_high else value > high)
    if bad_low or bad_high:
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        interval = f"{'(' if open_low or low is None else '['}{lo}, {hi}{')' if open_high or high is None else ']'}"
        raise ConfigError(f"{name} = {value:g} is outside {interval}", fix)
    return value


def _integer(value: Any, name: str, low: int, fix: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigError(f"{name} = {value!r} is not an integer >= {low}", fix)
    return int(value)


def _absolute(path: str) -> Path:
    try:
        from hydra.utils import to_absolute_path

        return Path(to_absolute_path(str(path)))
    except ValueError:  # no Hydra context (called from Python)
        return Path(path).expanduser().resolve()


def _check_energy_params(name: str, factory: Any, params: dict) -> None:
    """Unknown parameter names fail now, not after the tetrahedralization."""
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):
        return
    parameters = list(signature.parameters.values())[1:]  # the first is the EnergyContext
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters):
        return
    valid = [p.name for p in parameters if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)]
    unknown = sorted(set(params) - set(valid))
    if unknown:
        raise ConfigError(
            f"unknown parameter(s) {', '.join(unknown)} for energy {name!r}; valid parameters: {', '.join(valid) or 'none'}",
            f"remove or rename them under energy.terms.{name}.params",
        )


def _unknown_keys(node: Any, schema_type: type, prefix: str = "") -> list[str]:
    """Keys of ``node`` that the schema dataclass does not declare (``+key=`` bypasses struct mode).

    Free-form mappings (energy terms, their params, optimizer options) are not
    checked here; their keys are checked against the registered factories.
    """
    import dataclasses

    fields = {f.name: f for f in dataclasses.fields(schema_type)}
    unknown = []
    for key in node.keys():
        if key not in fields:
            unknown.append(prefix + str(key))
            continue
        field_type = fields[key].type
        nested = getattr(schema, field_type, None) if isinstance(field_type, str) else field_type
        if dataclasses.is_dataclass(nested) and isinstance(node.get(key), DictConfig):
            unknown += _unknown_keys(node.get(key), nested, f"{prefix}{key}.")
    return unknown


def _tiny_context(dim: int, alpha_max: float):
    """An EnergyContext on one simplex with one handle, to try energy parameters on."""
    from supportless.framework.problems.energy import EnergyContext, Printer
    from supportless.framework.rigging.handles import Handles
    from supportless.framework.rigging.rig import Rig
    from supportless.framework.geometry.solid import Solid, boundary_facets

    vertices = np.vstack([np.zeros(dim), np.eye(dim)])
    elements = np.arange(dim + 1)[None]
    solid = Solid(vertices, elements, boundary_facets(elements))
    rig = Rig(solid, Handles.from_points(vertices.mean(axis=0, keepdims=True)), np.ones((dim + 1, 1)))
    return EnergyContext(rig, Printer.default(dim, alpha_max))


def _try_energy_params(terms: list, dim: int, alpha_max: float) -> None:
    """Build each term on a one-simplex rig, so that a bad parameter value
    (``variant=bogus``) fails now rather than after the tetrahedralization.

    Only a ConfigError counts, and only when the same term builds with its
    default parameters: whatever a single simplex cannot represent is left to
    the real construction.
    """
    from supportless.framework.registry import ENERGIES

    context = _tiny_context(dim, alpha_max)
    for term in terms:
        factory = ENERGIES.get(term.name)
        try:
            factory(context, **dict(term.params))
        except ConfigError as error:
            try:
                factory(context)
            except Exception:  # noqa: BLE001 - the tiny rig is not representative for this term
                continue
            raise error from None
        except Exception:  # noqa: BLE001 - see above
            continue


def validate(cfg: DictConfig) -> Settings:
    """Check every value of a composed config; raise one-line errors before any work.

    See the module docstring for what is checked where.

    Raises
    ------
    SupportlessError
        (ConfigError, MeshError, HandleError) naming the key and the fix.
    """
    from supportless.experiments.shortcut import check_paths_are_used
    from supportless.framework.plumbing.cache import Cache
    from supportless.framework.problems.energy import Printer
    from supportless.framework.meshes.mesh import parse_builtin_spec
    from supportless.experiments.solve import orientation_term
    from supportless.framework.problems.pipeline import HandleSpec, TermSpec
    from supportless.framework.registry import ENERGIES, OPTIMIZERS
    from supportless.framework.meshes.shapes import builtin_names
    from supportless.framework.rigging.volume import VolumeOptions
    from supportless.optimizers import Termination

    unknown = _unknown_keys(cfg, schema.Config)
    if unknown:
        raise ConfigError(
            f"unknown config key(s) {', '.join(unknown)} (added with '+', but nothing reads them)",
            "check the spelling against `supportless run --cfg job`, and drop the '+' for existing keys",
        )
    missing = sorted(OmegaConf.missing_keys(cfg))
    if missing:
        raise ConfigError(
            f"{', '.join(missing)} must be given (the chosen config leaves {'them' if len(missing) > 1 else 'it'} open)",
            f"add {' '.join(k + '=VALUE' for k in missing)} on the command line, e.g. mesh=file mesh.path=part.stl",
        )
    container = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)

    budget = _integer(cfg.budget, "budget", 1, "set budget to the number of objective evaluations, e.g. budget=6000")
    seed = _integer(cfg.seed, "seed", 0, "set seed to a non-negative integer")
    max_seconds = None
    if cfg.max_seconds is not None:
        max_seconds = _number(cfg.max_seconds, "max_seconds", low=0, open_low=True, fix="set max_seconds > 0 or null")

    # Mesh
    check_paths_are_used(cfg)  # a mesh.path or handles.path that nothing reads
    if cfg.mesh.spec is None:
        raise MeshError("no mesh is given (mesh.path is not set)", "add mesh.path=/path/to/part.stl, or pick a built-in shape: mesh=mushroom")
    mesh_spec = str(cfg.mesh.spec)
    builtin = parse_builtin_spec(mesh_spec)
    if builtin is not None:
        if builtin[0] not in builtin_names():
            raise MeshError(
                f"unknown built-in shape {mesh_spec!r}",
                f"use one of {', '.join(builtin_names())} (mesh=NAME, or mesh.spec=builtin:NAME2d in 2D)",
            )
    else:
        from supportless.framework.meshes.mesh import SUPPORTED_SUFFIXES

        path = _absolute(mesh_spec)
        if path.is_dir():
            raise MeshError(f"mesh path {path} is a directory, not a mesh file", "give the mesh file inside it, e.g. mesh.path=DIR/part.stl")
        if not path.is_file():
            raise MeshError(f"mesh file {path} does not exist", "check mesh.path, or pick a built-in shape (mesh=mushroom)")
        if path.suffix.lower() not in SUPPORTED_SUFFIXES:
            raise MeshError(
                f"unsupported mesh format '{path.suffix or path.name}' for {path.name}",
                f"convert it to one of {', '.join(SUPPORTED_SUFFIXES)}",
            )
        mesh_spec = str(path)
    mesh_name = cfg.mesh.name or (builtin[0] + ("2d" if builtin[1] == 2 else "") if builtin else Path(mesh_spec).stem)

    # Handles
    count = _integer(cfg.handles.count, "handles.count", 1, "ask for at least one handle")
    if cfg.handles.source is None:
        raise HandleError("no handles file is given (handles.path is not set)", "add handles.path=/path/to/rig.tgf, or use handles=auto")
    source = str(cfg.handles.source)
    if source not in ("default", "auto", "skeleton"):
        path = _absolute(source)
        if path.is_dir():
            raise HandleError(f"handles path {path} is a directory, not a handles file", "give the .tgf or .json file inside it")
        if not path.is_file():
            raise HandleError(f"handles file {path} does not exist", "check handles.path, or use handles=auto")
        if path.suffix.lower() not in (".json", ".tgf"):
            raise HandleError(f"handles file {path.name} is neither .json nor .tgf", "give a libigl .tgf or a handles.json")
        source = str(path)
    handles = HandleSpec(source=source, count=count)

    # Energy
    terms = []
    for name, term in cfg.energy.terms.items():
        if not term.enabled:
            continue
        factory = ENERGIES.get(str(name))  # unknown names fail here, listing the known ones
        weight = _number(term.weight, f"energy.terms.{name}.weight", low=0, fix="use a finite weight >= 0")
        params = dict(container["energy"]["terms"][name]["params"])
        _check_energy_params(str(name), factory, params)
        terms.append(TermSpec(str(name), weight, params))
    if not terms:
        raise ConfigError("every energy term is disabled", "enable at least one of: " + ", ".join(ENERGIES.names()))

    # Optimizer
    options = dict(container["optimizer"]["options"])
    try:
        optimizer = OPTIMIZERS.create(str(cfg.optimizer.name), **options)
    except TypeError as err:
        raise ConfigError(
            f"optimizer {cfg.optimizer.name!r} rejected its options ({err})", "check the names under optimizer.options"
        ) from None
    termination = Termination(max_evaluations=budget, max_seconds=max_seconds)
    restarts = _integer(cfg.optimizer.get("restarts", 1), "optimizer.restarts", 1, "run 1 or more independent searches, e.g. optimizer.restarts=3")
    if restarts > budget:
        raise ConfigError(
            f"optimizer.restarts={restarts} searches cannot share a budget of {budget} evaluations",
            f"lower optimizer.restarts, or raise budget to at least {restarts * 100}",
        )

    # Printer and bounds; a slicer profile is checked before any work (its threshold may set alpha_max)
    slicer_profile = None
    if cfg.printer.get("slicer_config") is not None:
        from supportless.experiments.measure.slicer_profile import load_profile

        slicer_profile = load_profile(_absolute(str(cfg.printer.slicer_config)))
    alpha_max = cfg.printer.alpha_max
    if alpha_max is None:
        from supportless.framework.problems.energy import DEFAULT_ALPHA_MAX

        alpha_max = slicer_profile.alpha_max if slicer_profile is not None and slicer_profile.alpha_max is not None else DEFAULT_ALPHA_MAX
    alpha_max = _number(
        alpha_max, "printer.alpha_max", low=0, high=90, open_low=True, open_high=True,
        fix="set printer.alpha_max between 0 and 90 degrees (45 is common)",
    )
    size_mm = cfg.printer.size_mm
    if size_mm is None and builtin is not None:
        from supportless.framework.problems.energy import DEFAULT_PRINT_SIZE_MM

        size_mm = DEFAULT_PRINT_SIZE_MM  # a built-in shape has no units of its own
    if size_mm is not None:  # None: a file at its own size, known once it is read (Settings.at_size)
        size_mm = _number(
            size_mm, "printer.size_mm", low=0, open_low=True, fix="give the part's printed size in mm (its largest extent), e.g. 50"
        )
    # The cache first: a file read here for its dimension is parsed once, for prepare too.
    cache = Cache(_absolute(cfg.cache.dir) if cfg.cache.dir else None, enabled=bool(cfg.cache.enabled))
    direction = None
    if cfg.printer.direction is not None:
        direction = Printer(tuple(float(v) for v in cfg.printer.direction), alpha_max).direction
        if builtin is not None:
            dim = builtin[1]
        else:
            # A file's dimension is known once it is read: read it now (only when a
            # direction is given) rather than after its volume mesh; through the
            # cache, so that prepare loads the parsed arrays instead of parsing again.
            from supportless.framework.meshes.mesh import load_mesh

            dim = load_mesh(mesh_spec, cache=cache).dim
        if len(direction) != dim:
            raise ConfigError(
                f"printer.direction {list(cfg.printer.direction)} has {len(direction)} components but {mesh_spec} is {dim}D",
                f"give printer.direction {dim} components, or printer.direction=null for the default",
            )
    max_angle = _number(cfg.bounds.max_angle_deg, "bounds.max_angle_deg", low=0, high=180, fix="use an angle in [0, 180] degrees")
    max_translation = _number(
        cfg.bounds.max_translation, "bounds.max_translation", low=0, fix="use a fraction of the bounding-box diagonal >= 0, e.g. 0.1"
    )
    _try_energy_params(terms, builtin[1] if builtin is not None else 3, alpha_max)
    if max_angle == 0 and max_translation == 0:
        raise ConfigError("bounds allow no motion (angle and translation both 0)", "give bounds.max_angle_deg or bounds.max_translation > 0")

    # Limits and the final judge
    limits = _limits(cfg.limits)
    top_k = cfg.select.slicer_top_k
    if top_k is None:
        from supportless.experiments.measure.slicer import slicer_available

        top_k = 4 if slicer_available() else 0
    top_k = _integer(top_k, "select.slicer_top_k", 0, "slice 0 (off) or more candidates, or null for the default")
    archive_size = _integer(cfg.select.archive, "select.archive", 1, "keep at least one candidate")
    turns = _integer(cfg.select.turns, "select.turns", 1, "slice at 1 or more turns about the print direction, e.g. 4")
    finalists = _integer(cfg.select.finalists, "select.finalists", 0, "slice 0 or more finalists at every turn, e.g. 2")
    candidates = _integer(
        cfg.orientation.candidates, "orientation.candidates", 1,
        "deform 1 or more placements, e.g. orientation.candidates=3 (1: only the orientation judged best alone)",
    )
    mode = Mode(cfg.mode)

    # Volume mesh, cache, outputs, resume
    volume_options = dict(container["volume"])
    volume_path = volume_options.pop("path", None)
    volume = VolumeOptions(**volume_options)
    if volume_path is not None:
        from supportless.experiments.replay import volume_mesh_file

        volume_path = volume_mesh_file(_absolute(str(volume_path)))
    output = cfg.output
    _integer(output.metrics_resolution, "output.metrics_resolution", 8, "use at least 8 columns")
    _integer(output.history_every, "output.history_every", 1, "write history at least every iteration count >= 1")
    _integer(output.checkpoint_every, "output.checkpoint_every", 1, "checkpoint every N >= 1 iterations")
    _number(output.snapshot_seconds, "output.snapshot_seconds", low=0, fix="use seconds >= 0")
    _number(output.log_seconds, "output.log_seconds", low=0, fix="use seconds >= 0")

    resume = None
    if cfg.resume is not None:
        resume = _absolute(str(cfg.resume))
        if resume.is_dir():
            resume = resume / CHECKPOINT_PKL
        if not resume.is_file():
            raise ConfigError(f"resume checkpoint {resume} does not exist", "give a checkpoint.pkl or the run directory that holds one")
        if not optimizer.supports_resume:
            raise ConfigError(f"optimizer {cfg.optimizer.name!r} cannot resume from a checkpoint", "resume a pso run, or set resume=null")
        resume = _read_checkpoint(resume, optimizer)
        if restarts > 1:
            raise ConfigError(
                f"resume continues one search, but optimizer.restarts={restarts} runs several",
                "resume with optimizer.restarts=1",
            )
        if mode is Mode.orient_deform and candidates > 1:
            raise ConfigError(
                f"resume continues one optimisation, but mode=orient_deform deforms {candidates} placements",
                "resume with the run's own mode: mode=deform, or mode=orient_deform orientation.candidates=1",
            )

    return Settings(
        mesh_spec=mesh_spec,
        mesh_name=str(mesh_name),
        handles=handles,
        volume=volume,
        volume_path=volume_path,
        restarts=restarts,
        cache=cache,
        terms=terms,
        energy_label=str(cfg.energy.label or "+".join(t.name for t in terms)),
        optimizer=optimizer,
        optimizer_name=str(cfg.optimizer.name),
        optimizer_label=str(cfg.optimizer.label or cfg.optimizer.name),
        termination=termination,
        direction=direction,
        alpha_max=alpha_max,
        max_angle_deg=max_angle,
        max_translation=max_translation,
        seed=seed,
        resume=resume,
        mode=mode,
        orientation_candidates=candidates,
        orientation_term=orientation_term(terms),
        limits=limits,
        slicer_top_k=top_k,
        archive_size=archive_size,
        size_mm=size_mm,
        pivot=Pivot(cfg.handles.pivot).value,
        slicer_turns=turns,
        slicer_finalists=finalists,
        slicer_profile=slicer_profile,
        alpha_explicit=cfg.printer.alpha_max is not None,
    )


def _limits(node: Any):
    """framework.problems.limits.Limits of the ``limits`` block, its errors in config terms."""
    from supportless.framework.problems.limits import Limits

    values = {}
    for name in ("hausdorff", "volume", "stretch", "strain", "overlap"):
        value = node[name]
        if value is not None:
            value = _number(value, f"limits.{name}", low=0, open_low=True, fix=f"give limits.{name} a positive value, or limits.{name}=null to switch it off")
        values[name] = value
    quantile = _number(
        node.strain_quantile, "limits.strain_quantile", low=0, high=1, open_low=True,
        fix="give limits.strain_quantile in (0, 1], e.g. 0.99 (1: the largest surface strain)",
    )
    if not isinstance(node.inverted, bool):
        raise ConfigError(f"limits.inverted = {node.inverted!r} is not true or false", "set limits.inverted=true (forbid inverted elements) or false")
    return Limits(**values, strain_quantile=quantile, inverted=bool(node.inverted))


def _read_checkpoint(path: Path, optimizer) -> Any:
    """The checkpoint at ``path``, checked against the configured optimizer (a pickle: trusted files only)."""
    from supportless.optimizers import load_checkpoint

    try:
        checkpoint = load_checkpoint(path)
    except SupportlessError:
        raise
    except Exception as err:  # a truncated or foreign file fails to unpickle in many ways
        raise ConfigError(
            f"resume checkpoint {path} is not readable ({type(err).__name__})",
            "give the checkpoint.pkl of a finished or interrupted pso run",
        ) from None
    if checkpoint.optimizer != optimizer.registry_name or checkpoint.options != optimizer.options_dict():
        raise ConfigError(
            f"checkpoint {path} was written by {checkpoint.optimizer} with options {checkpoint.options}, not by {optimizer.describe()}",
            "resume with the optimizer and options of the run that wrote it",
        )
    return checkpoint


