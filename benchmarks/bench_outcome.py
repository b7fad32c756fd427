"""Results table of issue 6: rest, orientation only, deformation only, orient then deform.

For every mesh and mode this measures what a user gets (METHOD section 9),
independently of the energies that were optimised:

* support volume by column casting (:func:`experiments.metrics.outcome_metrics`),
* support filament measured by PrusaSlicer (:func:`experiments.slicer.slice_meshes`),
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
``orient``          :func:`framework.pipeline.orient`, then x = 0;
``deform``          PSO on the rest orientation;
``orient+deform``   PSO on the oriented rig.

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
import functools
import hashlib
import itertools
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from benchmarks.common import SHARED_MESHES, machine

MODES = ("rest", "orient", "deform", "orient+deform")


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
    ]
}
BUILTINS_3D = ("mushroom", "cantilever", "arch", "figure")
BUILTINS_2D = ("mushroom2d", "cantilever2d", "arch2d", "figure2d")
SHARED_3D = ("cow", "fandisk", "bunny")
ALL = BUILTINS_3D + SHARED_3D + BUILTINS_2D + ("woody",)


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

    # The defaults are the settings of the table in docs/bench/results.md.
    w_arap: float = 4.0
    w_overhang: float = 1.0
    w_intersection: float = 10.0
    variant: str = "prism"
    max_angle_deg: float = 15.0
    max_translation: float = 0.05
    handles: int | None = None
    evaluations: int = 24_000
    swarm_size: int = 30
    seed: int = 0
    alpha_max: float = 45.0
    energy_alpha_max: float | None = 35.0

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
    from supportless.framework.pipeline import TermSpec

    return (
        TermSpec("arap", settings.w_arap),
        TermSpec("overhang", settings.w_overhang, settings.overhang_params()),
        TermSpec("intersection", settings.w_intersection),
    )


def _problem(prepared, printer, settings: Settings):
    from supportless.framework.pipeline import build_problem

    return build_problem(
        prepared,
        printer=printer,
        terms=_terms(settings),
        max_angle_deg=settings.max_angle_deg,
        max_translation=settings.max_translation,
    )


def _optimise(problem, settings: Settings):
    from supportless.optimizers import Termination, minimize

    return minimize(
        problem,
        problem.lower,
        problem.upper,
        "pso",
        termination=Termination(max_evaluations=settings.evaluations),
        seed=settings.seed,
        swarm_size=settings.swarm_size,
    )


def _measure(rest_problem, problem, x: np.ndarray, alpha_max: float) -> tuple[dict[str, float], np.ndarray, np.ndarray]:
    """Outcome metrics of ``problem`` at ``x`` against the rest shape of ``rest_problem``
    (same vertices and faces; the oriented problem only turns them)."""
    from supportless.experiments.run import outcome_flat

    rest_V, faces = rest_problem.rest()
    V, _ = problem.deform(x)
    # The volume metrics (volume change, inverted elements) do not change under
    # the orientation's rigid turn, so the problem's own volume mesh serves.
    metrics = outcome_flat(problem, x, alpha_max, rest_V=rest_V)
    overlap = metrics["self_intersection_volume"]
    metrics["self_intersection_rel"] = overlap / abs(metrics["rest_volume"]) if metrics["rest_volume"] else math.nan
    _, terms = problem.evaluate_terms(np.asarray(x)[None])
    metrics.update({f"E_{k}": float(v[0]) for k, v in terms.items()})
    return metrics, V, faces


@functools.lru_cache(maxsize=1)
def _slicer_identity() -> str:
    """The slicer binary (path, size, date), its settings and the code that calls it."""
    import inspect

    from supportless.experiments import slicer

    executable = slicer.slicer_executable()
    binary = ""
    if executable:
        stat = os.stat(executable)
        binary = f"{os.path.realpath(executable)} {stat.st_size} {stat.st_mtime_ns}"
    return f"{binary} {slicer.SlicerSettings()!r} {inspect.getsource(slicer._slice_one)}"


class SliceCache:
    """Slicer results by mesh content and scale, kept in a JSON file so that each
    shape is sliced once across runs of this script."""

    def __init__(self, path: Path | None):
        self.path = path
        self.entries: dict[str, dict] = {}
        if path is not None and path.exists():
            self.entries = json.loads(path.read_text())

    @staticmethod
    def key(V: np.ndarray, F: np.ndarray, up: np.ndarray, scale: float, alpha_max: float) -> str:
        """The mesh, the scale and threshold, and what slices it: the slicer binary (its
        path, size and date) and the settings and code of experiments.slicer, so a new
        slicer or a changed option never reuses an old figure."""
        digest = hashlib.sha1()
        for array in (np.round(np.asarray(V, float), 10), np.asarray(F, np.int64), np.asarray(up, float)):
            digest.update(np.ascontiguousarray(array).tobytes())
        digest.update(f"{scale:.9g} {alpha_max:g}".encode())
        digest.update(_slicer_identity().encode())
        return digest.hexdigest()

    def slice(self, V: np.ndarray, F: np.ndarray, up: np.ndarray, scale: float, alpha_max: float, name: str) -> dict:
        """Support filament of (V, F) printed along ``up`` at ``scale`` mm per unit."""
        from supportless.experiments.slicer import SlicerSettings, common_scale, slice_meshes

        key = self.key(V, F, up, scale, alpha_max)
        if key in self.entries:
            return self.entries[key]
        # slice_meshes scales the largest extent to size_mm; choose size_mm so
        # that its scale is exactly ours (one fixed scale per mesh).
        extent = 1.0 / common_scale([V], up, 1.0)
        settings = SlicerSettings(size_mm=scale * extent, bed_mm=max(250.0, 1.05 * scale * extent))
        started = time.perf_counter()
        (result,) = slice_meshes([(V, F)], up, alpha_max, names=[name], settings=settings)
        entry = {**result.as_dict(), "slice_seconds": time.perf_counter() - started}
        if result.ok and not math.isclose(result.scale, scale, rel_tol=1e-6):
            raise RuntimeError(f"slicer scale {result.scale} differs from the requested {scale}")
        if result.ok:  # a failure (a timeout under load, a crash) is tried again next time
            self.entries[key] = entry
            if self.path is not None:
                self.path.write_text(json.dumps(self.entries))
        return entry


@dataclass
class Row:
    """One mesh x mode x settings measurement."""

    mesh: str
    dim: int
    mode: str
    settings: str
    metrics: dict[str, float]
    slicer: dict[str, Any] | None
    rest_slicer: dict[str, Any] | None
    seconds: float
    evaluations: int
    extra: dict[str, Any] = field(default_factory=dict)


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
    from supportless.experiments.slicer import common_scale
    from supportless.framework.energy import Printer
    from supportless.framework.pipeline import HandleSpec, TermSpec, orient, prepare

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
        params = settings.overhang_params()
        key = (settings.handles, tuple(sorted(params.items())))
        if key not in oriented_by_handles:
            started = time.perf_counter()
            # The same overhang energy as the deformation minimises (variant and
            # threshold included), so that both modes are judged on one objective.
            turned, result = orient(
                prepared_for(settings.handles), printer, seed=settings.seed, terms=[TermSpec("overhang", 1.0, params)]
            )
            oriented_by_handles[key] = (turned, result, time.perf_counter() - started)
        return oriented_by_handles[key]

    rest_problem = _problem(prepared_for(base.handles), printer, base)
    rest_V, faces = rest_problem.rest()
    dim = rest_problem.dim
    scale = common_scale([rest_V], up, size_mm) if dim == 3 else math.nan
    rest_slice = slicer.slice(rest_V, faces, up, scale, base.alpha_max, f"{case.name}-rest") if (slicer and dim == 3) else None

    def row(mode, settings, problem, x, seconds, evaluations, reference_problem, **extra):
        metrics, V, F = _measure(reference_problem, problem, x, settings.alpha_max)
        sliced = None
        if slicer is not None and dim == 3:
            sliced = rest_slice if mode == "rest" else slicer.slice(V, F, up, scale, settings.alpha_max, f"{case.name}-{mode}")
        label = {"rest": "-", "orient": settings.orientation_label()}.get(mode, settings.label())
        extra = {**extra, "orientation": settings.orientation_label()}
        r = Row(case.name, dim, mode, label, metrics, sliced, rest_slice, seconds, evaluations, extra)
        rows.append(r)
        log(_progress_line(r))
        return r

    zero = np.zeros(rest_problem.num_parameters)
    if "rest" in modes:
        row("rest", base, rest_problem, zero, 0.0, 0, rest_problem)
    if "orient" in modes:
        done = set()
        for settings in settings_list:
            if settings.orientation_label() in done:
                continue
            done.add(settings.orientation_label())
            turned, result, seconds = oriented_for(settings)
            problem = _problem(turned, printer, settings)
            row("orient", settings, problem, zero, seconds, result.evaluations, rest_problem,
                angles_deg=np.degrees(result.angles).tolist())
    for settings in settings_list:
        reference = _problem(prepared_for(settings.handles), printer, settings)
        if "deform" in modes:
            result = _optimise(reference, settings)
            row("deform", settings, reference, np.asarray(result.x), result.seconds, result.nfev, reference)
        if "orient+deform" in modes:
            turned, oriented, orient_seconds = oriented_for(settings)
            problem = _problem(turned, printer, settings)
            result = _optimise(problem, settings)
            row(
                "orient+deform", settings, problem, np.asarray(result.x), orient_seconds + result.seconds,
                oriented.evaluations + result.nfev, reference,
            )
    return rows


# --------------------------------------------------------------------------- reporting


def _reduction(value: float, reference: float) -> float:
    return 1.0 - value / reference if reference and reference > 0 and math.isfinite(value) else math.nan


def slicer_reduction(row: Row) -> float:
    if not row.slicer or not row.rest_slicer:
        return math.nan
    return _reduction(row.slicer["support_mm"], row.rest_slicer["support_mm"])


def column_reduction(row: Row) -> float:
    return _reduction(row.metrics["support_volume"], row.metrics["rest_support_volume"])


HAUSDORFF_LIMIT = 0.05
INTERSECTION_LIMIT = 0.0
"""Allowed self-intersection volume relative to the rest volume: none at all
(the registered energy's ray grid must find no doubly covered length)."""


NOTHING_TO_REDUCE = 1e-3
"""A mesh whose rest shape needs less column-cast support than this fraction of
its own volume has nothing to reduce: its reductions are percentages of almost
nothing and it is left out of the medians (and said so)."""


def needs_support(row: Row) -> bool:
    return row.metrics["rest_support_volume"] > NOTHING_TO_REDUCE * abs(row.metrics["rest_volume"])


def valid(row: Row) -> bool:
    """Hausdorff <= 5 % of the diagonal and no self-intersection (the goal's side conditions)."""
    return row.metrics["hausdorff_rel"] <= HAUSDORFF_LIMIT and row.metrics["self_intersection_rel"] <= INTERSECTION_LIMIT


def _progress_line(r: Row) -> str:
    # Changes against the rest shape, as in the tables: negative is less support.
    s = f"{-slicer_reduction(r) + 0.0:+.1%}" if r.slicer else "n/a"
    return (
        f"{r.mesh:12s} {r.mode:14s} column {-column_reduction(r) + 0.0:+7.1%}  slicer {s:>7s}  "
        f"hausdorff {r.metrics['hausdorff_rel']:.2%}  overlap {r.metrics['self_intersection_rel']:.2e}  "
        f"{r.seconds:6.1f} s  {r.settings}"
    )


def _pct(v: float) -> str:
    if not math.isfinite(v):
        return ""
    text = f"{100 * v:+.1f} %"
    return "0 %" if text in ("+0.0 %", "-0.0 %") else text


def _num(v: float) -> str:
    if v is None or not math.isfinite(v):
        return ""
    if v == 0:
        return "0"
    if abs(v) >= 1000:
        return f"{v:,.0f}"
    return f"{v:.4g}"


def results_table(rows: Sequence[Row]) -> str:
    header = [
        "mesh", "mode", "column support", "change", "slicer support mm (cm3)", "change",
        "Hausdorff / diag", "self-intersection (vol. fraction)", "inverted", "valid", "seconds",
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        m = r.metrics
        if r.slicer and r.slicer.get("message") is None:
            slicer = f"{_num(r.slicer['support_mm'])} ({r.slicer['support_cm3']:.2f})"
        elif r.slicer:
            slicer = "failed: " + str(r.slicer["message"])[:40]
        else:
            slicer = ""
        # A rest shape that needs no support has nothing to reduce: percentages of it mean nothing.
        column_change = _pct(-column_reduction(r)) if needs_support(r) else "(none at rest)"
        slicer_change = _pct(-slicer_reduction(r)) if needs_support(r) else ""
        lines.append(
            "| " + " | ".join([
                r.mesh, r.mode, _num(m["support_volume"]), column_change, slicer,
                slicer_change, f"{100 * m['hausdorff_rel']:.2f} %",
                _num(m["self_intersection_rel"]), _num(m["inverted_elements"]),
                "yes" if valid(r) else "**no**", f"{r.seconds:.1f}",
            ]) + " |"
        )
    return "\n".join(lines)


def _median(values: list[float]) -> float:
    values = [v for v in values if math.isfinite(v)]
    return float(np.median(values)) if values else math.nan


def goal_summary(rows: Sequence[Row]) -> tuple[str, dict[str, Any]]:
    """Medians per mode and whether each goal of issue 6 holds.

    Slicer medians are over the 3D meshes; a result that breaks a side
    condition (Hausdorff > 5 %, self-intersection) counts as 0 % reduction in
    the "valid" median: a user would print the rest shape instead.
    """
    lines = [
        "| mode | meshes (3D + 2D) | median slicer change (3D) | median slicer change, invalid results as 0 | "
        "median column change (3D) | median column change (2D) | valid results |",
        "|---|---|---|---|---|---|---|",
    ]
    summary: dict[str, Any] = {}
    for mode in MODES[1:]:
        chosen = [r for r in rows if r.mode == mode and needs_support(r)]
        if not chosen:
            continue
        three = [r for r in chosen if r.dim == 3]
        two = [r for r in chosen if r.dim == 2]
        raw = _median([slicer_reduction(r) for r in three])
        # Over the meshes the slicer measured, valid or not; an invalid result counts as no change.
        measured = [r for r in three if r.slicer and math.isfinite(slicer_reduction(r))]
        constrained = _median([slicer_reduction(r) if valid(r) else 0.0 for r in measured])
        col3 = _median([column_reduction(r) for r in three])
        col2 = _median([column_reduction(r) for r in two])
        ok = sum(valid(r) for r in chosen)
        summary[mode] = {"slicer": raw, "slicer_valid": constrained, "column3d": col3, "column2d": col2, "valid": ok, "n": len(chosen)}
        lines.append(
            f"| {mode} | {len(chosen)} | {_pct(-raw)} | {_pct(-constrained)} | {_pct(-col3)} | {_pct(-col2)} | {ok} / {len(chosen)} |"
        )
    goals = []
    skipped = sorted({r.mesh for r in rows if not needs_support(r)})
    if skipped:
        goals.append(
            f"- Left out of the medians, as their rest shape needs (almost) no support "
            f"(column support < {NOTHING_TO_REDUCE:g} x volume): {', '.join(skipped)}."
        )
    for mode in ("deform", "orient+deform"):
        if mode in summary:
            value = summary[mode]["slicer_valid"]
            if not math.isfinite(value):
                goals.append(f"- Goal 1, mode {mode}: not measured (no slicer results).")
                continue
            holds = value >= 0.5
            goals.append(
                f"- Goal 1 (median slicer-measured support reduction >= 50 % with Hausdorff <= 5 % and no "
                f"self-intersection), mode {mode}: median reduction {100 * value:.1f} % (invalid results "
                f"counted as 0) -> **{'holds' if holds else 'NOT reached'}**."
            )
            summary[f"goal1 {mode}"] = holds
    measured_both = all(math.isfinite(summary.get(m, {}).get("slicer_valid", math.nan)) for m in ("orient", "orient+deform"))
    if "orient" in summary and "orient+deform" in summary and not measured_both:
        goals.append("- Goal 2: not measured (no slicer results).")
    elif "orient" in summary and "orient+deform" in summary:
        gap = summary["orient+deform"]["slicer_valid"] - summary["orient"]["slicer_valid"]
        holds = gap >= 0.15
        goals.append(
            f"- Goal 2 (orient+deform at least 15 points better than orientation alone): median reduction "
            f"{100 * summary['orient+deform']['slicer_valid']:.1f} % vs {100 * summary['orient']['slicer_valid']:.1f} %, "
            f"gap {100 * gap:+.1f} points -> **{'holds' if holds else 'NOT reached'}**."
        )
        summary["goal2"] = holds
        # How much room the set leaves: no median exceeds 100 %, so where orientation
        # alone already removes everything from most meshes, goal 2 cannot hold.
        ceiling = 1.0 - summary["orient"]["slicer_valid"]
        goals.append(
            f"- Room for goal 2 on this mesh set: even 100 % reduction on every mesh would beat orientation "
            f"alone by {100 * ceiling:+.1f} points."
        )
        # The gap per mesh, on the meshes where orientation alone leaves support to remove.
        def valid_reduction(r: Row) -> float:
            return slicer_reduction(r) if valid(r) else 0.0

        oriented = {r.mesh: r for r in rows if r.mode == "orient" and r.dim == 3 and r.slicer and needs_support(r)}
        combined = {r.mesh: r for r in rows if r.mode == "orient+deform" and r.dim == 3 and r.slicer}
        gaps = {
            mesh: valid_reduction(combined[mesh]) - valid_reduction(r)
            for mesh, r in oriented.items() if mesh in combined and valid_reduction(r) < 1.0 - 1e-9
        }
        if gaps:
            listed = ", ".join(f"{mesh} {100 * g:+.1f}" for mesh, g in gaps.items())
            goals.append(
                f"- Per mesh where orientation alone leaves slicer support ({listed} points): median gap "
                f"{100 * _median(list(gaps.values())):+.1f} points (a reading of goal 2 per mesh, not the goal as written)."
            )
    return "\n".join(lines + [""] + goals), summary


def pareto_table(rows: Sequence[Row], mesh: str) -> str:
    """Support reduction against Hausdorff for every settings of one mesh's optimising modes."""
    chosen = sorted((r for r in rows if r.mesh == mesh and r.mode in ("deform", "orient+deform")), key=lambda r: r.metrics["hausdorff_rel"])
    lines = [
        "| mode | settings | slicer change | column change | Hausdorff / diag | self-intersection | Pareto |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in chosen:
        dominated = any(
            o is not r and o.mode == r.mode and o.metrics["hausdorff_rel"] <= r.metrics["hausdorff_rel"]
            and slicer_reduction(o) > slicer_reduction(r)
            for o in chosen
        )
        lines.append(
            f"| {r.mode} | {r.settings} | {_pct(-slicer_reduction(r))} | {_pct(-column_reduction(r))} | "
            f"{100 * r.metrics['hausdorff_rel']:.2f} % | {_num(r.metrics['self_intersection_rel'])} | {'' if dominated else 'yes'} |"
        )
    return "\n".join(lines)


def to_json(rows: Sequence[Row]) -> list[dict]:
    return [asdict(r) for r in rows]


def from_json(data: list[dict]) -> list[Row]:
    return [Row(**d) for d in data]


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
    p.add_argument("--size-mm", type=float, default=100.0, help="the rest shape's largest extent on the slicer's bed")
    p.add_argument("--no-slicer", action="store_true")
    p.add_argument("--slice-cache", type=Path, default=None, help="JSON file of slicer results to reuse between runs")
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
    if args.from_json:
        rows = [r for path in args.from_json for r in from_json(json.loads(path.read_text()))]
        meta = {"source": [str(p) for p in args.from_json]}
    else:
        settings_list = [
            Settings(w_arap=a, w_overhang=o, w_intersection=i, variant=v, max_angle_deg=ang, max_translation=t,
                     handles=h or None, evaluations=e, swarm_size=s, seed=args.seed, energy_alpha_max=ea or None)
            for a, o, i, v, ang, t, h, e, s, ea in itertools.product(
                args.w_arap, args.w_overhang, args.w_intersection, args.variant, args.max_angle,
                args.max_translation, args.handles, args.evaluations, args.swarm, args.energy_alpha,
            )
        ]
        from supportless.experiments.slicer import slicer_available

        slicer = None if args.no_slicer or not slicer_available() else SliceCache(args.slice_cache)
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
    labels = list(dict.fromkeys(r.settings for r in rows if r.mode in ("deform", "orient+deform")))
    for label in labels or ["-"]:
        # The rest rows, the orientation these settings use, and their own runs.
        orientations = {r.extra.get("orientation") for r in rows if r.settings == label}
        chosen = [r for r in rows if r.settings in ("-", label) or (r.mode == "orient" and r.settings in orientations)]
        goals, _ = goal_summary(chosen)
        text += ["", "## Medians and goals" + (f" ({label})" if label != "-" else ""), "", goals]
    for mesh in args.pareto or []:
        if any(r.mesh == mesh and r.mode in ("deform", "orient+deform") for r in rows):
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
