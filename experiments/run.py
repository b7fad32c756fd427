"""The Hydra app: one run is mesh -> problem -> optimisation -> files.

``supportless run [overrides]`` (or ``python -m supportless.experiments.run``) runs it once;
``supportless run -m [sweeps]`` runs a sweep through Hydra's launcher. Each run
writes into its Hydra output directory, every file atomically (written aside,
then renamed) except history.jsonl, which grows one flushed line per iteration
(readers skip a torn last line):

================  ==============================================================
result.json       objective, every term and the outcome metrics before and after,
                  x, seed, evaluations, seconds, status, package versions, config
history.jsonl     one line of scalars per iteration
rest.stl          the input at full resolution, on the plate
deformed.stl/obj  the result at full resolution, on the plate
handles.json      the handles used (framework.handles format)
before.png        the rest shape, risky facets red; after.png the result
convergence.png   objective and terms against evaluations
checkpoint.pkl    (pso) resume with ``resume=<this run's directory>``
error.json        only when the run failed or was interrupted: the error, so a report lists it
================  ==============================================================

While optimising, result.json holds the best point so far (status ``running``),
so even a run killed with SIGKILL leaves its best-so-far x. Ctrl-C and SIGTERM
end the optimisation early and still write every file (status ``interrupted``).
"""

from __future__ import annotations

import contextlib
import inspect
import logging
import math
import os
import platform
import signal
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Iterator

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf

from supportless.experiments import schema
from supportless.experiments.outputs import write_json, write_obj, write_stl
from supportless.framework.errors import ConfigError, HandleError, MeshError, SupportlessError

log = logging.getLogger("supportless")

RESULT_FORMAT = 1
VERSIONED_PACKAGES = (
    "supportless",
    "numpy",
    "scipy",
    "nlopt",
    "libigl",
    "trimesh",
    "pytetwild",
    "numba",
    "hydra-core",
    "omegaconf",
    "matplotlib",
)

schema.register_configs()


# --------------------------------------------------------------------------- validation


