"""The slicer's turn-to-turn noise on the shared meshes: how many turns the judge averages.

PrusaSlicer's support grid is axis-aligned, so a part's support changes when it
is turned about the print direction. This slices each shared 3D mesh, as given
in its natural print direction (``bench_outcome.CASES``) at the judge's print
size (50 mm), at N turns k * 90 / N degrees (default N = 16) and reports, per
mesh, the mean, the spread (largest - least, % of the mean) and the standard
deviation of one turn; then, for S = 1, 2, 4, 8 (divisors of N), the error of
the mean of S evenly spread turns against the N-turn mean: the largest and the
root-mean-square over the N / S offsets (the S-turn grids k * 90 / S + o * 90 / N).

    python -m benchmarks.bench_judge [--turns 16] [--meshes cow bunny ...] [--json out.json]

Nothing is cached: every figure is sliced now (``slice_meshes``, in parallel).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

DEFAULT_MESHES = ("cow", "fandisk", "bunny", "beetle", "suzanne", "teapot", "ogre")


def measure(name: str, turns: int, size_mm: float, alpha_max: float) -> dict:
    from benchmarks.bench_outcome import CASES
    from supportless.experiments.measure.slicer import SlicerSettings, slice_meshes
    from supportless.framework.meshes.mesh import load_mesh

    case = CASES[name]
    mesh = load_mesh(case.spec)
    started = time.perf_counter()
    result = slice_meshes([(mesh.vertices, mesh.faces)], case.direction, alpha_max, settings=SlicerSettings(size_mm=size_mm, cache=False), turns=turns)[0]
    seconds = time.perf_counter() - started
    if not result.ok:
        raise SystemExit(f"{name}: {result.message}")
    values = np.array(result.support_turns_mm)
    mean = float(values.mean())
    errors = {}
    if not mean > 0:  # no support at any turn: no noise either
        return {"mesh": name, "turns": turns, "mean_mm": mean, "min_mm": 0.0, "max_mm": 0.0, "spread": 0.0, "sd": 0.0,
                "values_mm": values.tolist(), "error_of_mean": {}, "seconds": seconds}
    for s in (1, 2, 4, 8, 16):
        if s > turns or turns % s:
            continue
        step = turns // s
        means = np.array([values[o::step].mean() for o in range(step)])
        rel = (means - mean) / mean
        errors[s] = {"max": float(np.abs(rel).max()), "rms": float(np.sqrt(np.mean(rel**2)))}
    return {
        "mesh": name, "turns": turns, "mean_mm": mean, "min_mm": float(values.min()), "max_mm": float(values.max()),
        "spread": float(np.ptp(values) / mean), "sd": float(values.std(ddof=1) / mean), "values_mm": values.tolist(),
        "error_of_mean": errors, "seconds": seconds,
    }


def table(rows: list[dict]) -> str:
    sizes = sorted({int(s) for r in rows for s in r["error_of_mean"]})
    head = "| mesh | mean mm | least - most mm | spread | sd of one turn | " + " | ".join(f"S={s} max / rms" for s in sizes) + " |"
    lines = [head, "|" + "---|" * (5 + len(sizes))]
    for r in rows:
        if not r["mean_mm"] > 0:
            lines.append(f"| {r['mesh']} | 0 | no support at any turn |" + " - |" * (2 + len(sizes)))
            continue
        cells = [f"{100 * r['error_of_mean'][s]['max']:.1f} / {100 * r['error_of_mean'][s]['rms']:.1f} %" for s in sizes]
        lines.append(f"| {r['mesh']} | {r['mean_mm']:.0f} | {r['min_mm']:.0f} - {r['max_mm']:.0f} | {100 * r['spread']:.1f} % | {100 * r['sd']:.1f} % | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_judge", description=__doc__.split("\n\n")[0])
    parser.add_argument("--turns", type=int, default=16)
    parser.add_argument("--meshes", nargs="+", default=list(DEFAULT_MESHES))
    parser.add_argument("--size-mm", type=float, default=50.0)
    parser.add_argument("--alpha-max", type=float, default=45.0)
    parser.add_argument("--json", help="write the rows here too")
    args = parser.parse_args(argv)
    rows = []
    for name in args.meshes:
        row = measure(name, args.turns, args.size_mm, args.alpha_max)
        rows.append(row)
        print(f"{name}: {row['mean_mm']:.0f} mm, spread {100 * row['spread']:.1f} %, {row['seconds']:.0f} s for {args.turns} slices", flush=True, file=sys.stderr)
        if args.json:
            with open(args.json, "w") as handle:
                json.dump(rows, handle, indent=1)
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
