"""Fidelity of every support proxy against PrusaSlicer's support filament.

For each mesh (the built-in 3D shapes and the shared meshes), a set of shapes
is measured: the rest pose and random poses at three magnitudes (a fraction
of the way from the rest point to a uniform point of the default box bounds,
15 degrees and 5 % of the diagonal per handle). Every shape is sliced by
PrusaSlicer at one fixed scale per mesh (the rest shape's largest extent in
the print frame becomes ``--size-mm``; :class:`benchmarks.bench_outcome.SliceCache`,
so a shape is sliced once across runs), and scored by each proxy:

* ``overhang/<variant>`` -- the overhang energy's variants count, area,
  prism, smooth at threshold alpha_max (margin 0), and ``overhang/prism-m10``,
  the default energy's term (prism with a 10 degree margin);
* ``column-cast`` -- experiments.metrics.support_volume on the output surface
  (the support figure of today's reports);
* ``support`` -- the layer model (energies.support, its defaults), and
  ``support/no-bridges`` (bridges supported);
* ``reference`` -- the polygon-exact reference of the same rules
  (energies.support_reference) on the proxy surface.

Per mesh and proxy: Spearman rho and Kendall tau against the slicer (scipy),
and the top-1 regret: the slicer support of the proxy's best shape over the
slicer's best, minus 1. For the support model and the reference, also the
median |error| against the slicer after ONE global calibration (the median
ratio of slicer filament mm to model mm^3 over every shape of every mesh).

Usage::

    python -m benchmarks.bench_fidelity --quick          # 2 meshes, 7 shapes each
    python -m benchmarks.bench_fidelity --meshes mushroom bunny --per-magnitude 6
    python -m benchmarks.bench_fidelity --markdown docs/bench/fidelity.md --json docs/bench/fidelity.json

Not yet: points from optimiser runs and shapes held to the limits issue's
distortion limits (that issue is open); the sets here are within the box
bounds only.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.bench_outcome import CASES, SliceCache
from benchmarks.common import ROOT, machine

DEFAULT_MESHES = ("mushroom", "cantilever", "arch", "figure", "bunny", "cow", "fandisk")
MAGNITUDES = (0.25, 0.5, 1.0)
PROXIES = (
    "overhang/count", "overhang/area", "overhang/prism", "overhang/smooth", "overhang/prism-m10",
    "column-cast", "support", "support/no-bridges", "reference",
)
#: Proxies that estimate a volume in mm^3 (calibrated to filament mm).
CALIBRATED = ("support", "support/no-bridges", "reference")


def sample_points(problem, per_magnitude: int, seed: int) -> tuple[np.ndarray, list[str]]:
    """The rest point and ``per_magnitude`` random points at each magnitude."""
    rng = np.random.default_rng(seed)
    rest = problem.rest_point()
    points, labels = [rest], ["rest"]
    for magnitude in MAGNITUDES:
        for i in range(per_magnitude):
            target = problem.lower + rng.random(rest.size) * (problem.upper - problem.lower)
            points.append(rest + magnitude * (target - rest))
            labels.append(f"m{magnitude:g}#{i}")
    return np.array(points), labels


class ReferenceCache(SliceCache):
    """Reference results by surface, scale and threshold (and the reference's
    source), kept in a JSON file like the slicer's."""

    @staticmethod
    def key(V, F, up, scale, alpha_max) -> str:
        import hashlib
        import inspect

        from supportless.energies import support_reference

        digest = hashlib.sha1(SliceCache.key(V, F, up, scale, alpha_max).encode())
        digest.update(inspect.getsource(support_reference).encode())
        return digest.hexdigest()

    def save(self) -> None:
        if self.path is not None:
            from supportless.framework.atomic import atomic_write_text

            atomic_write_text(self.path, json.dumps(self.entries))


