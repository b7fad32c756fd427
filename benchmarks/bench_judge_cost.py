"""What the final judge costs a run (issue 22 item 6), measured on the console script.

Each case is run as a user runs it (``supportless run ...``), in one cache folder
of its own, in this order:

1. ``warm-up``: the judge off (``select.slicer_top_k=0``), so the volume mesh,
   the weights and numba's kernels are cached and every later run is warm;
2. ``no judge``: the same again, the run's own cost;
3. ``judge, cold``: the default judge with the slice store emptied (every slice is run);
4. ``judge, rest known``: another seed (new candidates; the rest shape's slices
   are in the store, as in any sweep over one part);
5. ``judge, re-run``: the same config and seed as 3 (every slice is in the store).

Per run: the wall time of the whole command, the judge's own slicing time
(``result.json`` ``selection.seconds``, and the orientation judge's where it
orients), and how many slices PrusaSlicer actually ran (new ``slice-*.npz``
entries in the store). "Judge adds" is the run's wall time minus the no-judge run's
of the same seed (so not for step 4, whose search differs).

    python -m benchmarks.bench_judge_cost [--cases bunny bunny-pose make-run] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import SHARED_MESHES, machine

CASES = {
    "bunny": (str(SHARED_MESHES / "stanford-bunny.obj"), "printer=y_up"),
    "bunny-pose": (str(SHARED_MESHES / "stanford-bunny.obj"), "printer=y_up", "+experiment=pose"),
    "make-run": ("mesh=cantilever", "+experiment=pose"),
}
STEPS = (
    ("warm-up", ("select.slicer_top_k=0",), False),
    ("no judge", ("select.slicer_top_k=0",), False),
    ("judge, cold", (), True),
    ("judge, rest known", ("seed=1",), False),
    ("judge, re-run", (), False),
)


def run_once(overrides: list[str], folder: Path, cache: Path) -> dict:
    command = [str(Path(sys.executable).with_name("supportless")), "run", *overrides,
               f"cache.dir={cache}", f"hydra.run.dir={folder}", "output.renders=false", "output.progress=off"]
    before = len(list(cache.glob("slice-*.npz")))
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    wall = time.perf_counter() - started
    if done.returncode != 0:
        tail = (done.stderr or done.stdout).strip().splitlines()
        raise SystemExit(f"{' '.join(overrides)} failed: {tail[-1] if tail else done.returncode}")
    result = json.loads((folder / "result.json").read_text())
    selection = result.get("selection") or {}
    after = (result.get("slicer") or {}).get("after") or {}
    return {
        "wall_s": wall, "optimisation_s": result.get("seconds"), "judge_s": selection.get("seconds"),
        "slices_run": len(list(cache.glob("slice-*.npz"))) - before,
        "reduction": after.get("slicer_support_reduction"), "noise": after.get("slicer_support_reduction_noise"),
        "picked": (selection.get("candidates") or [{}])[selection.get("chosen", 0)].get("source") if selection else None,
    }


def measure(name: str, workdir: Path) -> list[dict]:
    cache = workdir / f"{name}-cache"
    rows = []
    for label, extra, empty_store in STEPS:
        if empty_store:
            for entry in cache.glob("slice-*.npz"):
                entry.unlink()
        row = {"case": name, "step": label, **run_once([*CASES[name], *extra], workdir / f"{name}-{len(rows)}", cache)}
        rows.append(row)
        print(f"{name:10s} {label:18s} wall {row['wall_s']:6.1f} s, judge {row['judge_s'] or 0:5.1f} s, "
              f"{row['slices_run']:2d} slices run", file=sys.stderr, flush=True)
    return rows


def table(rows: list[dict]) -> str:
    lines = ["| case | run | slices run | judge's slicing | whole run | judge adds | picked | reduction +- noise |",
             "|---|---|---|---|---|---|---|---|"]
    base = {r["case"]: r["wall_s"] for r in rows if r["step"] == "no judge"}
    for r in rows:
        if r["step"] == "warm-up":
            continue
        # Against the no-judge run of the same seed only (another seed's optimisation differs).
        adds = f"{r['wall_s'] - base[r['case']]:+.1f} s" if r["step"] in ("judge, cold", "judge, re-run") else ""
        judged = "" if r["reduction"] is None else f"{-100 * r['reduction']:+.1f} % +- {100 * (r['noise'] or 0):.1f} %"
        lines.append(f"| {r['case']} | {r['step']} | {r['slices_run']} | {r['judge_s'] or 0:.1f} s | {r['wall_s']:.1f} s | {adds} | "
                     f"{r['picked'] or ''} | {judged} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_judge_cost", description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    if shutil.which("prusa-slicer") is None:
        print("bench_judge_cost: prusa-slicer is not installed (apt-get install prusa-slicer)", file=sys.stderr)
        return 2
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="supportless-judge-cost-") as tmp:
        for name in args.cases:
            rows += measure(name, Path(tmp))
            if args.json:
                args.json.write_text(json.dumps({"machine": machine(), "rows": rows}, indent=1))
    print(f"Machine: {machine()}\n")
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
