"""Large meshes: preparation per stage, cold and warm, and the peak memory of a default run (issue 11).

``python -m benchmarks.bench_large`` prints two Markdown tables:

1. Each preparation stage of the shared ogre (124k facets) and bunny (69k),
   cold (an empty cache directory) and warm (a second process reading that
   cache), each in a fresh interpreter, as a second ``supportless run`` would
   be: load (parse + repair, or the cached arrays), the volume mesh (decimation
   + fTetWild), small parts, handles, weights (bounded biharmonic weights and
   their interpolation to the full-resolution surface), then what the app adds
   before optimising: the print-direction notice, the problem (the default
   energies' and limits' precomputation, after numba's set-up on the first
   compiled call of the process, timed apart), the output LBS matrix and a
   first evaluation. Imports are timed apart (the same for every mesh).
2. ``supportless run mesh=file mesh.path=<ogre> printer=y_up`` (the command a
   user types; the ogre is +y up) with the default final judge (PrusaSlicer,
   a separate process) and with ``select.slicer_top_k=0``, cold and warm: wall
   time, the run's own ``prepare_seconds`` and the peak resident memory of the
   run's processes (``getrusage(RUSAGE_CHILDREN).ru_maxrss`` of a fresh
   wrapper: the largest of the app and the slicers it starts, like
   ``/usr/bin/time -v``).

``--meshes ogre`` limits part 1; ``--no-runs`` skips part 2; ``--before COMMIT``
adds that commit's rows to part 1 (a checkout by ``git archive``, first on
PYTHONPATH), each before this tree's, so that both are measured in one sitting.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from numba import njit

from .common import ROOT, SHARED_MESHES, machine, table

MESHES = {"ogre": "ogre.obj", "bunny": "stanford-bunny.obj"}
#: Both meshes are modelled +y up (../shared/meshes/README.md).
UP = (0.0, 1.0, 0.0)
PREPARE_STAGES = ("load", "volume mesh", "small parts", "handles", "weights")
APP_STAGES = ("direction notice", "numba start", "problem (energies + limits)", "output LBS", "first evaluation")


def _mesh_path(name: str) -> Path:
    path = SHARED_MESHES / MESHES[name]
    if not path.exists():
        raise SystemExit(f"{path} is absent: the benchmark needs ../shared/meshes")
    return path


def stages(mesh: str, cache_dir: str) -> dict[str, float]:
    """Seconds of each stage of one preparation in this process (the child's job)."""
    started = time.perf_counter()
    import igl  # noqa: F401  (imports timed apart: every run pays them once)
    import pytetwild  # noqa: F401
    import scipy.spatial  # noqa: F401
    import trimesh  # noqa: F401

    from supportless.framework.plumbing.cache import Cache
    from supportless.framework.problems.pipeline import prepare

    seconds = {"imports": time.perf_counter() - started}
    cache = Cache(cache_dir)
    prepared = prepare(mesh, cache=cache)
    seconds.update(prepared.seconds)
    return app_stages(prepared, mesh, cache, seconds)


def app_stages(prepared, mesh: str, cache, seconds: dict) -> dict:
    """``seconds`` with what the app does after ``prepare``, timed, and the run's sizes
    (also called by a checkout's ``--before`` child: the imports are that checkout's)."""
    from supportless.experiments.print_direction import with_direction_notice
    from supportless.framework.problems.energy import Printer
    from supportless.framework.problems.limits import Limits
    from supportless.framework.problems.pipeline import build_problem

    lap = time.perf_counter()

    def mark(name: str) -> None:
        nonlocal lap
        now = time.perf_counter()
        seconds[name] = now - lap
        lap = now

    prepared = with_direction_notice(prepared, mesh, UP, label=Path(mesh).name)
    mark("direction notice")
    # The first call of any compiled kernel in a process sets up numba's typing
    # context (a fixed cost of every run, whatever the mesh): timed on its own so
    # that the next column is the energies' and limits' own precomputation.
    _first_compiled_call(np.ones(3))
    mark("numba start")
    problem = build_problem(prepared, printer=Printer(UP), limits=Limits())
    mark("problem (energies + limits)")
    problem.output.lbs
    mark("output LBS")
    problem.evaluate_constrained(problem.rest_point()[None])
    mark("first evaluation")
    seconds["hits"] = cache.hits
    seconds["misses"] = cache.misses
    seconds["facets"] = len(prepared.output.faces)
    seconds["tets"] = len(prepared.rig.solid.elements)
    return seconds


@njit(cache=True)
def _first_compiled_call(values):
    return values.sum()


#: ``--before COMMIT``: the same stages in a checkout whose ``prepare`` has no
#: ``Prepared.seconds``, by wrapping the pipeline's own calls in timers.
_BEFORE_STAGES = """
import json, sys, time
started = time.perf_counter()
import igl, pytetwild, scipy.spatial, trimesh
from supportless.framework.plumbing.cache import Cache
import supportless.framework.problems.pipeline as pipeline
from benchmarks.bench_large import app_stages
seconds = {"imports": time.perf_counter() - started}
def timed(name, fn):
    def wrapped(*a, **k):
        t = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            seconds[name] = seconds.get(name, 0.0) + time.perf_counter() - t
    return wrapped
pipeline.load_input = timed("load", pipeline.load_input)
pipeline.build_solid = timed("volume mesh", pipeline.build_solid)
pipeline.small_parts.plan = timed("small parts", pipeline.small_parts.plan)
pipeline.choose_handles = timed("handles", pipeline.choose_handles)
mesh, cache = sys.argv[1], Cache(sys.argv[2])
t = time.perf_counter()
prepared = pipeline.prepare(mesh, cache=cache)
total = time.perf_counter() - t
seconds["weights"] = total - sum(seconds.get(k, 0.0) for k in ("load", "volume mesh", "small parts", "handles"))
print(json.dumps(app_stages(prepared, mesh, cache, seconds)))
"""


def checkout(commit: str, folder: Path) -> Path:
    """The folder to put first on PYTHONPATH so that ``supportless`` imports ``commit``'s tree."""
    source, path = folder / "source", folder / "path"
    source.mkdir(parents=True)
    archive = subprocess.run(["git", "archive", commit], cwd=ROOT, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(source)], input=archive, check=True)
    (path / "supportless").mkdir(parents=True)
    for package in ("framework", "energies", "optimizers", "experiments"):
        (path / "supportless" / package).symlink_to(source / package)
    return path