def measure_mesh(
    name: str, per_magnitude: int, seed: int, slices: SliceCache, references: ReferenceCache, alpha_max: float, size_mm: float
) -> list[dict]:
    """One row per shape: the slicer's support and every proxy's value."""
    from supportless.energies.overhang import OverhangEnergy
    from supportless.energies.support import SupportEnergy
    from supportless.energies.support_reference import reference_support
    from supportless.experiments.measure.support import support_volume
    from supportless.experiments.measure.slicer import common_scale
    from supportless.framework.energy import EnergyContext, Printer
    from supportless.framework.pipeline import HandleSpec, build_problem, prepare
    from supportless.energies.raygrid import print_frame

    case = CASES[name]
    handles = HandleSpec("auto", 11) if case.spec.endswith(".obj") else HandleSpec()
    prepared = prepare(case.spec, handles=handles)
    printer = Printer(tuple(float(v) for v in case.direction), alpha_max)
    problem = build_problem(prepared, printer=printer)
    context = EnergyContext(problem.rig, problem.printer)
    up = np.asarray(problem.printer.up)
    X, labels = sample_points(problem, per_magnitude, seed)
    rest_V, faces = problem.rest()
    scale = size_mm * common_scale([rest_V], up, 1.0)  # mm per unit: the rest extent becomes size_mm
    rest_extent = float(np.ptp(problem.rig.rest_surface @ print_frame(up).T, axis=0).max())
    batch = problem.batch(X)
    values: dict[str, np.ndarray] = {}
    for variant in ("count", "area", "prism", "smooth"):
        values[f"overhang/{variant}"] = OverhangEnergy(context, variant=variant)(batch)
    values["overhang/prism-m10"] = OverhangEnergy(context, variant="prism", margin=10.0)(batch)
    model_scale = dict(size_mm=scale * rest_extent, normalize=False)
    model = SupportEnergy(context, **model_scale)
    started = time.perf_counter()
    values["support"] = model.volume_mm3(batch)
    model_seconds = (time.perf_counter() - started) / len(X)
    values["support/no-bridges"] = SupportEnergy(context, bridges=False, **model_scale).volume_mm3(batch)
    rows = []
    for i, (x, label) in enumerate(zip(X, labels)):
        V, F = problem.deform(x)
        sliced = slices.slice(V, F, up, scale, alpha_max, f"{name}-{label}")
        surface = batch.surface_vertices[i]
        key = references.key(surface, problem.rig.surface_faces, up, scale, alpha_max)
        if key not in references.entries:
            started = time.perf_counter()
            result = reference_support(
                surface, problem.rig.surface_faces, up, threshold=90.0 - alpha_max, mm_per_unit=scale,
                interface_mm=6.0, outline_mm=2.0,
            )
            references.entries[key] = {"volume_mm3": result.volume_mm3, "seconds": time.perf_counter() - started}
            references.save()
        reference = references.entries[key]
        row = {
            "mesh": name, "shape": label, "slicer_mm": sliced.get("support_mm", math.nan),
            "slicer_message": sliced.get("message"), "scale": scale,
            "column-cast": support_volume(V, F, up, alpha_max),
            "reference": reference["volume_mm3"], "reference_seconds": reference["seconds"],
            "support_seconds": model_seconds,
        }
        row.update({k: float(v[i]) for k, v in values.items()})
        rows.append(row)
        print(f"  {name} {label}: slicer {row['slicer_mm']:.0f} mm, model {row['support']:.0f} mm3, reference {row['reference']:.0f} mm3", flush=True)
    return rows


def calibration(rows: list[dict], proxy: str) -> float:
    """The one global factor: median over every shape of slicer mm / model mm^3."""
    ratios = [r["slicer_mm"] / r[proxy] for r in rows if r[proxy] > 0 and np.isfinite(r["slicer_mm"])]
    return float(np.median(ratios)) if ratios else math.nan


def mesh_statistics(rows: list[dict], factors: dict[str, float]) -> dict[str, dict[str, float]]:
    """Per proxy: rho, tau, top-1 regret and (calibrated proxies) median |error|."""
    from scipy.stats import kendalltau, spearmanr

    slicer = np.array([r["slicer_mm"] for r in rows])
    ok = np.isfinite(slicer)
    out = {}
    for proxy in PROXIES:
        value = np.array([r[proxy] for r in rows])[ok]
        s = slicer[ok]
        stats: dict[str, float] = {"n": int(ok.sum())}
        if len(s) >= 3 and np.ptp(value) > 0 and np.ptp(s) > 0:
            stats["rho"] = float(spearmanr(value, s).statistic)
            stats["tau"] = float(kendalltau(value, s).statistic)
        else:
            stats["rho"] = stats["tau"] = math.nan
        pick = s[int(np.argmin(value))] if len(s) else math.nan
        best = float(s.min()) if len(s) else math.nan
        stats["regret"] = (pick - best) / best if best > 0 else (0.0 if pick == best else math.inf)
        if proxy in CALIBRATED and np.isfinite(factors.get(proxy, math.nan)):
            error = np.abs(factors[proxy] * value - s) / np.where(s > 0, s, np.nan)
            stats["median_error"] = float(np.nanmedian(error)) if np.isfinite(error).any() else math.nan
        out[proxy] = stats
    return out


