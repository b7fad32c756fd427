"""``make bench``: run every benchmark and append the results to docs/benchmarks.md.

Each benchmark is its own module (``python -m benchmarks.NAME`` runs one);
this runner calls them in turn in fresh interpreters (so one's JIT or cache
warm-up never flatters another), prints their output and appends it, under a
dated heading with the machine description, to docs/benchmarks.md.

    python -m benchmarks                 # everything (tens of minutes on 2 cores)
    python -m benchmarks reference       # a subset, by name
"""

from __future__ import annotations

import datetime as _dt
import subprocess
import sys

from .common import ROOT, machine

SUITE = {
    "preprocessing": ["benchmarks.bench_preprocessing"],
    "energies": ["benchmarks.bench_energies"],
    "optimizers": ["benchmarks.bench_optimizers", "--only", "overhead"],
    "reference": ["benchmarks.bench_reference"],
    "scaling": ["benchmarks.bench_scaling"],
    "cores": ["benchmarks.bench_cores"],
}


def main(argv: list[str]) -> int:
    names = argv or list(SUITE)
    unknown = [n for n in names if n not in SUITE]
    if unknown:
        print(f"error: unknown benchmark {unknown[0]!r}; known: {', '.join(SUITE)}", file=sys.stderr)
        return 2
    stamp = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    sections = [f"\n## Benchmark run {stamp}\n\nMachine: {machine()}\n"]
    status = 0
    for name in names:
        print(f"== {name}", flush=True)
        proc = subprocess.run([sys.executable, "-m", *SUITE[name]], cwd=ROOT, capture_output=True, text=True)
        output = proc.stdout.strip()
        print(output, flush=True)
        if proc.returncode != 0:
            status = 1
            tail = "\n".join(proc.stderr.strip().splitlines()[-5:])
            output += f"\n\n(failed with exit status {proc.returncode}: {tail})"
            print(tail, file=sys.stderr)
        sections.append(f"### {name}\n\n{output}\n")
    with open(ROOT / "docs" / "benchmarks.md", "a") as fh:
        fh.write("\n".join(sections))
    print(f"appended to {ROOT / 'docs' / 'benchmarks.md'}")
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
