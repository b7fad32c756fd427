"""Orient and pose as one search (issue 26): every mode of the app on the shared meshes, both presets.

Each row is one ``supportless run`` (the console script, as a user runs it) at
the independent judge's scale (``printer.size_mm=50``), in one of:

* ``deform``: the placement as given, deformed;
* ``orient``: the best rigid turn alone (read from the sequential run's
  orientation judge: the same slices, not a run of its own);
* ``sequential``: ``orientation.candidates=1``, orient (the slicer judges the
  turns alone), then deform that one;
* ``joint``: ``orientation.candidates=K`` (default 3), the shape as given and
  the best K - 1 distinct turns each deformed, all judged together.

under the default limits (keep the shape) and under ``+experiment=pose``.
Every support figure is the app's judge: PrusaSlicer, the mean over 4 turns
about the print direction, every shape printed at the scale that puts the
shape as given's largest extent at 50 mm; with ``--judge`` the written
``rest.stl`` / ``deformed.stl`` of each run are also measured by
``../shared/tools/evaluate_outcome.py --spins 4`` (independent of the
project's code: its reduction, aligned Hausdorff and volume change).

Usage::

    python -m benchmarks.bench_orient_pose --cases bunny cow --presets default pose --json docs/bench/orient_pose.json
    python -m benchmarks.bench_orient_pose --from-json docs/bench/orient_pose.json --markdown docs/bench/orient_pose.md
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from benchmarks.bench_pose import CASES as POSE_CASES, SHARED_CASES, PoseCase, _shared, judge
from benchmarks.common import machine

# The pose table's shapes and the one mechanical part (a CAD surface, printed +z up as modelled).
CASES = {**POSE_CASES, "fandisk": PoseCase("fandisk", (_shared("fandisk.obj"),), "z")}

PRESETS = {"default": (), "pose": ("+experiment=pose",)}
MODES = ("deform", "sequential", "joint")


@dataclass
class Row:
    case: str
    preset: str
    mode: str
    command: str
    status: str = ""
    wall_s: float | None = None
    optimisation_s: float | None = None
    judge_s: float | None = None
    given_mm: float | None = None
    after_mm: float | None = None
    reduction: float | None = None
    noise: float | None = None
    orientation_share: float | None = None
    deformation_share: float | None = None
    placement: str | None = None
    placements: list = field(default_factory=list)
    outcome: dict = field(default_factory=dict)


def _overrides(mode: str, candidates: int) -> list[str]:
    if mode == "deform":
        return ["mode=deform"]
    return ["mode=orient_deform", f"orientation.candidates={1 if mode == 'sequential' else candidates}"]


def run_console(args: list[str], folder: Path) -> tuple[float, str | None, dict | None]:
    """``supportless run ARGS`` (its output in ``folder``): (wall seconds, why it failed or None, its result.json or None)."""
    start = time.perf_counter()
    done = subprocess.run([str(Path(sys.executable).with_name("supportless")), "run", *args], capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        tail = (done.stderr or done.stdout).strip().splitlines()
        return wall, f"failed: {tail[-1][:200] if tail else done.returncode}", None
    return wall, None, json.loads((folder / "result.json").read_text())


def run_row(case_name: str, preset: str, mode: str, workdir: Path, candidates: int, spins: int, seed: int) -> list[Row]:
    case = CASES[case_name]
    folder = workdir / f"{case_name}-{preset}-{mode}-s{seed}"
    overrides = [
        *case.mesh, *PRESETS[preset], *case.overrides, *_overrides(mode, candidates), "printer.size_mm=50", f"seed={seed}",
        f"hydra.run.dir={folder}", "output.renders=false", "output.progress=off",
    ]
    row = Row(case_name, preset, mode, " ".join(["supportless", "run", *overrides[:-3]]))
    row.wall_s, failure, result = run_console(overrides, folder)
    if failure is not None:
        row.status = failure
        return [row]
    row.status = result.get("status", "")
    row.optimisation_s = result.get("seconds")
    selection = result.get("selection") or {}
    row.judge_s = selection.get("seconds")
    slicer = result.get("slicer") or {}
    before, after = slicer.get("before") or {}, slicer.get("after") or {}
    row.given_mm, row.after_mm = before.get("slicer_support_mm"), after.get("slicer_support_mm")
    row.reduction, row.noise = after.get("slicer_support_reduction"), after.get("slicer_support_reduction_noise")
    row.orientation_share, row.deformation_share = after.get("orientation_share"), after.get("deformation_share")
    row.placement = (result.get("orientation") or {}).get("turn")
    row.placements = result.get("placements") or []
    rows = [row]
    if mode == "sequential":
        # orient alone: the sequential run's own orientation judge (the same slices).
        judged = (result.get("orientation") or {}).get("judged") or []
        given = judged[0]["slicer_support_mm"] if judged else None
        measured = [j for j in judged if j.get("slicer_support_mm") is not None]
        if given and measured:
            best = min(measured, key=lambda j: j["slicer_support_mm"])
            rows.insert(0, Row(case_name, preset, "orient", row.command + " (its orientation judge)", "judged", given_mm=given,
                               after_mm=best["slicer_support_mm"], reduction=1 - best["slicer_support_mm"] / given,
                               placement=best["orientation"]))
    if spins > 0:
        try:
            row.outcome = judge(folder / "rest.stl", folder / "deformed.stl", case.up, spins)
        except subprocess.CalledProcessError as error:
            row.outcome = {"error": ((error.stderr or "").strip().splitlines() or ["failed"])[-1][:160]}
    return rows


def number(v, fmt: str) -> str:
    return "" if v is None else fmt.format(v)


def percent_change(v) -> str:
    return "" if v is None else f"{-100 * v + 0.0:+.1f}%"


def markdown(rows: list[dict], info: dict) -> str:
    lines = [
        "# Orient and pose as one search (issue 26)",
        "",
        f"Machine: {info.get('machine', '')}. Commands: `{info.get('command', '')}`.",
        "",
        "Support: PrusaSlicer through the app's judge, the mean over 4 turns about the print direction, the shape as given's "
        "largest extent printed at 50 mm. `turn` and `deformation` split the change against the shape as given over the same turns. "
        "`independent` is ../shared/tools/evaluate_outcome.py --spins 4 on the run's written rest.stl and deformed.stl "
        "(PrusaSlicer's own 0.3 mm default layers), with its aligned Hausdorff and volume change.",
        "",
        "| mesh | preset | mode | as given mm | after mm | change | noise | turn | deformation | placement | independent | Hausdorff | volume | run s | slicing s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        o = r.get("outcome") or {}
        independent = o.get("support_reduction_spins", o.get("support_reduction"))
        cells = [
            r["case"], r["preset"], r["mode"], number(r["given_mm"], "{:.0f}"), number(r["after_mm"], "{:.0f}"), percent_change(r["reduction"]),
            number(r["noise"], "{:.1%}"), percent_change(r["orientation_share"]), percent_change(r["deformation_share"]), r["placement"] or "",
            percent_change(independent), number(o.get("hausdorff_rel_aligned"), "{:.1%}"), number(o.get("volume_change"), "{:+.2%}"),
            number(r["wall_s"], "{:.0f}"), number(r["judge_s"], "{:.0f}"),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "## Medians by preset and mode (change against the shape as given)", "", "| preset | mode | meshes | median change | range |", "|---|---|---|---|---|"]
    groups: dict[tuple[str, str], list[float]] = {}
    for r in rows:
        if r["reduction"] is not None:
            groups.setdefault((r["preset"], r["mode"]), []).append(r["reduction"])
    for (preset, mode), values in groups.items():
        lines.append(f"| {preset} | {mode} | {len(values)} | {percent_change(statistics.median(values))} | {percent_change(max(values))} to {percent_change(min(values))} |")
    lines += ["", "## Each placement of the joint runs (support alone and after deformation, mm; `(1)`: one turn only)", "",
              "| mesh | preset | placement | turn | alone | deformed |", "|---|---|---|---|---|---|"]
    for r in rows:
        for p in r.get("placements") or []:
            def fig(f):
                if not f or f.get("slicer_support_mm") is None:
                    return ""
                return f"{f['slicer_support_mm']:.0f}" + ("" if f["turns_sliced"] == 4 else f" ({f['turns_sliced']})")
            lines.append(f"| {r['case']} | {r['preset']} | {p['label']} | {p['turn']} | {fig(p.get('alone'))} | {fig(p.get('deformed'))} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", nargs="+", default=list(SHARED_CASES))
    parser.add_argument("--presets", nargs="+", default=list(PRESETS), choices=list(PRESETS))
    parser.add_argument("--modes", nargs="+", default=list(MODES), choices=list(MODES))
    parser.add_argument("--candidates", type=int, default=3)
    parser.add_argument("--spins", type=int, default=0, help="also judge runs with evaluate_outcome.py at this many turns (0: off)")
    parser.add_argument("--judge-modes", nargs="+", default=list(MODES), choices=list(MODES), help="the modes --spins judges")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--markdown", type=Path)
    parser.add_argument("--from-json", type=Path)
    parser.add_argument("--workdir", type=Path)
    args = parser.parse_args(argv)
    if args.from_json:
        data = json.loads(args.from_json.read_text())
    else:
        workdir = args.workdir or Path(tempfile.mkdtemp(prefix="orient-pose-"))
        data = {"machine": machine(), "command": "python -m benchmarks.bench_orient_pose " + " ".join(argv or sys.argv[1:]), "rows": []}
        for case in args.cases:
            for preset in args.presets:
                for mode in args.modes:
                    spins = args.spins if mode in args.judge_modes else 0
                    for row in run_row(case, preset, mode, workdir, args.candidates, spins, args.seed):
                        data["rows"].append(asdict(row))
                        print(json.dumps({k: v for k, v in asdict(row).items() if k != "placements"}), flush=True)
                    if args.json:
                        args.json.write_text(json.dumps(data, indent=1))
    if args.markdown:
        args.markdown.write_text(markdown(data["rows"], data))
    return 0


if __name__ == "__main__":
    sys.exit(main())
