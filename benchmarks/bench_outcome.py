"""Results table of issue 6: rest, orientation only, deformation only, orient then deform.

For every mesh and mode this measures what a user gets (METHOD section 9),
independently of the energies that were optimised:

* support volume by column casting (:func:`experiments.measure.metrics.outcome_metrics`),
* support filament measured by PrusaSlicer (:func:`experiments.measure.slicer.slice_meshes`),
  every shape of one mesh at ONE fixed scale (its rest shape's largest extent
  in the print frame becomes ``--size-mm``), each result sliced once,
* Hausdorff distance to the rest shape after the best rigid alignment, relative
  to the bounding-box diagonal,
* self-intersection volume (the registered ``intersection`` energy, unnormalised,
  on the result), inverted elements,
* time of the mode's optimisation (orientation search and/or PSO).

Modes
-----
``rest``            x = 0 in the mesh's natural print direction;
``orient``, ``deform``, ``orient_deform``
                    the app's modes, solved by :func:`experiments.solve.solve` (the
                    same path as ``supportless run``); ``--evaluations`` is the
                    PSO's budget alone (the orientation search runs to its end).

The tables, their rows and the validity rules are in :mod:`benchmarks.outcome_tables`;
the slicer results are cached by :mod:`benchmarks.slice_cache`.

Several values for a setting (``--w-arap 0.1 0.3 1``) run every combination,
which is how the trade-off between support reduction and Hausdorff distance is
measured; rest and orientation are computed once per mesh.

Usage::

    python -m benchmarks.bench_outcome --quick
    python -m benchmarks.bench_outcome            # the table of docs/bench/results.md (about 6 min)
    python -m benchmarks.bench_outcome --meshes bunny --modes deform --w-arap 2 4 8 --evaluations 6000
    python -m benchmarks.bench_outcome --markdown docs/bench/results.md --json /tmp/results.json
    python -m benchmarks.bench_outcome --from-json /tmp/results.json --markdown docs/bench/results.md

Machine: whatever runs it; on the 2 shared cores of the development machine
times vary 2-3x with the other engineers' load.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from benchmarks.common import SHARED_MESHES, machine
from benchmarks.outcome_tables import (
    MODES,
    OPTIMISING,
    ORIENT,
    REST,
    Row,
    progress_line,
    from_json,
    goal_summary,
    judge_check_table,
    pareto_table,
    results_table,
    to_json,
)
from benchmarks.slice_cache import SliceCache
from supportless.experiments.schema import BoundsConf, Mode
from supportless.experiments.measure.slicer import DEFAULT_TURNS
from supportless.framework.problems.energy import DEFAULT_ALPHA_MAX, DEFAULT_PRINT_SIZE_MM


@dataclass(frozen=True)
class MeshCase:
    """One mesh of the table and the print direction it is printed in at rest.

    Attributes
    ----------
    name : short label
    spec : path or ``builtin:NAME[2d]``
    direction : print direction d_p (3 or 2 numbers)
    why : the reason for that direction
    """

    name: str
    spec: str
    direction: tuple[float, ...]
    why: str


def _shared(name: str) -> str:
    return str(SHARED_MESHES / name)


CASES: dict[str, MeshCase] = {
    case.name: case
    for case in [
        MeshCase("mushroom", "builtin:mushroom", (0, 0, 1), "built with +z up (stem on the plate)"),
        MeshCase("cantilever", "builtin:cantilever", (0, 0, 1), "built with +z up"),
        MeshCase("arch", "builtin:arch", (0, 0, 1), "built with +z up (feet on the plate)"),
        MeshCase("figure", "builtin:figure", (0, 0, 1), "built with +z up (standing on its feet)"),
        MeshCase("mushroom2d", "builtin:mushroom2d", (0, 1), "built with +y up"),
        MeshCase("cantilever2d", "builtin:cantilever2d", (0, 1), "built with +y up"),
        MeshCase("arch2d", "builtin:arch2d", (0, 1), "built with +y up"),
        MeshCase("figure2d", "builtin:figure2d", (0, 1), "built with +y up"),
        MeshCase(
            "cow", _shared("cow.obj"), (0, 1, 0),
            "+y up as published: the hooves are the lowest points along y (-z/+z are the flanks)",
        ),
        MeshCase(
            "fandisk", _shared("fandisk.obj"), (0, 0, -1),
            "-z: its one large flat face (24 % of the area, normal +z, at z = 0) goes on the plate",
        ),
        MeshCase(
            "bunny", _shared("stanford-bunny.obj"), (0, 1, 0),
            "+y up as published: sitting on its flat base (as stored, +z would lay it on its back)",
        ),
        MeshCase("woody", _shared("woody.obj"), (0, 1), "+y up: the figure stands on its feet"),
        MeshCase(
            "beetle", _shared("beetle.obj"), (0, 1, 0),
            "+y up as published (README): on its wheels; an open body of 33 pieces (inward normals are turned out by prepare)",
        ),
        MeshCase(
            "ogre", _shared("ogre.obj"), (0, 1, 0),
            "+y up as published (README): standing on its feet (y = 0); 124k facets, decimated for the volume mesh",
        ),
        MeshCase(
            "suzanne", _shared("suzanne.obj"), (0, 1, 0),
            "+y up (Blender's OBJ export turns its +z to +y): the head upright, chin lowest, face towards +z; open eye shells",
        ),
        MeshCase(
            "teapot", _shared("teapot.obj"), (0, 1, 0),
            "+y up: standing on its flat base (y = 0, 8 % of the area in the lowest 1 %); three bodies, open lid seams",
        ),
    ]
}
BUILTINS_3D = ("mushroom", "cantilever", "arch", "figure")
BUILTINS_2D = ("mushroom2d", "cantilever2d", "arch2d", "figure2d")
SHARED_3D = ("cow", "fandisk", "bunny", "beetle", "suzanne", "teapot", "ogre")
ALL = BUILTINS_3D + SHARED_3D + BUILTINS_2D + ("woody",)


def _default_term(name: str):
    """The app's default term of this name (framework.problems.pipeline.DEFAULT_TERMS)."""
    from supportless.framework.problems.pipeline import DEFAULT_TERMS

    return next(t for t in DEFAULT_TERMS if t.name == name)