def _fmt(v: float, pct: bool = False) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return f"{100 * v:.0f} %" if pct else f"{v:.2f}"


def markdown(rows: list[dict], note: str) -> str:
    meshes = list(dict.fromkeys(r["mesh"] for r in rows))
    factors = {p: calibration(rows, p) for p in CALIBRATED}
    lines = [
        "# Fidelity of the support proxies against PrusaSlicer",
        "",
        "Written by `python -m benchmarks.bench_fidelity` (see its docstring for the method).",
        "",
        note,
        "",
        f"Global calibration (slicer filament mm per model mm^3): "
        + ", ".join(f"{p} {factors[p]:.4f}" for p in CALIBRATED),
        "",
        "Spearman rho / Kendall tau / top-1 regret (slicer support of the proxy's best shape over the slicer's best, minus 1); "
        "for the calibrated proxies also the median |error| against the slicer.",
        "",
    ]
    header = ["proxy"] + [f"{m} (n={sum(r['mesh'] == m for r in rows)})" for m in meshes]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    per_mesh = {m: mesh_statistics([r for r in rows if r["mesh"] == m], factors) for m in meshes}
    for proxy in PROXIES:
        cells = [proxy]
        for m in meshes:
            st = per_mesh[m][proxy]
            cell = f"{_fmt(st['rho'])} / {_fmt(st['tau'])} / {_fmt(st['regret'], pct=True)}"
            if "median_error" in st:
                cell += f" / err {_fmt(st['median_error'], pct=True)}"
            cells.append(cell)
        lines.append("| " + " | ".join(cells) + " |")
    seconds = [r["support_seconds"] for r in rows]
    ref_seconds = [r["reference_seconds"] for r in rows]
    lines += [
        "",
        f"Support model: {1e3 * np.median(seconds):.2f} ms a shape in these batches (median over meshes); "
        f"reference: {np.median(ref_seconds):.2f} s a shape.",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_fidelity", description=__doc__.split("\n\n")[0])
    parser.add_argument("--meshes", nargs="+", default=list(DEFAULT_MESHES), choices=sorted(CASES))
    parser.add_argument("--per-magnitude", type=int, default=6, help="random poses per magnitude (3 magnitudes, plus the rest)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--alpha-max", type=float, default=45.0)
    parser.add_argument("--size-mm", type=float, default=120.0, help="the rest shape's largest extent at the slicer")
    parser.add_argument("--quick", action="store_true", help="mushroom and bunny, 2 poses per magnitude")
    parser.add_argument("--slice-cache", type=Path, default=ROOT / ".bench_fidelity_slices.json")
    parser.add_argument("--markdown", type=Path)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--from-json", type=Path, help="only rebuild the table from an earlier --json")
    args = parser.parse_args(argv)
    from supportless.framework.atomic import atomic_write_text

    if args.from_json:
        data = json.loads(args.from_json.read_text())
        rows, note = data["rows"], data["note"]
    else:
        from supportless.experiments.measure.slicer import slicer_available

        if not slicer_available():
            print("bench_fidelity: PrusaSlicer is not installed (apt-get install prusa-slicer)", file=sys.stderr)
            return 2
        meshes = ["mushroom", "bunny"] if args.quick else args.meshes
        per = 2 if args.quick else args.per_magnitude
        slices = SliceCache(args.slice_cache)
        references = ReferenceCache(args.slice_cache.with_name(args.slice_cache.stem + "_reference.json"))
        rows = []
        started = time.perf_counter()
        for name in meshes:
            print(f"{name}:", flush=True)
            rows += measure_mesh(name, per, args.seed, slices, references, args.alpha_max, args.size_mm)
        note = (
            f"Machine: {machine()}. Meshes {', '.join(meshes)}; {1 + 3 * per} shapes each (rest, {per} random poses at each of "
            f"magnitudes {', '.join(f'{m:g}' for m in MAGNITUDES)} of the box bounds), alpha_max {args.alpha_max:g} "
            f"(slicer threshold {90 - args.alpha_max:g}), rest extent {args.size_mm:g} mm; {time.perf_counter() - started:.0f} s in all."
        )
    table = markdown(rows, note)
    print(table)
    if args.markdown:
        atomic_write_text(args.markdown, table)
    if args.json and not args.from_json:
        atomic_write_text(args.json, json.dumps({"note": note, "rows": rows}, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