@dataclass
class Settings:
    """A validated configuration, as the framework's own objects."""

    mesh_spec: str
    mesh_name: str
    handles: Any  # framework.pipeline.HandleSpec
    volume: Any  # framework.volume.VolumeOptions
    cache: Any  # framework.cache.Cache
    terms: list  # [framework.pipeline.TermSpec]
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
    mode: Any = None  # experiments.schema.Mode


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
    from supportless.framework.energy import EnergyContext, Printer
    from supportless.framework.handles import Handles
    from supportless.framework.rig import Rig
    from supportless.framework.solid import Solid, boundary_facets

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

    Composition already checked names and types against :mod:`experiments.schema`;
    this checks ranges, registered names, files and optimizer options.

    Raises
    ------
    SupportlessError
        (ConfigError, MeshError, HandleError) naming the key and the fix.
    """
    from supportless.experiments.shortcut import check_paths_are_used
    from supportless.framework.cache import Cache
    from supportless.framework.energy import Printer
    from supportless.framework.mesh import parse_builtin_spec
    from supportless.framework.pipeline import HandleSpec, TermSpec
    from supportless.framework.registry import ENERGIES, OPTIMIZERS
    from supportless.framework.shapes import builtin_names
    from supportless.framework.volume import VolumeOptions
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
        from supportless.framework.mesh import SUPPORTED_SUFFIXES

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
    if source not in ("default", "auto"):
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

    # Printer and bounds
    alpha_max = _number(
        cfg.printer.alpha_max, "printer.alpha_max", low=0, high=90, open_low=True, open_high=True,
        fix="set printer.alpha_max between 0 and 90 degrees (45 is common)",
    )
    direction = None
    if cfg.printer.direction is not None:
        direction = Printer(tuple(float(v) for v in cfg.printer.direction), alpha_max).direction
        if builtin is not None:
            dim = builtin[1]
        else:
            # A file's dimension is known once it is read: read it now (a second, cheap
            # read, only when a direction is given) rather than after its volume mesh.
            from supportless.framework.mesh import load_mesh

            dim = load_mesh(mesh_spec).dim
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

    # Volume mesh, cache, outputs, resume
    volume = VolumeOptions(**container["volume"])
    output = cfg.output
    _integer(output.metrics_resolution, "output.metrics_resolution", 8, "use at least 8 columns")
    _integer(output.history_every, "output.history_every", 1, "write history at least every iteration count >= 1")
    _integer(output.checkpoint_every, "output.checkpoint_every", 1, "checkpoint every N >= 1 iterations")
    _number(output.snapshot_seconds, "output.snapshot_seconds", low=0, fix="use seconds >= 0")
    _number(output.log_seconds, "output.log_seconds", low=0, fix="use seconds >= 0")
    cache = Cache(_absolute(cfg.cache.dir) if cfg.cache.dir else None, enabled=bool(cfg.cache.enabled))

    resume = None
    if cfg.resume is not None:
        resume = _absolute(str(cfg.resume))
        if resume.is_dir():
            resume = resume / "checkpoint.pkl"
        if not resume.is_file():
            raise ConfigError(f"resume checkpoint {resume} does not exist", "give a checkpoint.pkl or the run directory that holds one")
        if not optimizer.supports_resume:
            raise ConfigError(f"optimizer {cfg.optimizer.name!r} cannot resume from a checkpoint", "resume a pso run, or set resume=null")
        resume = _read_checkpoint(resume, optimizer)

    return Settings(
        mesh_spec=mesh_spec,
        mesh_name=str(mesh_name),
        handles=handles,
        volume=volume,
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
        mode=schema.Mode(cfg.mode),
    )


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


class SweepRefused(BaseException):
    """A sweep's first job failed validation; ``error`` is the SupportlessError.

    A BaseException because Hydra turns an Exception raised by a callback
    into a warning and carries on launching.
    """

    def __init__(self, error: SupportlessError):
        super().__init__(str(error))
        self.error = error


class CheckFirstJob:
    """Hydra callback: before a sweep launches (perhaps dozens of cluster jobs),
    compose its first job's configuration and validate it.

    A bad value that every job shares (``-m budget=0 seed=0,1,2``) then fails
    in one line before anything is submitted (:class:`SweepRefused`); values
    that only some jobs take are still checked by each job itself.
    """

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        from hydra import compose
        from hydra.core.override_parser.overrides_parser import OverridesParser

        # The basic sweeper's order: the preset's sweeper.params, then the command line.
        params = [f"{k}={v}" for k, v in (config.hydra.sweeper.get("params") or {}).items()]
        task = [str(o) for o in config.hydra.overrides.task]
        first = []
        for override in OverridesParser.create().parse_overrides(params + task):
            if override.is_sweep_override():
                first.append(f"{override.get_key_element()}={next(iter(override.sweep_string_iterator()))}")
            else:
                first.append(override.input_line)
        cfg = compose(config_name=kwargs.get("config_name") or "config", overrides=first)
        try:
            validate(cfg)
        except SupportlessError as err:
            raise SweepRefused(type(err)(f"{err.problem} (in the sweep's first job; nothing was launched)", err.fix)) from None

    # Hydra calls these on every callback object.
    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        return None

    def on_run_end(self, config: DictConfig, **kwargs: Any) -> None:
        return None

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        return None

    def on_job_start(self, config: DictConfig, **kwargs: Any) -> None:
        return None

    def on_job_end(self, config: DictConfig, job_return: Any, **kwargs: Any) -> None:
        return None


# --------------------------------------------------------------------------- signals


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (``kill``, a cluster's preemption) raises KeyboardInterrupt, like Ctrl-C.

    The optimizers turn KeyboardInterrupt into an "interrupted" result with the
    best point so far, so a killed run still writes its files.
    """
    if not _main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def deferred_interrupts() -> Iterator[list[int]]:
    """Hold Ctrl-C and SIGTERM while the final files are written; yield the held signals."""
    pending: list[int] = []
    if not _main_thread():
        yield pending
        return

    def handler(signum, frame):
        pending.append(signum)

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield pending
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


