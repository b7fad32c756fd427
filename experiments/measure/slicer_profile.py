"""A user's PrusaSlicer profile (``printer.slicer_config``, ``supportless slice --config``): read and checked before any work.

A profile is a PrusaSlicer ``.ini`` (File > Export > Export Config), loaded
by the slicer with ``--load``. :func:`load_profile` refuses a bad one with a
one-line :class:`ConfigError` before anything is meshed or optimised:

* the file is missing, or is not an ``.ini``;
* a line is not ``key = value``;
* a key PrusaSlicer does not know (it would ignore it silently; the list is
  PrusaSlicer's own, from ``prusa-slicer --save`` in a fresh data directory);
* a value PrusaSlicer refuses (it slices a 10 mm cube with the profile, which
  checks every value and their combination, as the real slice would).

What the project takes from it (:class:`SlicerProfile`): the overhang
threshold ``support_material_threshold`` (0: PrusaSlicer's automatic one), the
filament diameter and density for the gram figures (1.75 mm and PLA's
1.24 g/cm3 where it gives none), and its name and sha256 for result.json.
"""

from __future__ import annotations

import hashlib
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from supportless.framework.errors import ConfigError

from .slicer import INSTALL_HINT, SlicerSettings, slicer_executable

__all__ = ["PLA_DENSITY", "SlicerProfile", "load_profile", "parse_ini"]

#: g/cm3 where the profile gives no filament density (PrusaSlicer's 0 means "not set").
PLA_DENSITY = 1.24


def parse_ini(text: str, source: str = "the profile") -> dict[str, str]:
    """``key = value`` lines of a PrusaSlicer .ini; ``#`` / ``;`` comments and blank lines skipped."""
    values: dict[str, str] = {}
    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        key, equals, value = line.partition("=")
        if not equals or not key.strip():
            raise ConfigError(
                f"line {number} of {source} is not `key = value`: {line[:60]!r}",
                "export the profile again from PrusaSlicer (File > Export > Export Config)",
            )
        values[key.strip()] = value.strip()
    return values


@dataclass(frozen=True)
class SlicerProfile:
    """A checked PrusaSlicer profile (module docstring)."""

    path: str
    sha256: str
    values: dict

    @property
    def name(self) -> str:
        return Path(self.path).name

    def _number(self, key: str, default: float) -> float:
        text = str(self.values.get(key, "")).split(",")[0].strip()  # one value per extruder: the first
        try:
            value = float(text)
        except ValueError:
            return default
        return value if np.isfinite(value) else default

    @property
    def threshold_deg(self) -> int:
        """``support_material_threshold``: 0 is PrusaSlicer's automatic threshold."""
        return int(round(self._number("support_material_threshold", 0.0)))

    @property
    def alpha_max(self) -> float | None:
        """The energy's alpha_max from the profile's threshold (90 - threshold), None when automatic."""
        return 90.0 - self.threshold_deg if 0 < self.threshold_deg < 90 else None

    @property
    def filament_diameter(self) -> float:
        value = self._number("filament_diameter", 1.75)
        return value if value > 0 else 1.75

    @property
    def filament_density(self) -> float:
        value = self._number("filament_density", 0.0)
        return value if value > 0 else PLA_DENSITY

    def settings(self, size_mm: float, **changes) -> SlicerSettings:
        """SlicerSettings that load this profile, at ``size_mm``."""
        return SlicerSettings(
            size_mm=size_mm, config=self.path, filament_diameter=self.filament_diameter,
            filament_density=self.filament_density, **changes,
        )

    def record(self) -> dict:
        """result.json's description of the profile."""
        return {
            "name": self.name, "path": self.path, "sha256": self.sha256,
            "support_material_threshold": self.threshold_deg,
            "support_material_buildplate_only": self.values.get("support_material_buildplate_only"),
            "dont_support_bridges": self.values.get("dont_support_bridges"),
            "layer_height": self.values.get("layer_height"),
            "filament_diameter": self.filament_diameter, "filament_density": self.filament_density,
        }


def _known_keys(executable: str, workdir: Path) -> set[str]:
    """Every key PrusaSlicer knows: its own full default config, saved in a fresh data directory."""
    saved = workdir / "defaults.ini"
    subprocess.run(
        [executable, "--datadir", str(workdir / "datadir"), "--loglevel", "0", "--save", str(saved)],
        capture_output=True, text=True, timeout=60,
    )
    return set(parse_ini(saved.read_text(), "PrusaSlicer's defaults")) if saved.exists() else set()


def load_profile(path: str | Path, option: str = "printer.slicer_config") -> SlicerProfile:
    """Read and check a PrusaSlicer profile (module docstring); one-line ConfigError when it is bad."""
    from supportless.framework.meshes.mesh_formats import write_stl

    path = Path(path).expanduser()
    fix_export = "export it from PrusaSlicer with File > Export > Export Config (a .ini file)"
    if not path.is_file():
        raise ConfigError(f"{option} {path} does not exist", f"give the path of a PrusaSlicer profile, or {fix_export}")
    if path.suffix.lower() != ".ini":
        raise ConfigError(f"{option} {path} is not a PrusaSlicer .ini profile", fix_export)
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{option} {path} is not a text file", fix_export) from None
    values = parse_ini(text, str(path))
    executable = slicer_executable()
    if executable is None:
        raise ConfigError(f"{option} needs PrusaSlicer, and it is not installed", INSTALL_HINT.split("Fix: ", 1)[-1])
    with tempfile.TemporaryDirectory(prefix="supportless-profile-") as tmp:
        workdir = Path(tmp)
        known = _known_keys(executable, workdir)
        unknown = sorted(k for k in values if known and k not in known)
        if unknown:
            raise ConfigError(
                f"{option} {path}: PrusaSlicer does not know the setting{'s' if len(unknown) > 1 else ''} {', '.join(unknown[:5])}",
                "remove or correct it (PrusaSlicer would ignore it), or export the profile again from PrusaSlicer",
            )
        # PrusaSlicer's own check of every value: slice a 10 mm cube with the profile.
        corners = np.array([[x, y, z] for x in (0, 10) for y in (0, 10) for z in (0, 10)], float)
        faces = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                          [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]])
        write_stl(workdir / "cube.stl", corners, faces)
        run = subprocess.run(
            [executable, "--datadir", str(workdir / "datadir"), "--loglevel", "1", "--load", str(path),
             "--export-gcode", "--center=100,100", "--output", str(workdir / "cube.gcode"), str(workdir / "cube.stl")],
            capture_output=True, text=True, timeout=120,
        )
        if run.returncode != 0 or not (workdir / "cube.gcode").exists():
            lines = [ln.strip() for ln in (run.stderr + "\n" + run.stdout).splitlines() if ln.strip() and "[trace]" not in ln]
            why = next((ln for ln in lines if "rror" in ln or "nvalid" in ln or "range" in ln), lines[-1] if lines else f"exit {run.returncode}")
            raise ConfigError(f"PrusaSlicer refuses {option} {path}: {why}", "correct that setting in PrusaSlicer and export the profile again")
    return SlicerProfile(str(path.resolve()), hashlib.sha256(data).hexdigest(), values)
