"""Fidelity of every support proxy against PrusaSlicer's support filament.

For each mesh (the built-in 3D shapes and the shared meshes) a set of shapes
within the default distortion limits (:mod:`benchmarks.fidelity_shapes`): the
rest pose, random poses at three magnitudes stepped back into the limits, and
the points short PSO runs propose (their optimum and archive) with the default
energy and with the ``support`` preset. Every shape is sliced by PrusaSlicer
at ONE scale per mesh, the printer's print size: the rest shape's largest
extent in the print frame becomes ``--size-mm`` (default
``framework.problems.energy.DEFAULT_PRINT_SIZE_MM``, the scale the app's final judge
slices at) and every other shape of the mesh is printed at the rest shape's
scale (as ``slice_meshes(..., reference=0)`` does); results are cached by
:class:`benchmarks.slice_cache.SliceCache`. Each shape is scored by each proxy:

* ``overhang/<variant>`` -- the overhang energy's variants count, area,
  prism, smooth at threshold alpha_max (margin 0), and ``overhang/prism-m10``,
  the default energy's term (framework.problems.pipeline.DEFAULT_TERMS' parameters);
* ``column-cast`` -- experiments.measure.support.support_volume on the written surface;
* ``support`` -- the layer model (energies.support, its defaults) built at the
  slicer's scale (its mm per unit equals the slicer's, checked), and
  ``support/no-bridges`` (bridges supported);
* ``reference`` -- the polygon-exact reference of the same rules
  (energies.support_reference) on the proxy surface (``--no-reference`` skips it).

Per mesh and proxy, on all shapes and on the optimizer points alone: Spearman
rho and Kendall tau against the slicer (scipy), and the top-1 regret (the
slicer support of the proxy's best shape over the slicer's best, minus 1).
For the volume proxies also the median |error| against the slicer after ONE
global calibration (the median ratio of slicer filament mm to model mm^3 over
every shape of every mesh). The tables are written by :mod:`benchmarks.fidelity_tables`.

Usage::

    python -m benchmarks.bench_fidelity --quick          # mushroom and cow, few shapes, short runs
    python -m benchmarks.bench_fidelity --meshes mushroom bunny --per-magnitude 4
    python -m benchmarks.bench_fidelity --per-magnitude 5 --candidates 12 --evaluations 1500 --fewer ogre=40 --json /tmp/rows.json
    python -m benchmarks.bench_fidelity --noise --json /tmp/noise.json      # the slicer's own noise
    python -m benchmarks.bench_fidelity --from-json /tmp/rows.json /tmp/noise.json \
        --markdown docs/bench/fidelity.md --json docs/bench/fidelity.json

The slicer's own noise (``--noise``): the rest shape turned by a few degrees
about the print direction is one geometry, yet PrusaSlicer's support (its
axis-aligned support grid against the part) changes; that spread bounds how
well any proxy of the geometry can rank shapes whose support differs by as much.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.bench_outcome import CASES
from benchmarks.common import ROOT, machine
from benchmarks.fidelity_shapes import ENERGIES, distinct, optimizer_shapes, random_shapes
from benchmarks.fidelity_tables import markdown
from benchmarks.slice_cache import SliceCache
from supportless.experiments.measure.slicer import DEFAULT_TURNS

#: Every 3D mesh of bench_outcome.CASES: the built-in shapes, then the shared meshes.
DEFAULT_MESHES = tuple(name for name, case in CASES.items() if len(case.direction) == 3)
#: Shapes sliced per slicer call (PrusaSlicer runs one process per core within a call).
SLICE_CHUNK = 8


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
            from supportless.framework.plumbing.atomic import atomic_write_text

            atomic_write_text(self.path, json.dumps(self.entries))


def _profile(args):
    """The checked --slicer-config profile, or None; a bad one stops the benchmark with one line."""
    if args.slicer_config is None:
        return None
    from supportless.experiments.measure.slicer_profile import load_profile
    from supportless.framework.errors import SupportlessError

    try:
        return load_profile(args.slicer_config, "--slicer-config")
    except SupportlessError as error:
        raise SystemExit(f"error: {error}") from None


def slice_all(slices: SliceCache, meshes, up, scale: float, alpha_max: float, names, log=print) -> list[dict]:
    """Slicer results of every mesh at ``scale`` mm per unit, from the cache or sliced in chunks.

    Each chunk is one slice_meshes call whose first mesh is the reference, its
    largest extent printed at ``scale`` times that extent, so every mesh of the
    chunk is at ``scale`` (checked); failures are returned, not cached."""
    from supportless.experiments.measure.slicer import common_scale, slice_meshes

    keys = [slices.entry_key(V, F, up, scale, alpha_max) for V, F in meshes]
    todo = [i for i, k in enumerate(keys) if k not in slices.entries]
    found: dict[int, dict] = {}
    for start in range(0, len(todo), SLICE_CHUNK):
        chunk = todo[start : start + SLICE_CHUNK]
        extent = 1.0 / common_scale([meshes[chunk[0]][0]], up, 1.0)
        settings = slices.settings(scale * extent, max(200.0, 2.0 * scale * extent))
        started = time.perf_counter()
        results = slice_meshes([meshes[i] for i in chunk], up, alpha_max, names=[names[i] for i in chunk], settings=settings,
                               reference=0, turns=slices.turns)
        seconds = (time.perf_counter() - started) / len(chunk)
        for i, result in zip(chunk, results):
            entry = {**result.as_dict(), "slice_seconds": seconds}
            if result.ok:
                if not math.isclose(result.scale, scale, rel_tol=1e-6):
                    raise RuntimeError(f"slicer scale {result.scale} differs from the requested {scale}")
                slices.entries[keys[i]] = entry
            found[i] = entry
        if slices.path is not None:
            from supportless.framework.plumbing.atomic import atomic_write_text

            atomic_write_text(slices.path, json.dumps(slices.entries))
        log(f"    sliced {start + len(chunk)}/{len(todo)} ({seconds:.1f} s a shape)")
    return [slices.entries.get(k) or found[i] for i, k in enumerate(keys)]


def measure_mesh(name: str, args, slices: SliceCache, references: ReferenceCache | None, log=print) -> list[dict]:
    """One row per shape: its source, the slicer's support and every proxy's value."""
    from supportless.energies.overhang import OverhangEnergy
    from supportless.energies.raygrid import print_frame
    from supportless.energies.support import SupportEnergy
    from supportless.energies.support_reference import reference_support
    from supportless.experiments.measure.slicer import common_scale
    from supportless.experiments.measure.support import support_volume
    from supportless.framework.problems.energy import EnergyContext, Printer
    from supportless.framework.problems.limits import Limits
    from supportless.framework.problems.pipeline import DEFAULT_TERMS, HandleSpec, build_problem, prepare

    case = CASES[name]
    started = time.perf_counter()
    prepared = prepare(case.spec, handles=HandleSpec())
    log(f"    prepared in {time.perf_counter() - started:.0f} s")
    printer = Printer(tuple(float(v) for v in case.direction), args.alpha_max, args.size_mm)
    problem = build_problem(prepared, printer=printer, limits=Limits())
    shapes = random_shapes(problem, args.per_magnitude, args.seed)
    for energy in ENERGIES:
        shapes += optimizer_shapes(
            prepared, printer, energy, seeds=range(args.seed, args.seed + args.runs), evaluations=args.evaluations,
            swarm_size=args.swarm, candidates=args.candidates, log=log,
        )
    shapes = distinct(shapes)
    if len(shapes) > args.max_shapes:
        shapes = shapes[:1] + [shapes[i] for i in np.random.default_rng(args.seed).choice(np.arange(1, len(shapes)), args.max_shapes - 1, replace=False)]
    X = np.array([s.x for s in shapes])
    up = np.asarray(problem.printer.up)
    rest_V, _ = problem.rest()
    scale = common_scale([rest_V], up, args.size_mm)  # mm per unit: the rest extent becomes size_mm
    context = EnergyContext(problem.rig, problem.printer)
    batch = problem.batch(X)
    values: dict[str, np.ndarray] = {}
    for variant in ("count", "area", "prism", "smooth"):
        values[f"overhang/{variant}"] = OverhangEnergy(context, variant=variant)(batch)
    default_overhang = next(t for t in DEFAULT_TERMS if t.name == "overhang")
    values["overhang/prism-m10"] = OverhangEnergy(context, **dict(default_overhang.params))(batch)
    # The model's scale is the slicer's: its size_mm is the proxy's rest extent at that scale
    # (the proxy and the written surface differ slightly in extent).
    proxy_extent = float(np.ptp(problem.rig.rest_surface @ print_frame(up).T, axis=0).max())
    model = SupportEnergy(context, size_mm=scale * proxy_extent, normalize=False)
    if not math.isclose(model.mm_per_unit, scale, rel_tol=1e-9):
        raise RuntimeError(f"support model at {model.mm_per_unit} mm per unit, the slicer at {scale}")
    started = time.perf_counter()
    values["support"] = model.volume_mm3(batch)
    model_seconds = (time.perf_counter() - started) / len(X)
    values["support/no-bridges"] = SupportEnergy(context, bridges=False, size_mm=scale * proxy_extent, normalize=False).volume_mm3(batch)
    deformed = [problem.deform(x) for x in X]
    labels = [f"{name}-{s.label}" for s in shapes]
    sliced = slice_all(slices, deformed, up, scale, args.alpha_max, labels, log=log)
    rows = []
    for i, shape in enumerate(shapes):
        V, F = deformed[i]
        row = {
            "mesh": name, "shape": shape.label, "source": shape.source, "t": shape.t,
            "limits": {k: float(v) for k, v in shape.limits.items()},
            "slicer_mm": sliced[i].get("support_mm", math.nan), "slicer_message": sliced[i].get("message"), "scale": scale,
            "slicer_turns_mm": list(sliced[i].get("support_turns_mm") or ()),
            "column-cast": support_volume(V, F, up, args.alpha_max), "support_seconds": model_seconds,
        }
        if references is not None:
            surface = batch.surface_vertices[i]
            key = references.key(surface, problem.rig.surface_faces, up, scale, args.alpha_max)
            if key not in references.entries:
                clock = time.perf_counter()
                result = reference_support(
                    surface, problem.rig.surface_faces, up, threshold=90.0 - args.alpha_max, mm_per_unit=scale,
                    interface_mm=model.interface * scale, outline_mm=model.outline * scale,
                )
                references.entries[key] = {"volume_mm3": result.volume_mm3, "seconds": time.perf_counter() - clock}
                references.save()
            row["reference"] = references.entries[key]["volume_mm3"]
            row["reference_seconds"] = references.entries[key]["seconds"]
        row.update({k: float(v[i]) for k, v in values.items()})
        rows.append(row)
    counts = {source: sum(s.source == source for s in shapes) for source in dict.fromkeys(s.source for s in shapes)}
    log(f"    {len(rows)} shapes ({', '.join(f'{k} {v}' for k, v in counts.items())}); slicer "
        f"{min(r['slicer_mm'] for r in rows):.0f}-{max(r['slicer_mm'] for r in rows):.0f} mm")
    return rows


#: Turns of the rest shape about the print direction (degrees) for the slicer's own noise.
NOISE_TURNS = (1.0, 2.0, 3.0, 5.0, 8.0)


def turned_about(V: np.ndarray, up: np.ndarray, degrees: float) -> np.ndarray:
    """V turned by ``degrees`` about the axis ``up`` through its centroid (Rodrigues)."""
    k = np.asarray(up, float) / np.linalg.norm(up)
    a = np.radians(degrees)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    R = np.eye(3) + np.sin(a) * K + (1.0 - np.cos(a)) * K @ K
    c = V.mean(axis=0)
    return (V - c) @ R.T + c


def measure_noise(name: str, args, slices: SliceCache, log=print) -> list[float]:
    """The slicer's support of the rest shape and of copies turned about the print
    direction (:data:`NOISE_TURNS`), all at the rest shape's scale: one geometry, so their
    spread is the slicer's own noise (its support grid against the part), which no proxy of
    the geometry can rank."""
    from supportless.experiments.measure.slicer import common_scale
    from supportless.framework.problems.energy import Printer
    from supportless.framework.problems.pipeline import HandleSpec, build_problem, prepare

    case = CASES[name]
    prepared = prepare(case.spec, handles=HandleSpec())
    problem = build_problem(prepared, printer=Printer(tuple(float(v) for v in case.direction), args.alpha_max, args.size_mm))
    up = np.asarray(problem.printer.up)
    rest_V, faces = problem.rest()
    scale = common_scale([rest_V], up, args.size_mm)
    meshes = [(rest_V, faces)] + [(turned_about(rest_V, up, d), faces) for d in NOISE_TURNS]
    names = [f"{name}-rest"] + [f"{name}-turned{d:g}" for d in NOISE_TURNS]
    return [entry.get("support_mm", math.nan) for entry in slice_all(slices, meshes, up, scale, args.alpha_max, names, log=log)]


def _parser() -> argparse.ArgumentParser:
    from supportless.framework.problems.energy import DEFAULT_PRINT_SIZE_MM

    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_fidelity", description=__doc__.split("\n\n")[0])
    parser.add_argument("--meshes", nargs="+", default=list(DEFAULT_MESHES), choices=sorted(CASES))
    parser.add_argument("--per-magnitude", type=int, default=6, help="random poses per magnitude (3 magnitudes, plus the rest)")
    parser.add_argument("--runs", type=int, default=2, help="PSO runs (seeds) per energy preset")
    parser.add_argument("--evaluations", type=int, default=2000, help="PSO budget of each run")
    parser.add_argument("--candidates", type=int, default=None, help="the optimum and the best archive points of each run, at most this many (default all: 1 + 16)")
    parser.add_argument("--swarm", type=int, default=30, help="PSO particles")
    parser.add_argument("--max-shapes", type=int, default=1000, help="at most this many shapes per mesh (the rest and a random choice)")
    parser.add_argument("--fewer", nargs="*", default=[], metavar="MESH=N", help="at most N shapes on these meshes (e.g. ogre=40)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--alpha-max", type=float, default=45.0)
    parser.add_argument("--size-mm", type=float, default=DEFAULT_PRINT_SIZE_MM, help="the rest shape's largest extent at the slicer (the printer's print size)")
    parser.add_argument("--no-reference", action="store_true", help="skip the polygon reference (about 1 s a shape)")
    parser.add_argument("--quick", action="store_true", help="mushroom and cow, 1 pose per magnitude, one 300-evaluation run per energy")
    parser.add_argument("--slice-cache", type=Path, default=ROOT / ".bench_fidelity_slices.json")
    parser.add_argument("--markdown", type=Path)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--turns", type=int, default=DEFAULT_TURNS, help="every slicer figure: the mean over this many turns about the print direction")
    parser.add_argument("--slicer-config", type=Path, default=None, metavar="PROFILE.ini", help="slice with this PrusaSlicer profile (checked first)")
    parser.add_argument("--noise", action="store_true", help="only the slicer's noise: the rest shape turned about the print direction")
    parser.add_argument("--from-json", type=Path, nargs="+", help="only rebuild the table from earlier --json files (rows and noise merged)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from supportless.framework.plumbing.atomic import atomic_write_text

    if args.from_json:
        rows, notes, failures, noise = [], [], {}, {}
        for path in args.from_json:
            data = json.loads(path.read_text())
            rows += data["rows"]
            notes.append(data["note"])
            failures.update(data.get("failures", {}))
            noise.update(data.get("noise", {}))
        note = " ".join(notes)
    elif args.noise:
        slices = SliceCache(args.slice_cache, turns=args.turns, profile=_profile(args))
        started = time.perf_counter()
        noise = {}
        for name in args.meshes:
            print(f"{name} (noise):", flush=True)
            try:
                noise[name] = measure_noise(name, args, slices)
            except Exception as error:
                print(f"  {name} FAILED: {type(error).__name__}: {error}", flush=True)
        note = (
            f"Slicer noise: the rest shape and copies turned by {', '.join(f'{d:g}' for d in NOISE_TURNS)} degrees about the "
            f"print direction, at the rest's scale ({args.size_mm:g} mm); {time.perf_counter() - started:.0f} s."
        )
        rows, failures = [], {}
        if args.json:
            atomic_write_text(args.json, json.dumps({"note": note, "rows": [], "noise": noise}, indent=1, default=float))
        print(json.dumps(noise, indent=1))
        return 0
    else:
        noise = {}
        from supportless.experiments.measure.slicer import slicer_available

        if not slicer_available():
            print("bench_fidelity: PrusaSlicer is not installed (apt-get install prusa-slicer)", file=sys.stderr)
            return 2
        if args.quick:
            args.meshes, args.per_magnitude, args.runs, args.evaluations = ["mushroom", "cow"], 1, 1, 300
        fewer = {k: int(v) for k, v in (item.split("=", 1) for item in args.fewer)}
        slices = SliceCache(args.slice_cache, turns=args.turns, profile=_profile(args))
        references = None if args.no_reference else ReferenceCache(args.slice_cache.with_name(args.slice_cache.stem + "_reference.json"))
        rows, failures = [], {}
        started = time.perf_counter()
        for name in args.meshes:
            print(f"{name}:", flush=True)
            clock = time.perf_counter()
            mesh_args = argparse.Namespace(**{**vars(args), "max_shapes": min(args.max_shapes, fewer.get(name, args.max_shapes))})
            try:
                rows += measure_mesh(name, mesh_args, slices, references)
            except Exception as error:  # one mesh that cannot be prepared or sliced is reported, not fatal
                failures[name] = f"{type(error).__name__}: {str(error).splitlines()[0] if str(error) else ''}"
                print(f"  {name} FAILED: {failures[name]}", flush=True)
            print(f"  {name}: {time.perf_counter() - clock:.0f} s", flush=True)
            if args.json:  # keep what is done if a later mesh fails
                atomic_write_text(args.json, json.dumps({"note": "(partial)", "rows": rows, "failures": failures}, indent=1, default=float))
        note = (
            f"Machine: {machine()}. Meshes {', '.join(args.meshes)}. Per mesh: the rest, {args.per_magnitude} random poses at each of "
            f"magnitudes 0.25, 0.5, 1 of the box bounds (stepped back into the default limits), and the optimum and archive "
            f"(16 distinct feasible points{'' if args.candidates is None else f'; the best {args.candidates} with the optimum'}) of {args.runs} PSO run(s) ({args.swarm} particles, {args.evaluations} evaluations) "
            f"with each of the energies default and support, stepped back into the limits on the written result"
            + (f"; at most {', '.join(f'{k} {v}' for k, v in fewer.items())} shapes (a random choice, the rest kept)" if fewer else "")
            + f". alpha_max {args.alpha_max:g} (slicer threshold {90 - args.alpha_max:g}), the rest shape's largest extent "
            f"{args.size_mm:g} mm (every shape at its scale); {time.perf_counter() - started:.0f} s in all."
        )
    table = markdown(rows, note, failures, noise)
    print(table)
    if args.markdown:
        atomic_write_text(args.markdown, table)
    if args.json:  # with --from-json: the files merged
        atomic_write_text(args.json, json.dumps({"note": note, "rows": rows, "failures": failures, "noise": noise}, indent=1, default=float))
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # numba's TBB teardown can spin (see bench_outcome)
