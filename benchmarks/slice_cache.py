"""The slicer results of the outcome benchmark, cached by mesh content, scale and slicer identity."""

from __future__ import annotations

import functools
import hashlib
import json
import math
import time
from pathlib import Path

import numpy as np


@functools.lru_cache(maxsize=1)
def _slicer_identity() -> str:
    """The slicer binary (path, size, date), its settings and the code that calls it."""
    import inspect

    from supportless.experiments.measure import slicer

    executable = slicer.slicer_executable()
    binary = slicer._binary_identity(executable) if executable else ""  # the app's slice store keys it the same way
    code = "".join(inspect.getsource(f) for f in (slicer._slice_one, slicer._slicer_command, slicer.slice_meshes))
    return f"{binary} {slicer.SlicerSettings()!r} {code}"


class SliceCache:
    """Slicer results by mesh content and scale, kept in a JSON file so that each
    shape is sliced once across runs of this script."""

    def __init__(self, path: Path | None, turns: int = 1, profile=None):
        """``turns``: each figure the mean over that many turns about the print direction;
        ``profile``: a checked :class:`SlicerProfile` every slice loads (its sha256 is in the key)."""
        self.path = path
        self.turns = turns
        self.profile = profile
        self.entries: dict[str, dict] = {}
        if path is not None and path.exists():
            self.entries = json.loads(path.read_text())

    @staticmethod
    def key(V: np.ndarray, F: np.ndarray, up: np.ndarray, scale: float, alpha_max: float) -> str:
        """The mesh, the scale and threshold, and what slices it: the slicer binary (its
        path, size and date) and the settings and code of experiments.measure.slicer, so a new
        slicer or a changed option never reuses an old figure."""
        digest = hashlib.sha1()
        for array in (np.round(np.asarray(V, float), 10), np.asarray(F, np.int64), np.asarray(up, float)):
            digest.update(np.ascontiguousarray(array).tobytes())
        digest.update(f"{scale:.9g} {alpha_max:g}".encode())
        digest.update(_slicer_identity().encode())
        return digest.hexdigest()

    def entry_key(self, V: np.ndarray, F: np.ndarray, up: np.ndarray, scale: float, alpha_max: float) -> str:
        """:meth:`key` with this cache's turns and profile (its sha256): a figure of other turns
        or another profile is never reused."""
        key = self.key(V, F, up, scale, alpha_max)
        if self.turns == 1 and self.profile is None:
            return key
        return hashlib.sha1(f"{key} turns={self.turns} profile={getattr(self.profile, 'sha256', None)}".encode()).hexdigest()

    def settings(self, size_mm: float, bed_mm: float):
        """The SlicerSettings of a slice at ``size_mm`` (the profile's, if any). This file is
        the benchmarks' cache: the app's slice store is off, so every miss here is sliced
        now and its ``slice_seconds`` are a real slice's."""
        import dataclasses

        from supportless.experiments.measure.slicer import SlicerSettings

        if self.profile is not None:
            return dataclasses.replace(self.profile.settings(size_mm, bed_mm=bed_mm), cache=False)
        return SlicerSettings(size_mm=size_mm, bed_mm=bed_mm, cache=False)

    def slice(self, V: np.ndarray, F: np.ndarray, up: np.ndarray, scale: float, alpha_max: float, name: str) -> dict:
        """Support filament of (V, F) printed along ``up`` at ``scale`` mm per unit."""
        from supportless.experiments.measure.slicer import common_scale, slice_meshes

        key = self.entry_key(V, F, up, scale, alpha_max)
        if key in self.entries:
            return self.entries[key]
        # slice_meshes scales the largest extent to size_mm; choose size_mm so
        # that its scale is exactly ours (one fixed scale per mesh).
        extent = 1.0 / common_scale([V], up, 1.0)
        settings = self.settings(scale * extent, max(250.0, 1.05 * scale * extent))
        started = time.perf_counter()
        (result,) = slice_meshes([(V, F)], up, alpha_max, names=[name], settings=settings, turns=self.turns)
        entry = {**result.as_dict(), "slice_seconds": time.perf_counter() - started}
        if result.ok and not math.isclose(result.scale, scale, rel_tol=1e-6):
            raise RuntimeError(f"slicer scale {result.scale} differs from the requested {scale}")
        if result.ok:  # a failure (a timeout under load, a crash) is tried again next time
            self.entries[key] = entry
            if self.path is not None:
                self.path.write_text(json.dumps(self.entries))
        return entry