# --------------------------------------------------------------------------- progress


class ProgressReporter:
    """Callback: a tqdm bar (iteration, best value, evaluations/s) on a terminal,
    a log line every few seconds otherwise, nothing when ``mode == "off"``."""

    def __init__(self, total: int, mode: str, log_seconds: float, label: str):
        if mode == "auto":
            mode = "bar" if sys.stderr.isatty() else "log"
        self.mode = mode
        self.total = total
        self.log_seconds = log_seconds
        self.label = label
        self._bar = None
        self._last_nfev = 0
        self._last_log = -math.inf
        if mode == "bar":
            from tqdm import tqdm

            self._bar = tqdm(total=total, unit="eval", desc=label, dynamic_ncols=True, file=sys.stderr, leave=True)

    def __call__(self, info) -> None:
        if self.mode == "off":
            return None
        if self._bar is not None:
            self._bar.update(info.nfev - self._last_nfev)
            self._bar.set_postfix(it=info.iteration, best=f"{info.best:.5g}", refresh=False)
        elif info.seconds - self._last_log >= self.log_seconds:
            self._last_log = info.seconds
            rate = info.nfev / info.seconds if info.seconds > 0 else float("nan")
            log.info(
                "%s: iteration %d, %d/%d evaluations, best %.6g, %.0f evaluations/s",
                self.label, info.iteration, info.nfev, self.total, info.best, rate,
            )
        self._last_nfev = info.nfev
        return None

    def close(self, result=None) -> None:
        if self._bar is not None:
            if result is not None:
                self._bar.update(max(0, result.nfev - self._last_nfev))
            self._bar.close()
            self._bar = None
        elif self.mode == "log" and result is not None:
            log.info("%s: %s after %d evaluations, best %.6g", self.label, result.status, result.nfev, result.fun)


class Snapshot:
    """Callback: rewrite result.json with the best point so far, at most every few seconds."""

    def __init__(self, record: "RunRecord", every_seconds: float):
        self.record = record
        self.every_seconds = every_seconds
        self._last = -math.inf

    def __call__(self, info) -> None:
        if info.seconds - self._last < self.every_seconds:
            return None
        self._last = info.seconds
        self.record.write_partial(info)
        return None


# --------------------------------------------------------------------------- records


def package_versions() -> dict[str, str | None]:
    versions: dict[str, str | None] = {"python": platform.python_version(), "platform": platform.platform()}
    for name in VERSIONED_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def _hydra_overrides() -> list[str]:
    try:
        from hydra.core.hydra_config import HydraConfig

        return list(HydraConfig.get().overrides.task)
    except ValueError:
        return []


class RunRecord:
    """What result.json and error.json hold, built up as the run goes."""

    def __init__(self, out_dir: Path, cfg: DictConfig):
        self.out_dir = out_dir
        self.started = time.time()
        try:
            self.config = OmegaConf.to_container(cfg, resolve=True)
        except Exception:  # an unresolvable config is itself the error being recorded
            self.config = OmegaConf.to_container(cfg, resolve=False)
        self.overrides = _hydra_overrides()
        self.base: dict[str, Any] = {
            "format": RESULT_FORMAT,
            "overrides": self.overrides,
            "versions": package_versions(),
            "config": self.config,
        }

    def update(self, **fields: Any) -> None:
        self.base.update(fields)

    def write_partial(self, info) -> None:
        data = dict(self.base)
        data.update(
            status="running",
            message=f"best so far after {info.nfev} evaluations (the run is still going, or was killed)",
            success=False,
            x=np.asarray(info.best_x, float),
            evaluations=info.nfev,
            iterations=info.iteration,
            seconds=info.seconds,
        )
        data["objective"] = {**self.base.get("objective", {}), "after": info.best}
        data["terms"] = {**self.base.get("terms", {}), "after": dict(info.best_terms)}
        write_json(self.out_dir / "result.json", data)

    def write_result(self, **fields: Any) -> None:
        data = dict(self.base)
        data.update(fields)
        data["total_seconds"] = time.time() - self.started
        write_json(self.out_dir / "result.json", data)

    def write_error(self, error: BaseException) -> None:
        interrupted = isinstance(error, KeyboardInterrupt)
        data = {
            "format": RESULT_FORMAT,
            "status": "interrupted" if interrupted else "failed",
            "error": "interrupted (Ctrl-C or SIGTERM)" if interrupted else " ".join(str(error).split()) or type(error).__name__,
            "type": type(error).__name__,
            "traceback": None if isinstance(error, (SupportlessError, KeyboardInterrupt)) else traceback.format_exc(),
            "seconds": time.time() - self.started,
            "overrides": self.overrides,
            "config": self.config,
            "versions": self.base.get("versions"),
        }
        write_json(self.out_dir / "error.json", data)