@dataclass(frozen=True)
class Settings:
    """The deformation settings of one column of runs (every mode that optimises uses them).

    Attributes
    ----------
    w_arap, w_overhang, w_intersection : energy weights
    variant : overhang variant (count, area, prism, smooth)
    max_angle_deg, max_translation : the box bounds of x (translation as a
        fraction of the diagonal)
    handles : None for each shape's default handle set, else that many automatic handles
    evaluations : PSO budget (objective evaluations)
    swarm_size : PSO particles
    seed : PSO and orientation seed
    alpha_max : degrees, of the printer, the metrics and the slicer (threshold 90 - alpha_max)
    energy_alpha_max : degrees, the overhang energy's own threshold (orientation and
        deformation); None = alpha_max. A smaller angle keeps a margin: the optimisers
        otherwise park facets exactly at the threshold, which the slicer supports.
    """

    # The defaults are the settings of the table in docs/bench/results.md: the app's
    # default energy weights, variant and bounds, read from their one home.
    w_arap: float = _default_term("arap").weight
    w_overhang: float = _default_term("overhang").weight
    w_intersection: float = _default_term("intersection").weight
    variant: str = _default_term("overhang").params["variant"]
    max_angle_deg: float = BoundsConf.max_angle_deg
    max_translation: float = BoundsConf.max_translation
    handles: int | None = None
    evaluations: int = 24_000
    swarm_size: int = 30
    seed: int = 0
    alpha_max: float = DEFAULT_ALPHA_MAX  # printer.alpha_max's (null there: 45, or a profile's)
    energy_alpha_max: float | None = 35.0
    limits: bool = True
    select_top_k: int = 0
    turns: int = DEFAULT_TURNS  # the judge's turns about the print direction (the table's own: --measure-turns)
    slicer_config: str | None = None  # a PrusaSlicer profile (.ini) for every slice; told 90 - alpha_max

    def label(self) -> str:
        handles = "default" if self.handles is None else str(self.handles)
        return (
            f"{self.variant} w_arap={self.w_arap:g} w_oh={self.w_overhang:g} w_int={self.w_intersection:g} "
            f"angle={self.max_angle_deg:g} t={self.max_translation:g} handles={handles} "
            f"pso={self.swarm_size}x{self.evaluations}"
            + ("" if self.energy_alpha_max is None else f" energy_alpha={self.energy_alpha_max:g}")
        )

    def orientation_label(self) -> str:
        """What the orientation search depends on: the overhang energy's parameters."""
        alpha = self.alpha_max if self.energy_alpha_max is None else self.energy_alpha_max
        return f"orientation: {self.variant}, energy alpha_max={alpha:g}"

    def overhang_params(self) -> dict[str, Any]:
        params: dict[str, Any] = {"variant": self.variant}
        if self.energy_alpha_max is not None:
            params["alpha_max"] = self.energy_alpha_max
        return params


