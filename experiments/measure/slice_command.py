"""``supportless slice MESH [MESH ...]``: PrusaSlicer's support filament of mesh files, as a table."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from supportless.framework.errors import ConfigError, MeshError, SupportlessError

from .slicer import INSTALL_HINT, SlicerSettings, SliceResult, slice_meshes, slicer_available, slicer_threshold

__all__ = ["slice_command"]


def _load_surface(path: Path) -> tuple[np.ndarray, np.ndarray]:
    if not path.is_file():
        raise MeshError(f"mesh file {path} does not exist", "check the path")
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as error:  # trimesh raises many types for bad files
        raise MeshError(f"mesh file {path} cannot be read ({error})", "export it again as STL, OBJ, OFF or PLY") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"mesh file {path} has no triangles", "export it again as a triangle surface")
    return np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)


def _format_table(results: Sequence[SliceResult]) -> str:
    header = ("mesh", "support mm", "support cm3", "total mm", "support share")
    rows = []
    for r in results:
        if r.ok:
            rows.append((r.name, f"{r.support_mm:.1f}", f"{r.support_cm3:.2f}", f"{r.total_mm:.1f}", f"{100 * r.support_share:.1f} %"))
        else:
            rows.append((r.name, "-", "-", "-", r.message or ""))
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in rows]
    return "\n".join(lines)


def _slicer_option(text: str) -> str:
    """``KEY=VALUE`` (leading dashes allowed) as PrusaSlicer's ``--KEY=VALUE``."""
    key, equals, value = text.lstrip("-").partition("=")
    if not key or not equals or not value or any(c.isspace() for c in key):
        raise ConfigError(
            f"--option {text!r} is not KEY=VALUE",
            "write a PrusaSlicer option as e.g. --option dont-support-bridges=0",
        )
    return f"--{key}={value}"


def slice_command(argv: list[str]) -> int:
    """``supportless slice MESH [MESH ...]``: slicer support of each mesh, at one scale.

    Prints a table (mesh, support filament in mm and cm3, total, support share)
    and returns the exit status: 0 when every mesh was sliced, 1 when the
    slicer failed on one, 2 with a one-line message on bad input or when
    PrusaSlicer is not installed.
    """
    parser = argparse.ArgumentParser(
        prog="supportless slice",
        description="Slice meshes with PrusaSlicer (automatic supports, one common scale) and report support filament.",
    )
    parser.add_argument("meshes", nargs="+", metavar="MESH", help="triangle surfaces (STL, OBJ, OFF, PLY)")
    parser.add_argument("--alpha-max", type=float, default=45.0, help="largest self-supported angle to the print direction, degrees (slicer threshold = 90 - alpha)")
    parser.add_argument("--up", type=float, nargs=3, default=(0.0, 0.0, 1.0), metavar=("X", "Y", "Z"), help="print direction in mesh coordinates")
    parser.add_argument("--size-mm", type=float, default=SlicerSettings.size_mm, help="largest extent over all meshes, in mm after scaling")
    parser.add_argument("--layer-height", type=float, default=SlicerSettings.layer_height)
    parser.add_argument("--filament-diameter", type=float, default=SlicerSettings.filament_diameter)
    parser.add_argument("--timeout", type=float, default=SlicerSettings.timeout_s, help="seconds per slicer run")
    parser.add_argument("--keep", metavar="DIR", help="keep the STL and G-code files in DIR")
    parser.add_argument(
        "--option", action="append", default=[], metavar="KEY=VALUE",
        help="a further PrusaSlicer option, repeatable; e.g. --option dont-support-bridges=0 supports "
        "flat undersides the slicer would otherwise bridge",
    )
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # argparse already printed its one-line usage error
        return int(exit_.code or 0)
    try:
        settings = SlicerSettings(
            size_mm=args.size_mm, layer_height=args.layer_height,
            filament_diameter=args.filament_diameter, timeout_s=args.timeout,
            extra=tuple(_slicer_option(text) for text in args.option),
        )
        if not 0.0 < args.alpha_max < 90.0:
            raise ConfigError(f"--alpha-max {args.alpha_max} is outside (0, 90) degrees", "use e.g. --alpha-max 45")
        if not np.linalg.norm(args.up) > 0:
            raise ConfigError("--up is the zero vector", "give a print direction such as --up 0 0 1")
        if not slicer_available():
            raise SupportlessError(INSTALL_HINT)
        meshes = [_load_surface(Path(p)) for p in args.meshes]
    except SupportlessError as error:
        print(f"supportless slice: {error}", file=sys.stderr)
        return error.exit_code
    results = slice_meshes(meshes, args.up, args.alpha_max, names=args.meshes, settings=settings, keep_dir=args.keep)
    print(f"scale {results[0].scale:.4g} mm per mesh unit, overhang threshold {slicer_threshold(args.alpha_max)} deg")
    print(_format_table(results))
    return 0 if all(r.ok for r in results) else 1


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(slice_command(sys.argv[1:]))