# --------------------------------------------------------------------------- the run


def _split_metrics(flat: dict[str, float]) -> dict[str, dict[str, float]]:
    """outcome_metrics' flat dict -> {"before": rest values, "after": deformed values}."""
    before = {k[len("rest_"):]: v for k, v in flat.items() if k.startswith("rest_")}
    after = {k: v for k, v in flat.items() if not k.startswith("rest_")}
    return {"before": before, "after": after}


def measure(problem, x: np.ndarray, alpha_max: float, resolution: int, rest_V: np.ndarray | None = None) -> dict[str, dict[str, float]]:
    """Outcome metrics of the rest shape and of the result, as {"before", "after"}."""
    return _split_metrics(outcome_flat(problem, x, alpha_max, resolution, rest_V))


def outcome_flat(problem, x: np.ndarray, alpha_max: float, resolution: int = 256, rest_V: np.ndarray | None = None) -> dict[str, float]:
    """experiments.metrics.outcome_metrics of the result at ``x`` against the
    rest shape ``rest_V`` (default the problem's own; an oriented problem's
    shape as given), with the proxy's self-overlap volume."""
    from supportless.experiments.metrics import outcome_metrics
    from supportless.framework.registry import ENERGIES
    from supportless.framework.solid import boundary_facets

    faces = problem.output.faces
    rest_V = problem.rest()[0] if rest_V is None else rest_V
    deformed_V, _ = problem.deform(x)
    facets = faces if problem.dim == 3 else boundary_facets(faces)
    overlap = rest_overlap = None
    if "intersection" in ENERGIES:
        # The proxy surface's self-overlap, unnormalised (a volume), of the result and
        # of the rest pose, also when the intersection term is not part of the objective.
        meter = ENERGIES.create("intersection", problem.context, normalize=False)
        rest_x = problem.rest_point()
        overlap, rest_overlap = (float(v) for v in meter(problem.batch(np.stack([np.asarray(x, float), rest_x]))))
    solid = problem.rig.solid
    flat = outcome_metrics(
        rest_V,
        deformed_V,
        facets,
        problem.printer.up,
        alpha_max,
        elements=solid.elements,
        rest_volume_vertices=solid.vertices,
        deformed_volume_vertices=problem.deform_volume(x),
        self_intersection=overlap,
        rest_self_intersection=rest_overlap,
        resolution=resolution,
    )
    return flat


def slicer_metrics(problem, x: np.ndarray, alpha_max: float, rest_V: np.ndarray | None = None) -> dict[str, dict[str, Any]]:
    """PrusaSlicer's support filament for the rest shape and the result, at one scale
    (experiments.slicer); NaN values and a message when the slicer is missing."""
    from supportless.experiments.slicer import slicer_metrics as measure_slicer

    faces = problem.output.faces
    rest_V = problem.rest()[0] if rest_V is None else rest_V
    deformed_V, _ = problem.deform(x)
    flat = measure_slicer(rest_V, deformed_V, faces, problem.printer.up, alpha_max)
    split = _split_metrics({k: v for k, v in flat.items() if k != "slicer_message"})
    split["message"] = flat.get("slicer_message")
    return split