def _child_stages(mesh: str, cache_dir: str, tree: Path | None = None) -> dict[str, float]:
    if tree is None:
        command, env = [sys.executable, "-m", "benchmarks.bench_large", "--stages-of", mesh, cache_dir], dict(os.environ)
    else:
        command, env = [sys.executable, "-c", _BEFORE_STAGES, mesh, cache_dir], {**os.environ, "PYTHONPATH": str(tree)}
    proc = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise SystemExit(f"stage timing of {mesh} failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def stage_table(names: list[str], before: str | None = None) -> str:
    """Part 1; with ``before`` (a commit), that checkout's row before this tree's, interleaved."""
    header = ["mesh", "cache", *(["version"] if before else []), *PREPARE_STAGES, *APP_STAGES, "preparation total (s)", "imports (s)", "cache hits / misses"]
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-large-") as scratch:
        versions: dict[str, Path | None] = {"this tree": None}
        if before:
            versions = {before: checkout(before, Path(scratch) / "before"), "this tree": None}
        for tree in versions.values():  # compile each tree's numba kernels outside the timings
            _child_stages("builtin:mushroom", str(Path(scratch) / f"warm-up-{tree is None}"), tree)
        for name in names:
            for label in ("cold", "warm"):
                for version, tree in versions.items():
                    s = _child_stages(str(_mesh_path(name)), str(Path(scratch) / f"cache-{name}-{tree is None}"), tree)
                    total = sum(s[k] for k in (*PREPARE_STAGES, *APP_STAGES))
                    rows.append(
                        [f"{name} ({s['facets']:,} facets, {s['tets']:,} tets)", label, *([version] if before else [])]
                        + [s[k] for k in (*PREPARE_STAGES, *APP_STAGES)]
                        + [total, s["imports"], f"{s['hits']} / {s['misses']}"]
                    )
    return table(header, rows)


_WRAPPER = (
    "import resource, subprocess, sys, time\n"
    "t = time.perf_counter(); rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode\n"
    "print(rc, time.perf_counter() - t, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
)


def app_run(overrides: list[str], cache_dir: str, out_dir: str) -> dict[str, float]:
    """One ``supportless run`` in a fresh wrapper process: wall seconds, prepare_seconds, peak RSS (MB)."""
    command = [sys.executable, "-m", "supportless.experiments.run", *overrides, f"hydra.run.dir={out_dir}"]
    env = {**os.environ, "SUPPORTLESS_CACHE_DIR": cache_dir}
    proc = subprocess.run([sys.executable, "-c", _WRAPPER, *command], cwd=ROOT, env=env, capture_output=True, text=True, check=False)
    rc, wall, max_kb = proc.stdout.split()
    if int(rc) != 0:
        raise SystemExit(f"supportless run {' '.join(overrides)} failed with exit status {rc}; see {out_dir}")
    record = json.loads((Path(out_dir) / "result.json").read_text())
    return {"wall": float(wall), "prepare": float(record["prepare_seconds"]), "rss_mb": int(max_kb) / 1024}


def run_table() -> str:
    ogre = _mesh_path("ogre")
    base = ["mesh=file", f"mesh.path={ogre}", "printer=y_up"]
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-large-runs-") as tmp:
        for judge, extra in (("PrusaSlicer (default)", []), ("none (select.slicer_top_k=0)", ["select.slicer_top_k=0"])):
            cache = str(Path(tmp) / f"cache-{len(extra)}")
            for label in ("cold", "warm"):
                measured = app_run(base + extra, cache, str(Path(tmp) / f"run-{len(extra)}-{label}"))
                rows.append([judge, label, measured["wall"], measured["prepare"], measured["rss_mb"]])
    header = ["final judge", "cache", "wall (s)", "prepare_seconds (s, result.json)", "peak RSS (MB, largest process)"]
    command = "`supportless run " + " ".join(base).replace(str(ogre), "../shared/meshes/ogre.obj") + " [select.slicer_top_k=0]`"
    return f"{command}, 6000 evaluations of PSO:\n\n" + table(header, rows)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--meshes", nargs="+", choices=sorted(MESHES), default=["ogre", "bunny"])
    parser.add_argument("--no-runs", action="store_true", help="skip the supportless runs (part 2)")
    parser.add_argument("--before", metavar="COMMIT", help="part 1 for that commit too, interleaved with this tree (one sitting)")
    parser.add_argument("--stages-of", nargs=2, metavar=("MESH", "CACHE_DIR"), help=argparse.SUPPRESS)
    return parser


def main(argv: list[str] | None = None) -> None:
    args = _parser().parse_args(argv)
    if args.stages_of:
        print(json.dumps(stages(*args.stages_of)))
        return
    load = os.getloadavg()
    parts = [f"Machine: {machine()}; load average {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} (1 / 5 / 15 min) at the start"]
    parts.append("Preparation per stage, seconds (each row a fresh interpreter; warm reads the cold row's cache):\n\n" + stage_table(args.meshes, args.before))
    if not args.no_runs:
        parts.append(run_table())
    print("\n\n".join(parts))


if __name__ == "__main__":
    main()
