"""``supportless slice MESH [MESH ...]``: PrusaSlicer's support filament of mesh files, as a table.

Each figure is the mean over ``--turns`` turns about the print direction
(k * 90 / S degrees, default :data:`.slicer.DEFAULT_TURNS`), with the least
and most beside it; ``--config PROFILE.ini`` slices with a user's PrusaSlicer
profile (checked before anything is sliced, :mod:`.slicer_profile`).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from supportless.framework.errors import ConfigError, MeshError, SupportlessError

from .slicer import DEFAULT_TURNS, INSTALL_HINT, SlicerSettings, SliceResult, slice_meshes, slicer_available, slicer_threshold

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
    header = ("mesh", "support mm", "least - most mm", "support g", "support cm3", "total mm", "support share")
    rows = []
    for r in results:
        if r.ok:
            rows.append((
                r.name, f"{r.support_mm:.1f}", f"{r.support_min_mm:.1f} - {r.support_max_mm:.1f}", f"{r.support_g:.2f}",
                f"{r.support_cm3:.2f}", f"{r.total_mm:.1f}", f"{100 * r.support_share:.1f} %",
            ))
        else:
            rows.append((r.name, "-", "-", "-", "-", "-", r.message or ""))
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
    parser.add_argument(
        "--alpha-max", type=float, default=None,
        help="largest self-supported angle to the print direction, degrees (slicer threshold = 90 - alpha); "
        "default 45, or the --config profile's own threshold",
    )
    parser.add_argument("--config", metavar="PROFILE.ini", help="slice with this PrusaSlicer profile (File > Export > Export Config)")
    parser.add_argument(
        "--turns", type=int, default=DEFAULT_TURNS,
        help="each figure is the mean over this many turns k*90/TURNS degrees about the print direction",
    )
    parser.add_argument("--up", type=float, nargs=3, default=(0.0, 0.0, 1.0), metavar=("X", "Y", "Z"), help="print direction in mesh coordinates")
    parser.add_argument("--size-mm", type=float, default=SlicerSettings.size_mm, help="largest extent over all meshes, in mm after scaling")
    parser.add_argument("--layer-height", type=float, default=SlicerSettings.layer_height, help="mm (without --config)")
    parser.add_argument("--filament-diameter", type=float, default=SlicerSettings.filament_diameter, help="mm (without --config)")
    parser.add_argument("--timeout", type=float, default=SlicerSettings.timeout_s, help="seconds per slicer run")
    parser.add_argument("--keep", metavar="DIR", help="keep the STL and G-code files in DIR")
    parser.add_argument(
        "--no-cache", action="store_true",
        help="slice every shape now; by default a shape sliced before with the same inputs (STL, options, profile, "
        "slicer) is read from the cache ($SUPPORTLESS_CACHE_DIR or the user cache)",
    )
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
        extra = tuple(_slicer_option(text) for text in args.option)
        if args.alpha_max is not None and not 0.0 < args.alpha_max < 90.0:
            raise ConfigError(f"--alpha-max {args.alpha_max} is outside (0, 90) degrees", "use e.g. --alpha-max 45")
        if args.turns < 1:
            raise ConfigError(f"--turns {args.turns} is below 1", "slice at 1 or more turns, e.g. --turns 4")
        if not np.linalg.norm(args.up) > 0:
            raise ConfigError("--up is the zero vector", "give a print direction such as --up 0 0 1")
        if not slicer_available():
            raise SupportlessError(INSTALL_HINT)
        alpha_max = args.alpha_max
        if args.config is not None:
            from .slicer_profile import load_profile

            profile = load_profile(args.config, "--config")
            settings = profile.settings(args.size_mm, timeout_s=args.timeout, extra=extra)
            threshold = f"{slicer_threshold(alpha_max)} deg" if alpha_max is not None else (
                f"{profile.threshold_deg} deg (the profile's)" if profile.threshold_deg else "automatic (the profile's)"
            )
            source = f"profile {profile.name} (sha256 {profile.sha256[:12]})"
        else:
            settings = SlicerSettings(
                size_mm=args.size_mm, layer_height=args.layer_height,
                filament_diameter=args.filament_diameter, timeout_s=args.timeout, extra=extra,
            )
            alpha_max = 45.0 if alpha_max is None else alpha_max
            threshold, source = f"{slicer_threshold(alpha_max)} deg", "PrusaSlicer's defaults"
        meshes = [_load_surface(Path(p)) for p in args.meshes]
    except SupportlessError as error:
        print(f"supportless slice: {error}", file=sys.stderr)
        return error.exit_code
    if args.no_cache:
        settings = dataclasses.replace(settings, cache=False)
    results = slice_meshes(meshes, args.up, alpha_max, names=args.meshes, settings=settings, keep_dir=args.keep, turns=args.turns)
    print(
        f"scale {results[0].scale:.4g} mm per mesh unit, overhang threshold {threshold}, {source}; "
        f"mean over {args.turns} turn(s) of {90 / args.turns:g} degrees about the print direction"
    )
    print(_format_table(results))
    return 0 if all(r.ok for r in results) else 1


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(slice_command(sys.argv[1:]))