def execute(cfg: DictConfig, out_dir: Path) -> dict[str, Any]:
    """Run one configuration and write its files into ``out_dir``."""
    from supportless.experiments.print_direction import with_direction_notice
    from supportless.framework.energy import Printer
    from supportless.framework.handles import write_handles
    from supportless.framework.pipeline import build_problem, prepare
    from supportless.optimizers import CheckpointWriter, HistoryWriter, Status

    out_dir.mkdir(parents=True, exist_ok=True)
    record = RunRecord(out_dir, cfg)
    # SIGTERM (a cluster's preemption) becomes an interrupted run in every phase,
    # the tetrahedralization and the weight solve included, not only the optimisation.
    signals = contextlib.ExitStack()
    signals.enter_context(sigterm_as_interrupt())
    try:
        settings = validate(cfg)
        # Any checkpoint to resume from is in memory now.
        _clear_previous_outputs(out_dir)
        started = time.perf_counter()
        prepared = prepare(settings.mesh_spec, handles=settings.handles, volume=settings.volume, cache=settings.cache)
        for notice in prepared.notices:
            log.warning("%s: %s", settings.mesh_name, notice)
        dim = prepared.rig.dim
        printer = (
            Printer(settings.direction, settings.alpha_max)
            if settings.direction is not None
            else Printer.default(dim, settings.alpha_max)
        )
        prepared = with_direction_notice(prepared, settings.mesh_spec, printer.direction, label=settings.mesh_name, logger=log)
        def problem_for(rigged):
            return build_problem(
                rigged,
                printer=printer,
                terms=settings.terms,
                max_angle_deg=settings.max_angle_deg,
                max_translation=settings.max_translation,
            )

        problem = problem_for(prepared)
        # Outcomes (and the objective "before") are of the shape as given, whatever the mode.
        reference_V = problem.rest()[0]
        x_rest = problem.rest_point()
        total0, terms0 = problem.evaluate_terms(x_rest[None])
        orientation = None
        termination = settings.termination
        orientation_seconds = 0.0
        if settings.mode != schema.Mode.deform:
            from supportless.framework.pipeline import orient

            clock = time.perf_counter()
            prepared, orientation = orient(prepared, printer, terms=settings.terms, seed=settings.seed)
            orientation_seconds = time.perf_counter() - clock
            log.info("%s: %s (%d evaluations)", settings.mesh_name, prepared.notices[-1], orientation.evaluations)
            problem = problem_for(prepared)
            if settings.mode == schema.Mode.orient_deform:
                termination = _after_orientation(termination, orientation.evaluations)
        prepare_seconds = time.perf_counter() - started
        rig = problem.rig
        log.info(
            "%s: %dD, %d volume vertices, %d elements, %d handles, %d parameters; prepared in %.1f s",
            settings.mesh_name, dim, len(rig.solid.vertices), len(rig.solid.elements), len(rig.handles),
            problem.num_parameters, prepare_seconds,
        )
        rest_V, faces = reference_V, problem.output.faces
        if cfg.output.meshes:
            write_stl(out_dir / "rest.stl", rest_V, faces, header=f"supportless rest {settings.mesh_name}")
        write_handles(out_dir / "handles.json", rig.handles)
        weights = {t.name: t.weight for t in settings.terms}
        record.update(
            mesh={
                "spec": settings.mesh_spec,
                "name": settings.mesh_name,
                "dim": dim,
                "output_vertices": len(rest_V),
                "output_faces": len(faces),
                "volume_vertices": len(rig.solid.vertices),
                "volume_elements": len(rig.solid.elements),
                "handles": len(rig.handles),
            },
            printer={"direction": list(printer.direction), "alpha_max": printer.alpha_max},
            optimizer={"name": settings.optimizer_name, "label": settings.optimizer_label, "description": settings.optimizer.describe()},
            energy={"label": settings.energy_label, "weights": weights},
            seed=settings.seed,
            budget=settings.termination.max_evaluations,
            prepare_seconds=prepare_seconds,
            objective={"before": float(total0[0])},
            terms={"before": {k: float(v[0]) for k, v in terms0.items()}},
            notices=list(prepared.notices),
            mode=settings.mode.value,
            orientation=None if orientation is None else {**orientation.as_dict(), "seconds": orientation_seconds},
        )

        label = f"{settings.mesh_name}/{settings.optimizer_label}/seed {settings.seed}"
        mode = schema.Progress(cfg.output.progress).value
        progress = ProgressReporter(termination.max_evaluations, mode, cfg.output.log_seconds, label)
        history: list[dict] = []

        def remember(info) -> None:
            if info.iteration % cfg.output.history_every == 0:
                history.append({"nfev": info.nfev, "best": info.best, "mean": info.mean, "terms": dict(info.best_terms)})

        callbacks = [
            HistoryWriter(out_dir / "history.jsonl", every=cfg.output.history_every),
            remember,
            Snapshot(record, cfg.output.snapshot_seconds),
            progress,
        ]
        if settings.optimizer.supports_resume:
            callbacks.insert(1, CheckpointWriter(out_dir / "checkpoint.pkl", every=cfg.output.checkpoint_every))
        if settings.mode == schema.Mode.orient:
            result = _orientation_only(problem, orientation, orientation_seconds)
        else:
            result = settings.optimizer.minimize(
                problem,
                problem.lower,
                problem.upper,
                termination=termination,
                seed=settings.seed,
                callbacks=callbacks,
                resume=settings.resume,
            )

        with deferred_interrupts() as pending:
            # orient_deform: the orientation search is part of the run's evaluations and time.
            searched = (orientation.evaluations, orientation_seconds) if settings.mode == schema.Mode.orient_deform else (0, 0.0)
            outcome = _finish(cfg, out_dir, record, settings, problem, result, history, weights, rest_V, searched)
        if result.status == Status.INTERRUPTED or pending:
            raise KeyboardInterrupt(f"interrupted; the best result so far is in {out_dir}")
        if result.status == Status.ERROR and result.exception is not None:
            raise result.exception
        return outcome
    except BaseException as error:
        record.write_error(error)
        raise
    finally:
        signals.close()