# --------------------------------------------------------------------------- one mesh


def _terms(settings: Settings):
    from supportless.framework.problems.pipeline import TermSpec

    return (
        TermSpec("arap", settings.w_arap),
        TermSpec("overhang", settings.w_overhang, settings.overhang_params()),
        TermSpec("intersection", settings.w_intersection),
    )


def _spec(printer, settings: Settings):
    """The experiments.solve.ProblemSpec of one column of runs."""
    from supportless.experiments.solve import ProblemSpec

    from supportless.framework.problems.limits import Limits

    return ProblemSpec(printer, _terms(settings), settings.max_angle_deg, settings.max_translation, Limits() if settings.limits else None)


def _orientation_term(settings: Settings):
    """The app's choice of term among the deformation's (the overhang term, variant and
    threshold included), so that orientation and deformation are judged on one objective."""
    from supportless.experiments.solve import orientation_term

    return orientation_term(_terms(settings))


def _solve(prepared, printer, settings: Settings, mode: str, **plan_options):
    """One mode of one mesh through the app's solve path; the PSO gets ``settings.evaluations``."""
    from supportless.experiments.solve import Budget, solve
    from supportless.framework.registry import OPTIMIZERS
    from supportless.optimizers import Termination

    return solve(
        prepared, _spec(printer, settings), mode, Budget(Termination(max_evaluations=settings.evaluations), shared=False),
        OPTIMIZERS.create("pso", swarm_size=settings.swarm_size), seed=settings.seed,
        orientation_term=_orientation_term(settings), judge=_judge(printer, settings), **plan_options,
    )


def _judge(printer, settings: Settings):
    """The app's final judge: the optimum stepped back into the limits, or (``select_top_k``) the slicer's pick."""
    from supportless.experiments.measure.slicer import slicer_available
    from supportless.experiments.measure.slicer_judge import support_judge
    from supportless.experiments.measure.slicer_profile import load_profile
    from supportless.experiments.schema import SelectConf
    from supportless.experiments.solve import Judge

    if settings.select_top_k <= 0 or len(printer.direction) != 3 or not slicer_available():
        return Judge()
    slicer_settings = load_profile(settings.slicer_config).settings(printer.size_mm) if settings.slicer_config else None
    return Judge(
        settings.select_top_k, SelectConf.archive, support_judge(printer.up, settings.alpha_max, printer.size_mm, slicer_settings),
        turns=settings.turns, finalists=SelectConf.finalists,
    )


