"""The Hydra app and its command: one run is config -> prepared shape -> solve -> files.

The run validates its config (:mod:`.validate`), prepares the shape, solves it
in its mode (:mod:`.solve`, the path the benchmarks take too), measures the
outcome (:mod:`.measure`) and writes its record (:mod:`.record`); this module
strings those together, and holds the Hydra task and ``supportless run``'s
one-line errors.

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
handles.json      the handles used (framework.rigging.handles format), in the input's frame
volume.npz        the volume mesh used (fTetWild's differs every call): with
                  handles.json, ``volume.path=<this folder> handles=file
                  handles.path=<this folder>/handles.json`` repeats the run exactly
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
import logging
import os
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import hydra
import numpy as np
from omegaconf import DictConfig

from supportless.experiments import outputs, schema
from supportless.experiments.config_errors import config_terms, in_config_terms
from supportless.experiments.isolation import execute_in_child, joblib_job, multirun
from supportless.experiments.judged import judged_slicer_outcome, shares_text
from supportless.experiments.progress import ProgressReporter
from supportless.experiments.measure.outcome import AFTER, BEFORE
from supportless.experiments.record import METRICS_SECTION, SLICER_SECTION, RunRecord, Snapshot, clear_previous_outputs
from supportless.experiments.signals import deferred_interrupts, sigterm_as_interrupt
from supportless.experiments.validate import validate
from supportless.framework.errors import SupportlessError
from supportless.framework.problems.limits import describe as describe_limits

log = logging.getLogger("supportless")

schema.register_configs()


def execute(cfg: DictConfig, out_dir: Path) -> dict[str, Any]:
    """Run one configuration and write its files into ``out_dir``."""
    from supportless.experiments.joint import turn_in_words
    from supportless.experiments.print_direction import with_direction_notice
    from supportless.experiments.solve import Budget, plan
    from supportless.framework.problems.pipeline import prepare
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
        clear_previous_outputs(out_dir)
        started = time.perf_counter()
        prepared = prepare(settings.mesh_spec, handles=settings.handles, volume=settings.volume, cache=settings.cache, **_volume_source(settings))
        # What a replay needs, written before the optimisation: volume.path=<this folder> handles=file.
        _write_run_inputs(out_dir, prepared, record)
        for notice in prepared.notices:
            log.warning("%s: %s", settings.mesh_name, config_terms(notice))
        dim = prepared.rig.dim
        if settings.size_mm is None:
            settings = settings.at_size(_own_size(prepared, settings, dim))
        spec = settings.problem_spec(dim)
        printer = spec.printer
        prepared = with_direction_notice(prepared, settings.mesh_spec, printer.direction, label=settings.mesh_name, logger=log)
        given = spec.build(prepared)
        # Outcomes (and the objective "before") are of the shape as given, whatever the mode.
        rest_V = given.rest()[0]
        total0, terms0 = given.evaluate_terms(given.rest_point()[None])
        # `budget` counts every evaluation of the run, the orientation search's included.
        judge = _judge(settings, printer, dim, rest_V)
        solving = plan(
            prepared, spec, settings.mode, Budget(settings.termination, shared=True),
            seed=settings.seed, orientation_term=settings.orientation_term, problem=given, judge=judge,
            candidates=settings.orientation_candidates,
        )
        problem, oriented = solving.problem, solving.oriented
        if oriented is not None:
            log.info("%s: %s (%d evaluations)", settings.mesh_name, oriented.prepared.notices[-1], oriented.evaluations)
        if solving.placements:
            log.info(
                "%s: deforming %d placements, then the slicer judges them together (orientation.candidates=%d): %s",
                settings.mesh_name, len(solving.placements), settings.orientation_candidates,
                "; ".join(f"{p.label}: {turn_in_words(p.orientation.rotation, printer.up)}" for p in solving.placements),
            )
        prepare_seconds = time.perf_counter() - started
        rig = problem.rig
        log.info(
            "%s: %dD, %d volume vertices, %d elements, %d handles, %d parameters; prepared in %.1f s",
            settings.mesh_name, dim, len(rig.solid.vertices), len(rig.solid.elements), len(rig.handles),
            problem.num_parameters, prepare_seconds,
        )
        faces = problem.output.faces
        if cfg.output.meshes:
            outputs.write_stl(out_dir / outputs.REST_STL, rest_V, faces, header=f"supportless rest {settings.mesh_name}")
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
            printer={
                "direction": list(printer.direction), "alpha_max": printer.alpha_max, "size_mm": settings.size_mm,
                "slicer_config": None if settings.slicer_profile is None else settings.slicer_profile.record(),
            },
            optimizer={"name": settings.optimizer_name, "label": settings.optimizer_label, "description": settings.optimizer.describe()},
            energy={"label": settings.energy_label, "weights": weights},
            seed=settings.seed,
            budget=settings.termination.max_evaluations,
            prepare_seconds=prepare_seconds,
            objective={"before": float(total0[0])},
            terms={"before": {k: float(v[0]) for k, v in terms0.items()}},
            notices=[config_terms(n) for n in (oriented.prepared if oriented is not None else prepared).notices],
            mode=settings.mode.value,
            orientation=None if oriented is None else {
                **oriented.orientation.as_dict(), "seconds": oriented.seconds, "judged": list(oriented.judged),
            },
        )

        history: list[dict] = []
        callbacks: list = []
        if settings.mode.deforms:
            label = f"{settings.mesh_name}/{settings.optimizer_label}/seed {settings.seed}"
            progress_mode = schema.Progress(cfg.output.progress).value
            progress = ProgressReporter(solving.termination.max_evaluations, progress_mode, cfg.output.log_seconds, label)

            def remember(info) -> None:
                if info.iteration % cfg.output.history_every == 0:
                    history.append({"nfev": info.nfev, "best": info.best, "mean": info.mean, "terms": dict(info.best_terms)})

            callbacks = [
                HistoryWriter(out_dir / outputs.HISTORY_JSONL, every=cfg.output.history_every),
                remember,
                Snapshot(record, cfg.output.snapshot_seconds),
                progress,
            ]
            if settings.optimizer.supports_resume and not solving.placements and settings.restarts == 1:  # one optimisation to resume
                callbacks.insert(1, CheckpointWriter(out_dir / outputs.CHECKPOINT_PKL, every=cfg.output.checkpoint_every))
        solution = solving.run(settings.optimizer, callbacks=callbacks, resume=settings.resume, judge=judge, restarts=settings.restarts)
        result = solution.result

        with deferred_interrupts() as pending:
            outcome = _finish(cfg, out_dir, record, settings, solution, history, weights, rest_V)
        if result.status == Status.INTERRUPTED or pending:
            raise KeyboardInterrupt(f"interrupted; the best result so far is in {out_dir}")
        if result.status == Status.ERROR and result.exception is not None:
            raise result.exception
        return outcome
    except BaseException as error:
        translated = in_config_terms(error)
        record.write_error(translated)
        if translated is error:
            raise
        raise translated from None
    finally:
        signals.close()


def _volume_source(settings) -> dict[str, Any]:
    """prepare()'s volume mesh: the one volume.path names (a replay); in a sweep,
    the sweep's own store, so that every job meshes the same draw (the first job
    to ask makes it, the others wait for it and read it, on any machine that sees
    the sweep folder)."""
    from supportless.experiments.isolation import sweep_dir
    from supportless.experiments.replay import read_volume_mesh
    from supportless.framework.plumbing.cache import Cache

    if settings.volume_path is not None:
        return {"volume_mesh": read_volume_mesh(settings.volume_path), "volume_label": f"file {settings.volume_path}"}
    folder = sweep_dir()
    if folder is None:
        return {}
    return {"shared": Cache(folder / SWEEP_VOLUMES, enabled=True)}


#: A sweep's volume meshes, beside its jobs (hydra.sweep.dir/volume-meshes).
SWEEP_VOLUMES = "volume-meshes"


def _write_run_inputs(out_dir: Path, prepared, record: RunRecord) -> None:
    """volume.npz and handles.json (in the input's frame), with their digests in result.json."""
    from supportless.experiments.replay import write_volume_mesh
    from supportless.framework.rigging.handles import write_handles

    inputs = prepared.inputs
    write_volume_mesh(out_dir / outputs.VOLUME_NPZ, inputs.volume_vertices, inputs.volume_elements)
    write_handles(out_dir / outputs.HANDLES_JSON, inputs.handles)
    record.update(inputs={
        **inputs.digests(), "volume_source": inputs.volume_source,
        "files": {"volume_mesh": outputs.VOLUME_NPZ, "handles": outputs.HANDLES_JSON},
    })


def _finish(cfg, out_dir, record, settings, solution, history, weights, rest_V) -> dict[str, Any]:
    """Evaluate, measure, draw and write everything about the solution."""
    from supportless.experiments import render
    from supportless.experiments.joint import turn_in_words
    from supportless.experiments.measure.outcome import measure, slicer_outcome
    from supportless.experiments.measure.slicer import SlicerSettings

    problem, result = solution.problem, solution.result
    # The point returned: the judge's pick, within every limit on the written surface.
    x = solution.x
    total, terms = problem.evaluate_terms(x[None])
    deformed_V, faces = problem.deform(x)
    files = [outputs.RESULT_JSON] + [name for name in (outputs.HISTORY_JSONL, outputs.HANDLES_JSON, outputs.VOLUME_NPZ) if (out_dir / name).exists()]
    if cfg.output.meshes:
        outputs.write_stl(out_dir / outputs.DEFORMED_STL, deformed_V, faces, header=f"supportless deformed {settings.mesh_name}")
        outputs.write_obj(out_dir / outputs.DEFORMED_OBJ, deformed_V, faces, comment=f"supportless deformed {settings.mesh_name}")
        files += [outputs.REST_STL, outputs.DEFORMED_STL, outputs.DEFORMED_OBJ]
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
    selection = solution.selection
    if cfg.output.slicer:
        slicer = attempt("slicer", lambda: slicer_outcome(
            # output.slicer keeps its own print size (SlicerSettings'), as before the judge had one.
            problem, x, settings.slicer_alpha_max, rest_V, settings=settings.slicer_settings(SlicerSettings.size_mm), turns=settings.slicer_turns,
        ))
        if slicer and slicer.get("message"):
            log.warning("slicer: %s", slicer["message"])
    else:
        slicer = judged_slicer_outcome(solution, settings.size_mm, settings.slicer_settings())
    if cfg.output.renders:
        up = problem.printer.up
        title = f"{settings.mesh_name}"
        pictures = {
            outputs.BEFORE_PNG: lambda: render.render_shape(out_dir / outputs.BEFORE_PNG, rest_V, faces, up, settings.alpha_max, f"{title}: rest"),
            outputs.AFTER_PNG: lambda: render.render_shape(
                out_dir / outputs.AFTER_PNG, deformed_V, faces, up, settings.alpha_max,
                f"{title}: {settings.optimizer_label}, seed {settings.seed}, {result.nfev} evaluations",
            ),
            outputs.CONVERGENCE_PNG: lambda: render.plot_convergence(
                out_dir / outputs.CONVERGENCE_PNG, history, f"{title}: {settings.optimizer_label}, seed {settings.seed}", weights
            ),
        }
        for name, draw in pictures.items():
            attempt(name, draw)
            if (out_dir / name).exists():
                files.append(name)
    if (out_dir / outputs.CHECKPOINT_PKL).exists():
        files.append(outputs.CHECKPOINT_PKL)
    record.write_result(
        status=str(result.status),
        message=result.message,
        success=bool(result.success),
        x=x,
        # Every evaluation and second of the solve, the orientation search's included.
        evaluations=solution.evaluations,
        iterations=result.nit,
        seconds=solution.seconds,
        objective={**record.base["objective"], "after": float(total[0])},
        terms={**record.base["terms"], "after": {k: float(v[0]) for k, v in terms.items()}},
        **{METRICS_SECTION: metrics, SLICER_SECTION: slicer},
        # The optimizer's own best, before the judge (the history ends on it).
        optimum={"objective": float(result.fun), "violation": float(result.violation), "x": [float(v) for v in result.x]},
        limits=limits_record(problem, selection),
        selection=None if selection is None else selection.as_dict(),
        **({} if solution.oriented is None else {"orientation": {
            **solution.oriented.orientation.as_dict(), "seconds": solution.oriented.seconds, "judged": list(solution.oriented.judged),
            "turn": turn_in_words(solution.oriented.orientation.rotation, problem.printer.up),
        }}),
        placements=list(solution.placements) or None,
        warnings=warnings,
        files=files,
    )
    summary = _summary_line(settings, record.base["objective"]["before"], float(total[0]), metrics, result, slicer, selection, problem, solution)
    print(summary, flush=True)
    print(f"outputs: {out_dir}", flush=True)
    return {"status": str(result.status), "objective": float(total[0]), "dir": str(out_dir)}


#: A file whose largest extent (read as millimetres) is outside this range is probably in
#: metres or inches: the run says so in one line naming printer.size_mm.
PLAUSIBLE_SIZE_MM = (5.0, 500.0)


def _own_size(prepared, settings, dim: int) -> float:
    """A file's own print size: the largest extent of its surface in the print frame, in its units
    (read as mm), with a notice when that is an implausible size for a print."""
    from supportless.experiments.measure.slicer import to_z_up
    from supportless.framework.problems.energy import Printer

    V = np.asarray(prepared.output.vertices, dtype=float)
    printer = Printer(settings.direction, 45.0) if settings.direction is not None else Printer.default(dim)
    if dim == 3:
        V = to_z_up(V, np.asarray(printer.up, dtype=float))
    extent = float(np.ptp(V, axis=0).max())
    low, high = PLAUSIBLE_SIZE_MM
    if not low <= extent <= high:
        guess = "metres, centimetres or inches" if extent < low else "micrometres or tenths of a millimetre"
        log.warning(
            "%s: its largest extent is %.4g in the file's units, printed as %.4g mm (printer.size_mm=null reads the file as millimetres; "
            "is it in %s?); give the printed size with printer.size_mm=, e.g. printer.size_mm=50",
            settings.mesh_name, extent, extent, guess,
        )
    return extent


def _judge(settings, printer, dim: int, reference=None):
    """The final judge of the run's orientation and candidates: PrusaSlicer at the app's
    settings (and the user's profile, printer.slicer_config), when asked for; every
    shape is printed at the scale that prints ``reference`` (the shape as given) at
    printer.size_mm."""
    from supportless.experiments.measure.slicer_judge import support_judge
    from supportless.experiments.solve import Judge

    if settings.slicer_top_k <= 0 or dim != 3:
        return Judge(0, settings.archive_size, None)
    measure_support = support_judge(printer.up, settings.slicer_alpha_max, settings.size_mm, settings.slicer_settings(), reference=reference)

    def slice_fn(meshes, angles):
        log.info(
            "judging %d shapes at %d turn(s) with PrusaSlicer (select.slicer_top_k=%d, select.turns=%d; each shape and turn sliced once a run)",
            len(meshes), len(angles), settings.slicer_top_k, settings.slicer_turns,
        )
        return measure_support(meshes, angles)

    return Judge(settings.slicer_top_k, settings.archive_size, slice_fn, settings.slicer_turns, settings.slicer_finalists)


def limits_record(problem, selection) -> dict[str, Any] | None:
    """result.json's limits: each limit, its value on the written result, and which one binds."""
    limits = problem.limits
    if limits is None or not limits.names or selection is None:
        return None
    measured = selection.chosen.limits
    normalised = limits.normalise({k: np.atleast_1d(v) for k, v in measured.items()})[0]
    entries = {
        name: {"limit": limits.limits.bound(name), "value": float(measured[name]), "margin": float(-normalised[i])}
        for i, name in enumerate(limits.names)
    }
    # The limit the result sits on (within 5 % of it), if any.
    closest = int(np.argmax(normalised))
    binding = limits.names[closest] if normalised[closest] > -0.05 else None
    q = limits.limits.strain_quantile
    return {
        "values": entries, "binding": binding, "step_back": float(selection.chosen.t),
        "strain_quantile": q, "bounded": describe_limits(entries, q),
    }


def _summary_line(settings, before: float, after: float, metrics, result, slicer=None, selection=None, problem=None, solution=None) -> str:
    from supportless.experiments.joint import turn_in_words

    # Every evaluation and second of the solve, the orientation search's and every placement's included.
    evaluations = solution.evaluations if solution is not None else result.nfev
    seconds = solution.seconds if solution is not None else result.seconds
    text = (
        f"{settings.mesh_name} / {settings.optimizer_label} / seed {settings.seed}: objective {before:.5g} -> {after:.5g}, "
        f"{evaluations} evaluations in {seconds:.1f} s ({result.status})"
    )
    oriented = solution.oriented if solution is not None else None
    turn = None if oriented is None or problem is None else turn_in_words(oriented.orientation.rotation, problem.printer.up)
    if slicer and slicer.get(AFTER, {}).get("slicer_support_reduction") is not None:
        change = -100 * slicer[AFTER]["slicer_support_reduction"] + 0.0  # + 0.0: never "-0.0%"
        if np.isfinite(change):
            text += f"; slicer support {change:+.1f}%"
    if slicer and slicer.get(AFTER, {}).get("slicer_support_reduction_noise") is not None:
        noise = 100 * slicer[AFTER]["slicer_support_reduction_noise"]
        if np.isfinite(noise):
            text += f" (noise +-{noise:.1f}% over {len(slicer.get('turns_deg') or [])} turns)"
    shares = shares_text(slicer, turn)
    if shares:
        text += f"; {shares}"
    if selection is not None and selection.chosen.source == "rest":
        why = selection.note or "no candidate needed less support"
        text += f" (the {'shape as given' if oriented is not None else 'rest shape'}: {why})"
    if turn is not None:
        text += f"; placement: {turn}" + ("" if turn == "kept upright" else " (mode=deform keeps the placement as given)")
    if metrics:
        b, a = metrics[BEFORE], metrics[AFTER]
        text += (
            f"; column-cast support {b.get('support_volume', float('nan')):.4g} -> {a.get('support_volume', float('nan')):.4g}"
            f" ({-100 * a.get('support_reduction', float('nan')):+.1f}%), Hausdorff "
            f"{100 * a.get('hausdorff_rel', float('nan')):.2f}% of the diagonal, volume {100 * a.get('volume_change_rel', float('nan')):+.2f}%"
        )
    record = limits_record(problem, selection) if problem is not None else None
    if record is not None:
        text += f"; within {record['bounded']}"
        if record["binding"] is not None:
            text += f"; on the {record['binding']} limit"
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
        if joblib_job() and hasattr(os, "fork"):
            return execute_in_child(execute, cfg, out_dir)
        return execute(cfg, out_dir)
    except (SupportlessError, OmegaConfBaseException) as err:
        if multirun():
            log.error("error: %s (run %s; see error.json)", " ".join(str(err).split()), out_dir)
            raise
        _failure.append(err)
        return None


def command(args: Sequence[str]) -> int:
    """``supportless run ARGS``: the Hydra app, with one-line errors and exit status 2 (130 after Ctrl-C)."""
    import logging

    from supportless.experiments.config_errors import config_error_types, config_fix, one_line
    from supportless.experiments.hooks import SweepRefused
    from supportless.experiments.shortcut import expand_run_arguments

    saved_argv = sys.argv
    saved_full_error = os.environ.get("HYDRA_FULL_ERROR")
    # Hydra configures the root logger for the job; called in-process (tests, a
    # notebook), the caller's logging is put back afterwards.
    root = logging.getLogger()
    saved_logging = (root.handlers[:], root.level)
    # Hydra prints its own multi-line report and exits 1 unless this is set; we
    # want the exception, to print one line and exit 2.
    os.environ["HYDRA_FULL_ERROR"] = "1"
    sys.argv = ["supportless run", *expand_run_arguments(args)]
    # Python warnings (numpy, trimesh, an unwritable cache) go to the run's log
    # (stdout and supportless.log), so stderr holds only the error line.
    logging.captureWarnings(True)
    try:
        main()
        failure = take_failure()
        if failure is not None:
            raise failure
        return 0
    except SupportlessError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except SweepRefused as refused:
        print(f"error: {refused.error}", file=sys.stderr)
        return 2
    except config_error_types() as err:
        print(f"error: {one_line(err)}. Fix: {config_fix(err)}", file=sys.stderr)
        return 2
    except OSError as err:
        if not err.filename:
            raise
        # Hydra creates the output directory before the run starts; a path under
        # a file, or a read-only or full disk, ends here.
        print(
            f"error: cannot write {err.filename} ({err.strerror or type(err).__name__}). "
            "Fix: choose a writable output directory, e.g. hydra.run.dir=/tmp/supportless-run (hydra.sweep.dir=... for -m)",
            file=sys.stderr,
        )
        return 2
    except RuntimeError as err:
        if "srun" not in str(err):
            raise
        # submitit's own check, raised before any job is submitted.
        print(
            "error: the slurm launcher found no SLURM here (no srun on PATH). "
            "Fix: run the command on the cluster's login node, or try the same path locally with hydra/launcher=submitit_local",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt as err:
        detail = str(err)
        print(f"interrupted{': ' + detail if detail and not detail.startswith('signal') else ''}", file=sys.stderr)
        return 130
    finally:
        logging.captureWarnings(False)
        sys.argv = saved_argv
        for handler in root.handlers[:]:
            if handler not in saved_logging[0]:
                root.removeHandler(handler)
                handler.close()
        for handler in saved_logging[0]:
            if handler not in root.handlers:
                root.addHandler(handler)
        root.setLevel(saved_logging[1])
        if saved_full_error is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = saved_full_error


if __name__ == "__main__":
    sys.exit(command(sys.argv[1:]))