# The files a run writes into its folder; those of an earlier run there go first.
RUN_FILES = (
    "result.json", "error.json", "history.jsonl", "checkpoint.pkl", "handles.json", "rest.stl",
    "deformed.stl", "deformed.obj", "before.png", "after.png", "convergence.png",
)


def _clear_previous_outputs(out_dir: Path) -> None:
    """Remove another run's files from a reused folder (a fixed hydra.run.dir, or two
    runs started within one second), so none of them passes for this run's."""
    for name in RUN_FILES:
        (out_dir / name).unlink(missing_ok=True)


def _after_orientation(termination, used: int):
    """The deformation's share of the budget once the orientation search has used ``used``
    evaluations: ``budget`` counts every evaluation of the run, in every mode."""
    import dataclasses

    if termination.max_evaluations is None:
        return termination
    left = termination.max_evaluations - used
    if left < 1:
        raise ConfigError(
            f"budget = {termination.max_evaluations} is spent by the orientation search alone ({used} evaluations)",
            f"raise budget above {used}, or use mode=orient",
        )
    return dataclasses.replace(termination, max_evaluations=left)


def _orientation_only(problem, orientation, seconds: float):
    """The result of mode=orient: the turned shape itself, x = 0 on the turned rig."""
    from supportless.optimizers import OptimizeResult, Status

    x = np.zeros(problem.num_parameters)
    total, terms = problem.evaluate_terms(x[None])
    return OptimizeResult(
        x=x, fun=float(total[0]), terms={k: float(v[0]) for k, v in terms.items()},
        nfev=orientation.evaluations, nit=0, seconds=seconds, status=Status.CONVERGED,
        message="orientation only: the best rigid rotation, no deformation", success=True,
    )