def judge_figures(mode: str, solution) -> dict[str, Any]:
    """What the app's judge reported for a row, from its own slices: its turn-averaged
    reduction against its reference (the rest shape; in ``orient_deform`` the oriented
    shape) and its noise allowance relative to that reference, as ``supportless run``
    reports them (``experiments.judged.selection_slicer_outcome``). Empty when nothing was
    judged by the slicer at every turn."""
    from supportless.experiments.measure.outcome import AFTER
    from supportless.experiments.judged import selection_slicer_outcome
    from supportless.experiments.select import clear_gain

    selection = solution.selection
    if selection is not None and selection.judged_by == "slicer":
        # The deformation judge: exactly the figures the run's result.json records.
        after = selection_slicer_outcome(selection, DEFAULT_PRINT_SIZE_MM)[AFTER]
        said, noise = after["slicer_support_reduction"], after["slicer_support_reduction_noise"]
        if not (math.isfinite(said) and math.isfinite(noise)):
            return {}
        return {
            "judge_reduction": said, "judge_noise": noise, "judge_kept": selection.chosen is selection.candidates[-1],
            "judge_turns": len(selection.turns_deg), "judge_reference": "oriented" if mode == Mode.orient_deform.value else "rest",
        }
    # The orientation judge (orient mode): from the orientations it sliced, by the same rule.
    reference = pick = None
    if mode == Mode.orient.value and solution.oriented is not None and solution.oriented.judged:
        judged = solution.oriented.judged
        angles = np.asarray(solution.oriented.orientation.angles, dtype=float)
        entry = next((j for j in judged[1:] if np.allclose(j["angles"], angles)), judged[0])
        kept = entry is judged[0] or not np.any(angles)
        reference, pick = judged[0]["slicer_turns_mm"], (judged[0] if kept else entry)["slicer_turns_mm"]
    if reference is None or not all(v is not None and math.isfinite(v) for v in (*reference, *pick)):
        return {}
    mean = float(np.mean(reference))
    if mean <= 0:
        return {}
    allowance = 0.5 * float(np.ptp(reference)) if kept else clear_gain(reference, pick)[2]
    return {
        "judge_reduction": 1.0 - float(np.mean(pick)) / mean, "judge_noise": allowance / mean, "judge_kept": bool(kept),
        "judge_turns": len(reference), "judge_reference": "rest",
    }


def _measure(rest_problem, problem, x: np.ndarray, alpha_max: float) -> tuple[dict[str, float], np.ndarray, np.ndarray]:
    """Outcome metrics of ``problem`` at ``x`` against the rest shape of ``rest_problem``
    (same vertices and faces; the oriented problem only turns them)."""
    from supportless.experiments.measure.outcome import outcome_flat

    rest_V, faces = rest_problem.rest()
    V, _ = problem.deform(x)
    # The volume metrics (volume change, inverted elements) do not change under
    # the orientation's rigid turn, so the problem's own volume mesh serves.
    metrics = outcome_flat(problem, x, alpha_max, rest_V=rest_V)
    from supportless.framework.problems.limits import ElementGauge

    solid = problem.rig.solid
    metrics["stretch"] = float(ElementGauge(solid.vertices, solid.elements)(problem.deform_volume(x)[None])[0][0])
    overlap = metrics["self_intersection_volume"]
    metrics["self_intersection_rel"] = overlap / abs(metrics["rest_volume"]) if metrics["rest_volume"] else math.nan
    _, terms = problem.evaluate_terms(np.asarray(x)[None])
    metrics.update({f"E_{k}": float(v[0]) for k, v in terms.items()})
    return metrics, V, faces


