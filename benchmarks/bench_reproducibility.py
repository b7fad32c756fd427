"""How much a result hinges on one volume-mesh draw and one seed (issue 27).

fTetWild returns a different volume mesh on every call. This benchmark draws
``--draws`` volume meshes of each shared mesh once (the app's own meshing,
with no cache), writes each as a run would (volume.npz), and then runs the
console script on every (draw, seed) with ``volume.path=`` pointing at it, so
that every configuration sees the same draws. Every figure is the app's
judge: PrusaSlicer, the mean over 4 turns about the print direction, the shape
as given printed at 50 mm.

Usage::

    python -m benchmarks.bench_reproducibility --cases bunny --presets pose --draws 5 --seeds 0 1 2 \\
        --config base= --json docs/bench/reproducibility.json
    python -m benchmarks.bench_reproducibility --from-json docs/bench/reproducibility.json --markdown docs/bench/reproducibility.md

``--config NAME=OVERRIDES`` (repeatable; overrides separated by spaces) names
each configuration compared, e.g. ``--config "restarts3=optimizer.restarts=3 orientation.candidates=1"``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import statistics
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from benchmarks.bench_orient_pose import CASES, PRESETS, number, percent_change, run_console
from benchmarks.common import machine


@dataclass
class Row:
    case: str
    preset: str
    config: str
    draw: int
    seed: int
    command: str
    status: str = ""
    reduction: float | None = None
    noise: float | None = None
    deformation_share: float | None = None
    placement: str | None = None
    wall_s: float | None = None
    optimisation_s: float | None = None
    judge_s: float | None = None
    volume_vertices: int | None = None


def draw_volume_meshes(case_name: str, draws: int, folder: Path, edge_length: float | None = None) -> list[tuple[Path, float]]:
    """``draws`` fTetWild volume meshes of the case's surface (no cache), each written as a run's volume.npz
    (at ``edge_length``, relative to the diagonal; None: VolumeOptions' default)."""
    from supportless.experiments.replay import write_volume_mesh
    from supportless.framework.plumbing.cache import Cache
    from supportless.framework.problems.pipeline import build_solid, load_input
    from supportless.framework.rigging.volume import VolumeOptions

    first = CASES[case_name].mesh[0]  # a file path, or mesh=NAME for a built-in
    mesh_spec = f"builtin:{first.split('=', 1)[1]}" if first.startswith("mesh=") else first
    mesh, _, builtin = load_input(mesh_spec)
    out = []
    options = VolumeOptions() if edge_length is None else VolumeOptions(edge_length=edge_length)
    tag = "" if edge_length is None else f"-e{edge_length:g}"
    for d in range(draws):
        path = folder / f"{case_name}{tag}-draw{d}.npz"
        if not path.exists():
            start = time.perf_counter()
            solid, _ = build_solid(mesh, options, Cache(enabled=False), builtin=builtin)
            write_volume_mesh(path, solid.vertices, solid.elements)
            out.append((path, time.perf_counter() - start))
        else:
            out.append((path, float("nan")))
    return out


def run_row(case_name: str, preset: str, config: str, overrides: list[str], draw: int, volume: Path, seed: int, workdir: Path) -> Row:
    case = CASES[case_name]
    folder = workdir / f"{case_name}-{preset}-{config}-d{draw}-s{seed}"
    args = [
        *case.mesh, *PRESETS[preset], *case.overrides, *overrides, "printer.size_mm=50", f"seed={seed}", f"volume.path={volume}",
        f"hydra.run.dir={folder}", "output.renders=false", "output.progress=off",
    ]
    row = Row(case_name, preset, config, draw, seed, " ".join(["supportless", "run", *map(shlex.quote, args[:-3])]))
    row.wall_s, failure, result = run_console(args, folder)
    if failure is not None:
        row.status = failure
        return row
    row.status = result.get("status", "")
    row.optimisation_s = result.get("seconds")
    row.judge_s = (result.get("selection") or {}).get("seconds")
    after = (result.get("slicer") or {}).get("after") or {}
    row.reduction, row.noise = after.get("slicer_support_reduction"), after.get("slicer_support_reduction_noise")
    row.deformation_share = after.get("deformation_share")
    row.placement = (result.get("orientation") or {}).get("turn")
    row.volume_vertices = (result.get("mesh") or {}).get("volume_vertices")
    return row


def summary(rows: list[dict]) -> list[dict]:
    """Per (case, preset, config): median, range and points of spread of the reduction; median seconds."""
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["case"], r["preset"], r["config"]), []).append(r)
    out = []
    for (case, preset, config), members in groups.items():
        values = [r["reduction"] for r in members if r["reduction"] is not None]
        seconds = [r["optimisation_s"] + (r["judge_s"] or 0.0) for r in members if r["optimisation_s"] is not None]
        out.append({
            "case": case, "preset": preset, "config": config, "runs": len(members), "judged": len(values),
            "median": statistics.median(values) if values else None,
            "best": max(values) if values else None, "worst": min(values) if values else None,
            "range_points": 100 * (max(values) - min(values)) if values else None,
            "median_seconds": statistics.median(seconds) if seconds else None,
            "median_wall_s": statistics.median([r["wall_s"] for r in members]) if members else None,
        })
    return out