def _finish(cfg, out_dir, record, settings, problem, result, history, weights, rest_V, searched=(0, 0.0)) -> dict[str, Any]:
    """Evaluate, measure, draw and write everything about the result."""
    from supportless.experiments import render

    x = np.asarray(result.x, float)
    total, terms = problem.evaluate_terms(x[None])
    deformed_V, faces = problem.deform(x)
    files = [name for name in ("result.json", "history.jsonl", "handles.json") if name == "result.json" or (out_dir / name).exists()]
    if cfg.output.meshes:
        write_stl(out_dir / "deformed.stl", deformed_V, faces, header=f"supportless deformed {settings.mesh_name}")
        write_obj(out_dir / "deformed.obj", deformed_V, faces, comment=f"supportless deformed {settings.mesh_name}")
        files += ["rest.stl", "deformed.stl", "deformed.obj"]
    warnings: list[str] = []

    def attempt(what: str, action):
        # The optimisation result is already in hand: a failing measurement or
        # picture is recorded as a warning instead of losing the run.
        try:
            return action()
        except Exception as err:  # noqa: BLE001 - reported in result.json and the log
            message = f"{what} failed: {type(err).__name__}: {' '.join(str(err).split())}"
            log.warning(message)
            warnings.append(message)
            return None

    metrics = None
    if cfg.output.metrics:
        metrics = attempt("outcome metrics", lambda: measure(problem, x, settings.alpha_max, cfg.output.metrics_resolution, rest_V))
    slicer = None
    if cfg.output.slicer:
        slicer = attempt("slicer", lambda: slicer_metrics(problem, x, settings.alpha_max, rest_V))
        if slicer and slicer.get("message"):
            log.warning("slicer: %s", slicer["message"])
    if cfg.output.renders:
        up = problem.printer.up
        title = f"{settings.mesh_name}"
        pictures = {
            "before.png": lambda: render.render_shape(out_dir / "before.png", rest_V, faces, up, settings.alpha_max, f"{title}: rest"),
            "after.png": lambda: render.render_shape(
                out_dir / "after.png", deformed_V, faces, up, settings.alpha_max,
                f"{title}: {settings.optimizer_label}, seed {settings.seed}, {result.nfev} evaluations",
            ),
            "convergence.png": lambda: render.plot_convergence(
                out_dir / "convergence.png", history, f"{title}: {settings.optimizer_label}, seed {settings.seed}", weights
            ),
        }
        for name, draw in pictures.items():
            attempt(name, draw)
            if (out_dir / name).exists():
                files.append(name)
    if (out_dir / "checkpoint.pkl").exists():
        files.append("checkpoint.pkl")
    record.write_result(
        status=str(result.status),
        message=result.message,
        success=bool(result.success),
        x=x,
        # Every evaluation and second of the search, with those spent before the optimiser (``searched``).
        evaluations=result.nfev + searched[0],
        iterations=result.nit,
        seconds=result.seconds + searched[1],
        objective={**record.base["objective"], "after": float(total[0])},
        terms={**record.base["terms"], "after": {k: float(v[0]) for k, v in terms.items()}},
        metrics=metrics,
        slicer=slicer,
        warnings=warnings,
        files=files,
    )
    summary = _summary_line(settings, record.base["objective"]["before"], float(total[0]), metrics, result)
    print(summary, flush=True)
    print(f"outputs: {out_dir}", flush=True)
    return {"status": str(result.status), "objective": float(total[0]), "dir": str(out_dir)}


def _summary_line(settings, before: float, after: float, metrics, result) -> str:
    text = (
        f"{settings.mesh_name} / {settings.optimizer_label} / seed {settings.seed}: objective {before:.5g} -> {after:.5g}, "
        f"{result.nfev} evaluations in {result.seconds:.1f} s ({result.status})"
    )
    if metrics:
        b, a = metrics["before"], metrics["after"]
        text += (
            f"; support volume {b.get('support_volume', float('nan')):.4g} -> {a.get('support_volume', float('nan')):.4g}"
            f" ({-100 * a.get('support_reduction', float('nan')):+.1f}%), distortion (Hausdorff) "
            f"{100 * a.get('hausdorff_rel', float('nan')):.2f}% of the diagonal"
        )
    return text