def run_mesh(
    case: MeshCase,
    settings_list: Sequence[Settings],
    modes: Sequence[str],
    *,
    slicer: SliceCache | None,
    size_mm: float = 100.0,
    log=print,
) -> list[Row]:
    """Every requested mode of one mesh, for every settings (rest and orientation once).

    Returns
    -------
    list of :class:`Row`; the rest row carries the reference values every other row is compared to
    """
    from supportless.experiments.measure.slicer import common_scale
    from supportless.experiments.solve import judge_orientation, orient
    from supportless.framework.problems.energy import Printer
    from supportless.framework.problems.pipeline import HandleSpec, prepare

    rows: list[Row] = []
    prepared_by_handles: dict[int | None, Any] = {}
    oriented_by_handles: dict[tuple, Any] = {}
    base = settings_list[0]
    printer = Printer(case.direction, base.alpha_max)
    up = printer.up

    def prepared_for(handles):
        if handles not in prepared_by_handles:
            spec = HandleSpec() if handles is None else HandleSpec(source="auto", count=handles)
            prepared_by_handles[handles] = prepare(case.spec, handles=spec)
        return prepared_by_handles[handles]

    def oriented_for(settings: Settings):
        """The orientation search of these settings' overhang term, searched once and reused."""
        params = settings.overhang_params()
        key = (settings.handles, tuple(sorted(params.items())))
        if key not in oriented_by_handles:
            prepared = prepared_for(settings.handles)
            found = orient(prepared, printer, _orientation_term(settings), seed=settings.seed)
            # Judged once, as the app does (the slicer picks among the best orientations and the shape as given).
            oriented_by_handles[key] = judge_orientation(prepared, found, _judge(printer, settings), printer.up)
        return oriented_by_handles[key]

    rest_problem = _spec(printer, base).build(prepared_for(base.handles))
    rest_V, faces = rest_problem.rest()
    dim = rest_problem.dim
    scale = common_scale([rest_V], up, size_mm) if dim == 3 else math.nan
    rest_slice = slicer.slice(rest_V, faces, up, scale, base.alpha_max, f"{case.name}-rest") if (slicer and dim == 3) else None

    def row(mode, settings, problem, x, seconds, evaluations, reference_problem, **extra):
        metrics, V, F = _measure(reference_problem, problem, x, settings.alpha_max)
        sliced = None
        if slicer is not None and dim == 3:
            sliced = rest_slice if mode == REST else slicer.slice(V, F, up, scale, settings.alpha_max, f"{case.name}-{mode}")
        label = {REST: "-", Mode.orient.value: settings.orientation_label()}.get(mode, settings.label())
        extra = {**extra, "orientation": settings.orientation_label()}
        r = Row(case.name, dim, mode, label, metrics, sliced, rest_slice, seconds, evaluations, extra)
        rows.append(r)
        log(progress_line(r))
        return r

    def solved_row(mode: str, settings: Settings, reference, solution) -> Row:
        extra = judge_figures(mode, solution)
        if extra and slicer is not None and dim == 3:
            # The judge's own reference re-measured: the rest shape, or in orient_deform the oriented shape.
            if mode == Mode.orient_deform.value:
                oriented_V, oriented_F = solution.problem.deform(np.zeros(solution.problem.num_parameters))
                extra["reference_slicer"] = slicer.slice(oriented_V, oriented_F, up, scale, settings.alpha_max, f"{case.name}-oriented")
            else:
                extra["reference_slicer"] = rest_slice
        if mode == Mode.orient.value:
            extra["angles_deg"] = np.degrees(solution.oriented.orientation.angles).tolist()
        if solution.selection is not None:
            extra["picked"] = solution.selection.chosen.source
            extra["step_back"] = solution.selection.chosen.t
        return row(mode, settings, solution.problem, np.asarray(solution.x), solution.seconds, solution.evaluations,
                   reference, **extra)

    zero = np.zeros(rest_problem.num_parameters)
    if REST in modes:
        row(REST, base, rest_problem, zero, 0.0, 0, rest_problem)
    if Mode.orient.value in modes:
        done = set()
        for settings in settings_list:
            if settings.orientation_label() in done:
                continue
            done.add(settings.orientation_label())
            solution = _solve(prepared_for(settings.handles), printer, settings, Mode.orient.value, oriented=oriented_for(settings))
            solved_row(Mode.orient.value, settings, rest_problem, solution)
    for settings in settings_list:
        reference = _spec(printer, settings).build(prepared_for(settings.handles))
        if Mode.deform.value in modes:
            solution = _solve(prepared_for(settings.handles), printer, settings, Mode.deform.value, problem=reference)
            solved_row(Mode.deform.value, settings, reference, solution)
        if Mode.orient_deform.value in modes:
            solution = _solve(prepared_for(settings.handles), printer, settings, Mode.orient_deform.value, oriented=oriented_for(settings))
            solved_row(Mode.orient_deform.value, settings, reference, solution)
    return rows