def markdown(data: dict) -> str:
    rows = data["rows"]
    lines = [
        "| mesh | preset | config | runs | median change | range | spread (points) | median optimisation + judge s | median wall s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary(rows):
        cells = [
            s["case"], s["preset"], s["config"], f"{s['judged']}/{s['runs']}", percent_change(s["median"]), f"{percent_change(s['best'])} to {percent_change(s['worst'])}",
            number(s["range_points"], "{:.1f}"), number(s["median_seconds"], "{:.0f}"), number(s["median_wall_s"], "{:.0f}"),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "| mesh | preset | config | draw | seed | change | noise | deformation | placement | volume vertices | wall s | status |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        cells = [
            r["case"], r["preset"], r["config"], str(r["draw"]), str(r["seed"]), percent_change(r["reduction"]),
            number(None if r["noise"] is None else 100 * r["noise"], "{:.1f}%"), percent_change(r["deformation_share"]), r["placement"] or "",
            number(r["volume_vertices"], "{}"), number(r["wall_s"], "{:.0f}"), r["status"],
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", nargs="+", default=["bunny"])
    parser.add_argument("--presets", nargs="+", default=["pose"], choices=list(PRESETS))
    parser.add_argument("--draws", type=int, default=5)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--config", action="append", default=[], help="NAME=OVERRIDES (space-separated); default base=")
    parser.add_argument("--edge-length", type=float, help="the draws' volume.edge_length (and the runs'); default VolumeOptions'")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--markdown", type=Path)
    parser.add_argument("--from-json", type=Path)
    parser.add_argument("--workdir", type=Path)
    args = parser.parse_args(argv)
    if args.from_json:
        data = json.loads(args.from_json.read_text())
    else:
        configs = [c.split("=", 1) for c in (args.config or ["base="])]
        workdir = args.workdir or Path(tempfile.mkdtemp(prefix="reproducibility-"))
        workdir.mkdir(parents=True, exist_ok=True)
        data = {"machine": machine(), "command": "python -m benchmarks.bench_reproducibility " + " ".join(argv or sys.argv[1:]),
                "draw_seconds": {}, "rows": []}
        if args.json and args.json.exists():
            data = json.loads(args.json.read_text())  # go on from a run that was stopped
        done = {(r["case"], r["preset"], r["config"], r["draw"], r["seed"]) for r in data["rows"]}
        for case in args.cases:
            volumes = draw_volume_meshes(case, args.draws, workdir, args.edge_length)
            edge = [] if args.edge_length is None else [f"volume.edge_length={args.edge_length:g}"]
            data["draw_seconds"].setdefault(case, [s for _, s in volumes])
            for preset in args.presets:
                for name, overrides in configs:
                    for d, (volume, _) in enumerate(volumes):
                        for seed in args.seeds:
                            if (case, preset, name, d, seed) in done:
                                continue
                            row = run_row(case, preset, name, [*edge, *overrides.split()], d, volume, seed, workdir)
                            data["rows"].append(asdict(row))
                            print(json.dumps(asdict(row)), flush=True)
                            if args.json:
                                args.json.write_text(json.dumps(data, indent=1))
    if args.markdown:
        args.markdown.write_text(markdown(data))
    print(markdown(data))
    return 0


if __name__ == "__main__":
    sys.exit(main())