def output_dir() -> Path:
    """This job's output directory (Hydra's runtime.output_dir; the cwd outside Hydra)."""
    try:
        from hydra.core.hydra_config import HydraConfig

        return Path(HydraConfig.get().runtime.output_dir)
    except ValueError:
        return Path.cwd()


_failure: list[BaseException] = []


def take_failure() -> BaseException | None:
    """The input error of the last single run, if it failed (see :func:`main`)."""
    return _failure.pop() if _failure else None


def _multirun() -> bool:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    try:
        return HydraConfig.get().mode == RunMode.MULTIRUN
    except ValueError:
        return False


def _joblib_job() -> bool:
    """True for a job of a sweep run by the joblib launcher (in a loky worker)."""
    from hydra.core.hydra_config import HydraConfig

    try:
        return _multirun() and "joblib" in str(HydraConfig.get().launcher.get("_target_", "")).lower()
    except ValueError:
        return False


def execute_in_child(cfg: DictConfig, out_dir: Path) -> dict[str, Any]:
    """:func:`execute` in a forked child process; a child that dies is a failed run.

    joblib's loky pool cannot survive the death of a worker: a job killed by
    the out-of-memory killer or ``kill -9`` would abort the whole sweep and
    take the other running jobs with it. The worker therefore only waits here
    while a child does the work. A child ended by a signal leaves its
    best-so-far result.json (status ``running``) and checkpoint; the worker
    adds error.json and raises, so the launcher marks this job failed and the
    other jobs go on.
    """
    import pickle

    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: run, send the outcome, leave without cleanup handlers
        os.close(read_end)
        try:
            try:
                outcome: tuple[str, Any] = ("ok", execute(cfg, out_dir))
            except BaseException as err:  # noqa: BLE001 - handed to the parent
                outcome = ("error", err)
            try:
                payload = pickle.dumps(outcome)
            except Exception:  # an exception that cannot be pickled: keep its text
                error = outcome[1]
                payload = pickle.dumps(("error", RuntimeError(f"{type(error).__name__}: {error}")))
            with os.fdopen(write_end, "wb") as stream:
                stream.write(payload)
        finally:
            for stream in (sys.stdout, sys.stderr):
                with contextlib.suppress(Exception):
                    stream.flush()
            os._exit(0)
    os.close(write_end)
    with os.fdopen(read_end, "rb") as stream:
        payload = stream.read()
    _, status = os.waitpid(pid, 0)
    code = os.waitstatus_to_exitcode(status)
    try:
        kind, value = pickle.loads(payload) if payload else (None, None)
    except Exception:  # a half-written outcome: the child died while sending it
        kind, value = None, None
    if kind == "ok":
        return value
    if kind == "error":
        raise value
    how = f"signal {signal.Signals(-code).name}" if code < 0 else f"exit status {code}"
    error = SupportlessError(
        f"the run's process ended with {how} before it finished (killed, or out of memory); "
        "result.json holds its best point so far",
        f"run it again; a pso run continues from its checkpoint with resume={out_dir}",
    )
    RunRecord(out_dir, cfg).write_error(error)
    raise error


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> dict[str, Any] | None:
    """The Hydra task: one run.

    Bad input in a single run is handed to the command line (:func:`take_failure`)
    instead of raised, so that Hydra adds no report of its own and the user sees
    one line. In a sweep it is raised: the launcher marks the job failed, the
    other jobs go on, and the sweep exits with the error at the end.
    """
    from omegaconf.errors import OmegaConfBaseException

    _failure.clear()
    out_dir = output_dir()
    try:
        if _joblib_job() and hasattr(os, "fork"):
            return execute_in_child(cfg, out_dir)
        return execute(cfg, out_dir)
    except (SupportlessError, OmegaConfBaseException) as err:
        if _multirun():
            log.error("error: %s (run %s; see error.json)", " ".join(str(err).split()), out_dir)
            raise
        _failure.append(err)
        return None


if __name__ == "__main__":
    from supportless.experiments.cli import main as cli_main

    sys.exit(cli_main(["run", *sys.argv[1:]]))