# --------------------------------------------------------------------------- command line


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m benchmarks.bench_outcome", description=__doc__.split("\n\n")[0])
    p.add_argument("--meshes", nargs="+", default=list(ALL), help=f"from {', '.join(ALL)}; or builtins, shared, 2d")
    p.add_argument("--modes", nargs="+", default=list(MODES), choices=MODES)
    p.add_argument("--evaluations", type=int, nargs="+", default=[Settings.evaluations], help="PSO budget(s)")
    p.add_argument("--swarm", type=int, nargs="+", default=[Settings.swarm_size], help="PSO swarm size(s)")
    p.add_argument("--w-arap", type=float, nargs="+", default=[Settings.w_arap])
    p.add_argument("--w-overhang", type=float, nargs="+", default=[Settings.w_overhang])
    p.add_argument("--w-intersection", type=float, nargs="+", default=[Settings.w_intersection])
    p.add_argument("--variant", nargs="+", default=[Settings.variant], choices=("count", "area", "prism", "smooth"))
    p.add_argument("--max-angle", type=float, nargs="+", default=[Settings.max_angle_deg], help="degrees")
    p.add_argument("--max-translation", type=float, nargs="+", default=[Settings.max_translation], help="fraction of the diagonal")
    p.add_argument("--handles", type=int, nargs="+", default=[0], help="automatic handle count(s); 0 = each shape's default set")
    p.add_argument("--energy-alpha", type=float, nargs="+", default=[Settings.energy_alpha_max], help="overhang energy's alpha_max (degrees); 0 = the printer's")
    p.add_argument("--seed", type=int, default=Settings.seed)
    p.add_argument("--size-mm", type=float, default=DEFAULT_PRINT_SIZE_MM,
                   help="the rest shape's largest extent on the slicer's bed (default: the printer's print size, the judge's scale)")
    p.add_argument("--no-slicer", action="store_true")
    p.add_argument("--no-limits", action="store_true", help="optimise without the default distortion limits (the table before them)")
    p.add_argument("--select", type=int, default=None, metavar="K",
                   help="the app's final judge: slice the best K candidates (and orientations) and the rest shape, keep the least "
                        "support (0: the optimum; default: the app's, 4 when prusa-slicer is installed and the slicer columns are on)")
    p.add_argument("--slice-cache", type=Path, default=None, help="JSON file of slicer results to reuse between runs")
    p.add_argument("--turns", type=int, default=DEFAULT_TURNS, help="the judge's figures, and the table's unless --measure-turns: the mean over this many turns about the print direction")
    p.add_argument("--measure-turns", type=int, default=None, metavar="S",
                   help="the table's slicer figures (not the judge's): the mean over this many turns (default: --turns); "
                        "8 re-measures the judge's picks as issue 22's goals read them")
    p.add_argument("--slicer-config", type=Path, default=None, metavar="PROFILE.ini", help="slice with this PrusaSlicer profile (checked first)")
    p.add_argument("--quick", action="store_true", help="two built-in shapes (3D and 2D), 600 evaluations")
    p.add_argument("--json", type=Path, default=None, help="write every row here")
    p.add_argument("--from-json", type=Path, nargs="+", default=None, help="report rows written earlier instead of running")
    p.add_argument("--markdown", type=Path, default=None, help="write the tables here")
    p.add_argument("--pareto", nargs="*", default=["bunny"], help="meshes that get a trade-off table")
    return p


