"""The orientation search against a brute-force anchor (issue 26, item 5).

For each run folder of ``bench_orient_pose`` (its ``sequential`` rows, whose
orientation judge kept the app's best rigid turn), independently of the
project's code:

1. the anchor: 400 directions of a Fibonacci sphere, each the side of the part
   turned to face up; each scored by its risky area (facets whose normal is
   within 45 degrees of straight down, those resting on the plate excluded),
   computed here with numpy on the written ``rest.stl``;
2. the best 6 distinct directions (more than 10 degrees apart) by risky area,
   the shape as given and the app's own orientation are sliced by
   ``../shared/tools/slicer_support.py`` (PrusaSlicer's command-line defaults,
   one fixed scale: the shape as given's largest extent at 50 mm), each the
   mean over 4 turns about the print direction (0, 22.5, 45, 67.5 degrees);
3. the row: the shape as given, the anchor's best and the app's, in mm, and
   each one's change against the shape as given.

Usage::

    python -m benchmarks.bench_orient_anchor --runs /tmp/op --json docs/bench/orient_anchor.json --markdown docs/bench/orient_anchor.md
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import trimesh

from benchmarks.common import ROOT, machine

SLICER = Path(os.environ.get("SUPPORTLESS_SLICER_TOOL") or ROOT.parent / "shared" / "tools" / "slicer_support.py")
DIRECTIONS = 400
SLICED = 6
TURNS = (0.0, 22.5, 45.0, 67.5)


def fibonacci(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    r = np.sqrt(1 - z * z)
    phi = math.pi * (1 + 5 ** 0.5) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def taking_to_z(u: np.ndarray) -> np.ndarray:
    """A rotation taking the unit vector u to +z (Rodrigues)."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(u, z)
    c = float(u @ z)
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k * (1 / (1 + c))


def risky_area(V: np.ndarray, F: np.ndarray, R: np.ndarray, alpha: float = 45.0) -> float:
    """Area of the facets of the turned mesh facing down within alpha of straight down, off the plate."""
    W = V @ R.T
    corners = W[F]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    nz = cross[:, 2] / np.maximum(2 * area, 1e-300)
    low = W[:, 2].min()
    on_plate = corners[:, :, 2].max(axis=1) <= low + 1e-3 * np.ptp(W[:, 2])
    return float(area[(nz < -math.cos(math.radians(alpha))) & ~on_plate].sum())


def to_z_up(V: np.ndarray, up: str) -> np.ndarray:
    return V[:, [0, 2, 1]] * [1, -1, 1] if up == "y" else V  # +y up -> +z up (a proper rotation: x, -z, y)


def slice_all(meshes: list[np.ndarray], F: np.ndarray, scale: float, workdir: Path) -> list[float]:
    """Support mm of each mesh, the mean over TURNS, one scale."""
    paths = []
    for i, V in enumerate(meshes):
        for t in TURNS:
            a = math.radians(t)
            spin = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
            path = workdir / f"m{i}_t{int(t * 10)}.stl"
            trimesh.Trimesh(V @ spin.T, F, process=False).export(path)
            paths.append(path)
    out = subprocess.run([sys.executable, str(SLICER), *map(str, paths), "--scale", f"{scale:.12g}"], capture_output=True, text=True, check=True)
    values = [json.loads(line) for line in out.stdout.strip().splitlines() if line.startswith("{")]
    mm = [float(v.get("support_mm", math.nan)) for v in values]
    if len(mm) != len(paths):
        raise RuntimeError(f"slicer_support.py answered {len(mm)} of {len(paths)} slices: {out.stdout[-300:]}")
    return [float(np.mean(mm[i * len(TURNS):(i + 1) * len(TURNS)])) for i in range(len(meshes))]


def anchor_row(folder: Path, up: str) -> dict:
    result = json.loads((folder / "result.json").read_text())
    rest = trimesh.load(folder / "rest.stl", force="mesh", process=False)
    V, F = to_z_up(np.asarray(rest.vertices, float), up), np.asarray(rest.faces)
    V = V - V.mean(axis=0)
    scale = 50.0 / float(np.ptp(V, axis=0).max())
    candidates = []
    for u in fibonacci(DIRECTIONS):
        R = taking_to_z(u)
        candidates.append((risky_area(V, F, R), u, R))
    candidates.sort(key=lambda c: c[0])
    kept = []
    for area, u, R in candidates:
        if all(float(u @ k[1]) < math.cos(math.radians(10.0)) for k in kept):
            kept.append((area, u, R))
        if len(kept) == SLICED:
            break
    # The app's orientation: its rotation, taken into the z-up frame of this measurement.
    R_app = np.asarray((result.get("orientation") or {}).get("rotation") or np.eye(3), float)
    P = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float) if up == "y" else np.eye(3)
    app = P @ R_app @ P.T
    with tempfile.TemporaryDirectory() as tmp:
        mm = slice_all([V] + [V @ R.T for _, _, R in kept] + [V @ app.T], F, scale, Path(tmp))
    given, anchors, ours = mm[0], mm[1:-1], mm[-1]
    best = int(np.argmin(anchors))
    return {
        "folder": folder.name, "given_mm": given, "anchor_mm": anchors, "anchor_best_mm": anchors[best],
        "anchor_risky_area": [float(a) for a, _, _ in kept], "app_mm": ours,
        "anchor_change": anchors[best] / given - 1 if given > 0 else math.nan,
        "app_change": ours / given - 1 if given > 0 else math.nan,
        "app_turn": (result.get("orientation") or {}).get("turn"),
    }


def markdown(data: dict) -> str:
    lines = [
        "# The orientation search against a brute-force anchor", "",
        f"Machine: {data['machine']}. Command: `{data['command']}`.", "",
        f"Anchor: the best of {DIRECTIONS} directions by risky area (numpy on the written rest.stl), the best {SLICED} distinct "
        "sliced; the app: the orientation its sequential run kept (judged by its own slicer judge). Both sliced here by "
        "../shared/tools/slicer_support.py (PrusaSlicer's command-line defaults) at one scale, the mean over 4 turns.", "",
        "| run | as given mm | anchor best mm | anchor change | app mm | app change | app's turn |", "|---|---|---|---|---|---|---|",
    ]
    for r in data["rows"]:
        lines.append(
            f"| {r['folder']} | {r['given_mm']:.0f} | {r['anchor_best_mm']:.0f} | {100 * r['anchor_change']:+.1f}% | "
            f"{r['app_mm']:.0f} | {100 * r['app_change']:+.1f}% | {r['app_turn']} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    from benchmarks.bench_orient_pose import CASES

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=Path, required=True, help="bench_orient_pose's --workdir")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--markdown", type=Path)
    args = parser.parse_args(argv)
    data = {"machine": machine(), "command": "python -m benchmarks.bench_orient_anchor " + " ".join(argv or sys.argv[1:]), "rows": []}
    for folder in sorted(args.runs.glob("*-default-sequential-s0")):
        case = folder.name.split("-default-")[0]
        try:
            row = anchor_row(folder, CASES[case].up)
        except (subprocess.CalledProcessError, RuntimeError, OSError) as error:
            print(f"{folder.name}: {error}", file=sys.stderr)
            continue
        data["rows"].append(row)
        print(json.dumps(row), flush=True)
        if args.json:
            args.json.write_text(json.dumps(data, indent=1))
    if args.markdown:
        args.markdown.write_text(markdown(data))
    return 0


if __name__ == "__main__":
    sys.exit(main())
