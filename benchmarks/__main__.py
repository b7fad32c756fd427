"""``make bench`` / ``make bench-all``: run the benchmarks and append their output to docs/benchmarks.md.

Each benchmark is its own module (``python -m benchmarks.NAME`` runs one);
this runner calls them in turn in fresh interpreters (so one's JIT or cache
warm-up never flatters another), prints their output and appends it, under a
dated heading with the machine description, to docs/benchmarks.md.

    python -m benchmarks                 # the timing benchmarks (SUITE; make bench; tens of minutes on 2 cores)
    python -m benchmarks all             # every figure in docs/ (SUITE + OUTCOME; make bench-all)
    python -m benchmarks reference       # a subset, by name

OUTCOME needs prusa-slicer (the slicer columns) and, for ``compare``,
``pip install pyswarms pymoo`` (not project dependencies); a missing one fails
that entry, it is never skipped.
"""

from __future__ import annotations

import datetime as _dt
import subprocess
import sys

from .common import ROOT, machine

# name -> the commands (argument lists after ``python -m``) that produce its figures.
SUITE = {
    "preprocessing": [["benchmarks.bench_preprocessing"]],
    # The ogre (124k facets) and bunny per preparation stage, cold and warm, and a default run's peak memory (issue 11).
    "large": [["benchmarks.bench_large"]],
    "energies": [["benchmarks.bench_energies"]],
    "optimizers": [["benchmarks.bench_optimizers", "--only", "overhead"]],
    "reference": [["benchmarks.bench_reference"]],
    "scaling": [["benchmarks.bench_scaling"]],
    "cores": [["benchmarks.bench_cores"]],
    # Each compiled kernel of one evaluation against this machine's measured peak (issue 11).
    "roofline": [["benchmarks.bench_roofline"]],
}
_BUNNY_DEFORM = ["benchmarks.bench_outcome", "--meshes", "bunny", "--modes", "rest", "deform"]
# The outcome figures of docs/benchmarks.md and docs/bench/results.md, and the
# comparison with other libraries of docs/bench/optimizers.md.
OUTCOME = {
    # pyswarms and pymoo against our PSO and the nlopt baselines (docs/bench/optimizers.md section 2).
    "compare": [["benchmarks.bench_optimizers", "--only", "compare"]],
    # The results table, medians and goal rows (its defaults are the first table's settings).
    "outcome": [["benchmarks.bench_outcome", "--meshes", "all"]],
    # The second table, tighter box.
    "outcome-tight": [["benchmarks.bench_outcome", "--meshes", "all", "--max-angle", "10", "--max-translation", "0.02"]],
    # The bunny with seeds 1 and 2 (seed 0 is in the table).
    "bunny-seeds": [[*_BUNNY_DEFORM, "--seed", str(seed)] for seed in (1, 2)],
    # The published setting: 11 automatic handles, 200 particles x 120 iterations, seeds 0-2.
    "published": [[*_BUNNY_DEFORM, "--handles", "11", "--swarm", "200", "--evaluations", "24000", "--seed", str(seed)] for seed in (0, 1, 2)],
    # Constrained optimisers on the bunny within the default distortion limits (pymoo optional).
    "constrained": [["benchmarks.bench_constrained"]],
    # What the limits add to one P = 200 evaluation on the bunny proxy.
    "limits-cost": [["benchmarks.bench_constrained", "--cost"]],
    # limits.hausdorff from 0.01 to 0.2 on the bunny, measured by the point-to-surface Hausdorff distance.
    "limits-sweep": [["benchmarks.bench_limits_sweep"]],
    # Every support proxy against PrusaSlicer (docs/bench/fidelity.md) and the support model's speed.
    "fidelity": [["benchmarks.bench_fidelity"]],
    "support": [["benchmarks.bench_support"]],
    # The final judge (issue 22): the slicer's turn-to-turn noise, the judge against an 8-turn
    # re-measurement on every mesh and mode (docs/bench/results_issue22.md), and its cost.
    "judge-noise": [["benchmarks.bench_judge"]],
    "judge-check": [["benchmarks.bench_outcome", "--meshes", "all", "--measure-turns", "8"]],
    "judge-cost": [["benchmarks.bench_judge_cost"]],
    # Orient and pose as one search (issue 26, docs/bench/orient_pose.md): every mode on the shared
    # meshes under both presets, then the brute-force orientation anchor on the same run folders.
    "orient-pose": [
        ["benchmarks.bench_orient_pose", "--cases", "bunny", "cow", "fandisk", "ogre", "suzanne", "teapot", "beetle",
         "--spins", "4", "--judge-modes", "joint", "--workdir", "outputs/orient_pose", "--json", "docs/bench/orient_pose.json"],
        ["benchmarks.bench_orient_anchor", "--runs", "outputs/orient_pose", "--json", "docs/bench/orient_anchor.json"],
    ],
}
EVERYTHING = {**SUITE, **OUTCOME}


def selection(argv: list[str]) -> dict[str, list[list[str]]] | str:
    """The benchmarks named in ``argv`` (none: SUITE; ``all``: everything), or an error line."""
    if not argv:
        return dict(SUITE)
    if argv == ["all"]:
        return dict(EVERYTHING)
    unknown = [n for n in argv if n not in EVERYTHING]
    if unknown:
        return f"error: unknown benchmark {unknown[0]!r}; known: all, {', '.join(EVERYTHING)}"
    return {name: EVERYTHING[name] for name in argv}


def main(argv: list[str]) -> int:
    chosen = selection(argv)
    if isinstance(chosen, str):
        print(chosen, file=sys.stderr)
        return 2
    stamp = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    sections = [f"\n## Benchmark run {stamp}\n\nMachine: {machine()}\n"]
    status = 0
    for name, commands in chosen.items():
        for command in commands:
            shown = "python -m " + " ".join(command)
            print(f"== {name}: {shown}", flush=True)
            proc = subprocess.run([sys.executable, "-m", *command], cwd=ROOT, capture_output=True, text=True)
            output = proc.stdout.strip()
            print(output, flush=True)
            if proc.returncode != 0:
                status = 1
                tail = "\n".join(proc.stderr.strip().splitlines()[-5:])
                output += f"\n\n(failed with exit status {proc.returncode}: {tail})"
                print(tail, file=sys.stderr)
            sections.append(f"### {name}\n\n`{shown}`\n\n{output}\n")
    with open(ROOT / "docs" / "benchmarks.md", "a") as fh:
        fh.write("\n".join(sections))
    print(f"appended to {ROOT / 'docs' / 'benchmarks.md'}")
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