def _expand(names: Sequence[str]) -> list[str]:
    groups = {"builtins": BUILTINS_3D + BUILTINS_2D, "shared": SHARED_3D + ("woody",), "2d": BUILTINS_2D + ("woody",), "all": ALL}
    out: list[str] = []
    for name in names:
        for n in groups.get(name, (name,)):
            if n not in CASES:
                raise SystemExit(f"unknown mesh {n!r}: use one of {', '.join(ALL)} or builtins, shared, 2d, all")
            if n not in out:
                out.append(n)
    return out


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.quick:
        args.meshes, args.evaluations, args.swarm = ["mushroom", "mushroom2d"], [600], [20]
    if args.select is None:
        from supportless.experiments.measure.slicer import slicer_available

        # The app's default (select.slicer_top_k: null): the judge slices when it can.
        args.select = 4 if slicer_available() and not args.no_slicer else 0
    if args.from_json:
        rows = [r for path in args.from_json for r in from_json(json.loads(path.read_text()))]
        meta = {"source": [str(p) for p in args.from_json]}
    else:
        settings_list = [
            Settings(w_arap=a, w_overhang=o, w_intersection=i, variant=v, max_angle_deg=ang, max_translation=t,
                     handles=h or None, evaluations=e, swarm_size=s, seed=args.seed, energy_alpha_max=ea or None,
                     limits=not args.no_limits, select_top_k=args.select, turns=args.turns,
                     slicer_config=None if args.slicer_config is None else str(args.slicer_config))
            for a, o, i, v, ang, t, h, e, s, ea in itertools.product(
                args.w_arap, args.w_overhang, args.w_intersection, args.variant, args.max_angle,
                args.max_translation, args.handles, args.evaluations, args.swarm, args.energy_alpha,
            )
        ]
        from supportless.experiments.measure.slicer import slicer_available

        profile = None
        if args.slicer_config is not None:  # a bad profile stops here, before any work
            from supportless.experiments.measure.slicer_profile import load_profile
            from supportless.framework.errors import SupportlessError

            try:
                profile = load_profile(args.slicer_config, "--slicer-config")
            except SupportlessError as error:
                raise SystemExit(f"error: {error}") from None
        slicer = None if args.no_slicer or not slicer_available() else SliceCache(args.slice_cache, turns=args.measure_turns or args.turns, profile=profile)
        if slicer is None and not args.no_slicer:
            print("prusa-slicer is not installed: the slicer columns stay empty", file=sys.stderr)
        rows = []
        started = time.perf_counter()
        for name in _expand(args.meshes):
            rows += run_mesh(CASES[name], settings_list, args.modes, slicer=slicer, size_mm=args.size_mm)
            if args.json:  # keep what is done if a later mesh fails
                args.json.write_text(json.dumps(to_json(rows), indent=1))
        meta = {"seconds": time.perf_counter() - started, "settings": [asdict(s) for s in settings_list]}
    table = results_table(rows)
    text = ["## Results", "", table]
    labels = list(dict.fromkeys(r.settings for r in rows if r.mode in OPTIMISING))
    for label in labels or ["-"]:
        # The rest rows, the orientation these settings use, and their own runs.
        orientations = {r.extra.get("orientation") for r in rows if r.settings == label}
        chosen = [r for r in rows if r.settings in ("-", label) or (r.mode == ORIENT and r.settings in orientations)]
        goals, _ = goal_summary(chosen)
        text += ["", "## Medians and goals" + (f" ({label})" if label != "-" else ""), "", goals]
    checked = judge_check_table(rows)
    if checked:
        text += ["", "## The judge against a re-measurement", "", checked]
    for mesh in args.pareto or []:
        if any(r.mesh == mesh and r.mode in OPTIMISING for r in rows):
            text += ["", f"## Trade-off on {mesh}", "", pareto_table(rows, mesh)]
    report = "\n".join(text)
    print(report)
    if args.markdown:
        args.markdown.write_text(f"<!-- generated by python -m benchmarks.bench_outcome on {machine()}; {json.dumps(meta)[:2000]} -->\n\n{report}\n")
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    # Everything is written. Skip the interpreter's teardown: numba's TBB
    # threading layer can spin for ever in tbb::finalize while the numba
    # module is freed (seen once in a long run: 200 % CPU after the last line).
    os._exit(code)
