"""Pose runs (issue 21): figures re-posed through their skeleton, judged independently.

Each case is one ``supportless run ... +experiment=pose`` (the console script, as a
user runs it), and every figure of its row is measured on the files the run wrote
(``rest.stl``, ``deformed.stl``), not taken from the run's own record:

* support: the outcome judge of ``../shared/tools/evaluate_outcome.py`` (PrusaSlicer,
  the rest shape's largest extent at 50 mm), the mean over ``--spins`` turns about
  the print direction (``support_reduction_spins``), and its aligned Hausdorff
  distance, volume change and doubly covered fraction;
* surface edge strain |l'/l - 1| of the written surface, area-weighted (each facet
  gives each of its three edges a third of its rest area; an edge shared by two
  facets so gets a third of each), as p50 / p90 / p99 / max: computed here from the
  two STL files, independently of ``framework/problems/limits.py``;
* the optimisation's wall time from ``result.json`` (``seconds``).

Modes: ``deform`` (the pose preset), and with ``--orient`` also ``orient`` and
``orient_deform`` under the same preset, for "orient then pose removes X % of what
the best orientation leaves". ``--strain`` sweeps ``limits.strain`` (the front);
``none`` switches it off.

Usage::

    python -m benchmarks.bench_pose --cases figure bunny --strain 0.2
    python -m benchmarks.bench_pose --json docs/bench/pose.json --markdown docs/bench/pose.md
    python -m benchmarks.bench_pose --from-json docs/bench/pose.json --markdown docs/bench/pose.md
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from benchmarks.common import ROOT, SHARED_MESHES, machine

JUDGE = Path(os.environ.get("SUPPORTLESS_OUTCOME_JUDGE") or ROOT.parent / "shared" / "tools" / "evaluate_outcome.py")


@dataclass(frozen=True)
class PoseCase:
    """One shape of the pose table.

    Attributes
    ----------
    name : short label
    mesh : the run's mesh overrides (``mesh=figure``, or a file first)
    up : the print direction's axis name for the judge (``z`` or ``y``)
    overrides : further overrides (the printer, a hand-written skeleton)
    """

    name: str
    mesh: tuple[str, ...]
    up: str
    overrides: tuple[str, ...] = ()


def _shared(file: str) -> str:
    return str(SHARED_MESHES / file)


CASES = {
    case.name: case
    for case in [
        PoseCase("figure", ("mesh=figure",), "z"),
        # The same figure with a skeleton written by hand (shoulders, hips, knees, elbows).
        PoseCase("figure-hand", ("mesh=figure",), "z", ("handles=file", f"handles.path={ROOT / 'benchmarks' / 'skeletons' / 'figure.json'}")),
        PoseCase("cantilever", ("mesh=cantilever",), "z"),
        PoseCase("mushroom", ("mesh=mushroom",), "z"),
        PoseCase("arch", ("mesh=arch",), "z"),
        PoseCase("bunny", (_shared("stanford-bunny.obj"),), "y", ("printer=y_up",)),
        PoseCase("cow", (_shared("cow.obj"),), "y", ("printer=y_up",)),
        PoseCase("ogre", (_shared("ogre.obj"),), "y", ("printer=y_up",)),
        PoseCase("suzanne", (_shared("suzanne.obj"),), "y", ("printer=y_up",)),
        PoseCase("teapot", (_shared("teapot.obj"),), "y", ("printer=y_up",)),
        PoseCase("beetle", (_shared("beetle.obj"),), "y", ("printer=y_up",)),
    ]
}
SHARED_CASES = ("bunny", "cow", "ogre", "suzanne", "teapot", "beetle")


@dataclass
class PoseRow:
    """One run and what the independent measures say of it."""

    case: str
    mode: str
    strain_limit: str  # the limits.strain override: a number, none (off) or preset
    extra: list[str]
    command: str
    status: str = ""
    reduction: float | None = None  # turn-averaged, the outcome judge
    reduction_single: float | None = None  # one turn, the outcome judge
    rest_support_mm: float | None = None
    deformed_support_mm: float | None = None
    hausdorff_aligned: float | None = None
    volume_change: float | None = None
    doubly_covered: float | None = None
    strain: dict = field(default_factory=dict)
    optimisation_s: float | None = None
    wall_s: float | None = None
    app_reduction: float | None = None  # what the run's own judge reports
    app_noise: float | None = None  # and the noise it allows
    bound: str = ""


def surface_strain(rest_path: Path, deformed_path: Path) -> dict[str, float]:
    """Area-weighted quantiles of the surface edge strain between two STL files of one mesh.

    The files hold one triangle per facet in the same order (the run writes both from
    one face list), so facet f's corners correspond without any vertex merging.
    """
    import trimesh

    rest = trimesh.load(rest_path, force="mesh", process=False)
    deformed = trimesh.load(deformed_path, force="mesh", process=False)
    A = np.asarray(rest.vertices)[np.asarray(rest.faces)]
    B = np.asarray(deformed.vertices)[np.asarray(deformed.faces)]
    if A.shape != B.shape:
        raise ValueError(f"{rest_path} and {deformed_path} have different facet counts")
    strains, weights = [], []
    area = 0.5 * np.linalg.norm(np.cross(A[:, 1] - A[:, 0], A[:, 2] - A[:, 0]), axis=1)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        l0 = np.linalg.norm(A[:, j] - A[:, i], axis=1)
        l1 = np.linalg.norm(B[:, j] - B[:, i], axis=1)
        keep = l0 > 0
        strains.append(np.abs(l1[keep] / l0[keep] - 1.0))
        weights.append(area[keep] / 3.0)
    s, w = np.concatenate(strains), np.concatenate(weights)
    order = np.argsort(s, kind="stable")
    s, cumulative = s[order], np.cumsum(w[order])
    total = cumulative[-1]

    def quantile(q: float) -> float:
        return float(s[min(np.searchsorted(cumulative, q * total, side="left"), len(s) - 1)])

    return {"p50": quantile(0.5), "p90": quantile(0.9), "p99": quantile(0.99), "max": float(s[-1])}


def judge(rest: Path, deformed: Path, up: str, spins: int) -> dict:
    """The outcome judge's JSON line for one pair (the run writes both in the input's
    own frame, on the plate along the print direction ``up``)."""
    out = subprocess.run(
        [sys.executable, str(JUDGE), str(rest), str(deformed), "--up", up, "--spins", str(spins)],
        capture_output=True, text=True, check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def run_case(case: PoseCase, mode: str, strain: str, extra: list[str], spins: int, workdir: Path, reuse: bool = False) -> PoseRow:
    """One run of the app and its independent measurement; ``strain`` is a
    ``limits.strain`` value, ``none`` (off) or ``preset`` (the preset's own).
    ``reuse``: a finished run already in its folder is judged again, not run again."""
    label = "-".join([case.name, mode, strain, *extra]).replace("/", "_").replace("=", "_")
    folder = workdir / label
    strain_override = [] if strain == "preset" else [f"limits.strain={'null' if strain == 'none' else float(strain)}"]
    overrides = [
        *case.mesh, "+experiment=pose", f"mode={mode}", *case.overrides, *strain_override, *extra,
        f"hydra.run.dir={folder}", "output.renders=false", "output.progress=off",
    ]
    command = [str(Path(sys.executable).with_name("supportless")), "run", *overrides]
    row = PoseRow(case.name, mode, strain, list(extra), " ".join(["supportless", "run", *overrides[:-3]]))
    start = time.perf_counter()
    if reuse and (folder / "result.json").exists() and (folder / "deformed.stl").exists():
        done = subprocess.CompletedProcess(command, 0, "", "")
    else:
        done = subprocess.run(command, capture_output=True, text=True)
    row.wall_s = time.perf_counter() - start
    if done.returncode != 0:
        row.status = f"failed: {(done.stderr or done.stdout).strip().splitlines()[-1][:200] if (done.stderr or done.stdout).strip() else done.returncode}"
        return row
    result = json.loads((folder / "result.json").read_text())
    row.status = result.get("status", "")
    row.optimisation_s = result.get("seconds")
    after = (result.get("slicer") or {}).get("after") or {}
    row.app_reduction = after.get("slicer_support_reduction")
    row.app_noise = after.get("slicer_support_reduction_noise")
    limits = result.get("limits") or {}
    row.bound = ", ".join(
        f"{name} {v.get('value', 0):.3g}/{v['limit']:.3g}"
        for name, v in (limits.get("values") or {}).items()
        if isinstance(v, dict) and isinstance(v.get("limit"), (int, float)) and not isinstance(v.get("limit"), bool)
    )
    try:
        measured = judge(folder / "rest.stl", folder / "deformed.stl", case.up, spins)
    except subprocess.CalledProcessError as error:
        last = (error.stderr or "").strip().splitlines()
        row.status = f"the outcome judge failed: {last[-1][:160] if last else error.returncode}"
        return row
    row.reduction = measured.get("support_reduction_spins", measured.get("support_reduction"))
    row.reduction_single = measured.get("support_reduction")
    row.rest_support_mm = measured.get("rest_support_mm_spins", measured.get("rest_support_mm"))
    row.deformed_support_mm = measured.get("deformed_support_mm_spins", measured.get("deformed_support_mm"))
    row.hausdorff_aligned = measured.get("hausdorff_rel_aligned")
    row.volume_change = measured.get("volume_change")
    row.doubly_covered = measured.get("doubly_covered")
    row.strain = surface_strain(folder / "rest.stl", folder / "deformed.stl")
    return row


def _pct(v) -> str:
    return "" if v is None else f"{100 * v:+.1f} %" if isinstance(v, float) else str(v)


def _plain_pct(v) -> str:
    return "" if v is None else f"{100 * v:.1f} %"


def _judged(r: PoseRow) -> str:
    """The run's own judge: its reduction and the noise it allowed."""
    if r.app_reduction is None:
        return ""
    noise = f" +- {100 * r.app_noise:.1f} %" if r.app_noise is not None else ""
    return f"{_pct(-r.app_reduction)}{noise}"


def markdown(rows: list[PoseRow], spins: int, header: str) -> str:
    lines = [
        header,
        "",
        f"Support: the outcome judge (`../shared/tools/evaluate_outcome.py --spins {spins}`), the mean over "
        f"{spins} turns about the print direction; strain: the written surface's area-weighted edge strain "
        "(`benchmarks/bench_pose.py: surface_strain`); time: the optimisation (`result.json` `seconds`).",
        "",
        "| case | mode | limits.strain | support (turns) | one turn | the run's judge | Hausdorff (aligned) | volume | overlap | strain p50 / p90 / p99 / max | optimisation | status |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        strain = " / ".join(_plain_pct(r.strain.get(k)) for k in ("p50", "p90", "p99", "max")) if r.strain else ""
        extra = f" ({' '.join(r.extra)})" if r.extra else ""
        lines.append(
            f"| {r.case}{extra} | {r.mode} | {r.strain_limit} "
            f"| {_pct(-r.reduction if r.reduction is not None else None)} | {_pct(-r.reduction_single if r.reduction_single is not None else None)} "
            f"| {_judged(r)} "
            f"| {_plain_pct(r.hausdorff_aligned)} | {_pct(r.volume_change)} | {'' if r.doubly_covered is None else f'{r.doubly_covered:.2g}'} "
            f"| {strain} | {'' if r.optimisation_s is None else f'{r.optimisation_s:.1f} s'} | {r.status} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", nargs="+", default=["figure", *SHARED_CASES], choices=sorted(CASES))
    parser.add_argument("--modes", nargs="+", default=["deform"], choices=["deform", "orient", "orient_deform"])
    parser.add_argument("--strain", nargs="+", default=["preset"], help="limits.strain values; 'none' switches it off; 'preset' keeps the preset's")
    parser.add_argument("--extra", nargs="*", default=[], help="further overrides for every run (e.g. handles.pivot=centroid)")
    parser.add_argument("--spins", type=int, default=4)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--markdown", type=Path)
    parser.add_argument("--from-json", type=Path)
    parser.add_argument("--workdir", type=Path)
    parser.add_argument("--reuse", action="store_true", help="judge finished runs already in --workdir again instead of running them")
    args = parser.parse_args(argv)
    header = f"## Pose runs ({time.strftime('%Y-%m-%d %H:%M')}; {machine()})"
    if args.from_json:
        rows = [PoseRow(**r) for r in json.loads(args.from_json.read_text())]
    else:
        if not JUDGE.exists():
            print(f"error: the outcome judge {JUDGE} is missing. Fix: set SUPPORTLESS_OUTCOME_JUDGE", file=sys.stderr)
            return 2
        workdir = args.workdir or Path(tempfile.mkdtemp(prefix="bench_pose-"))
        rows = []
        for name in args.cases:
            for mode in args.modes:
                for strain in args.strain:
                    row = run_case(CASES[name], mode, strain, args.extra, args.spins, workdir, args.reuse)
                    rows.append(row)
                    print(json.dumps(asdict(row)), flush=True)
                    if args.json:
                        args.json.write_text(json.dumps([asdict(r) for r in rows], indent=1))
    text = markdown(rows, args.spins, header)
    print(text)
    if args.markdown:
        args.markdown.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
