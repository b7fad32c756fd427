"""The final judge's slice function: PrusaSlicer as a function of meshes and turns, for one run.

:func:`support_judge` wraps :func:`.slicer.slice_meshes` for the judges of
experiments.select and experiments.joint: every shape printed at the scale of
the shape as given, each (mesh, turn) sliced once a run.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from supportless.framework.geometry.frames import to_z_up

from . import slicer
from .slicer import SlicerSettings, common_scale

__all__ = ["support_judge"]


def support_judge(
    up: Sequence[float], alpha_max: float | None, size_mm: float, settings: SlicerSettings | None = None, reference: np.ndarray | None = None,
):
    """The final judge's slice function (experiments.select.SliceFunction).

    ``support_mm(meshes, angles)`` slices each mesh at each turn in ``angles``
    (degrees about the print direction), the first mesh (the rest shape)
    printed at ``size_mm`` and the others at its scale, and returns their
    support filament in mm, shape (len(meshes), len(angles)); NaN where a
    slice failed. ``alpha_max`` None slices at the profile's own threshold
    (``settings.config``); ``settings``' size is replaced by ``size_mm``.

    One function serves one run: a mesh it has sliced at a turn (at the same
    reference scale) is not sliced again, so the orientation judge and the
    deformation judge share the shape as given's slices. Nothing outlives the
    function (a new run makes a new one), so nothing can go stale.

    ``reference`` (the shape as given's vertices) fixes the print scale once:
    its largest extent is printed at ``size_mm`` whatever mesh comes first in
    a call, so a turned shape (whose axis-aligned extent differs) is printed
    at the same scale as the shape as given.
    """
    import hashlib

    fixed_scale = None
    if reference is not None and len(up) == 3:
        fixed_scale = common_scale([to_z_up(np.asarray(reference, dtype=float), np.asarray(up, dtype=float))], (0.0, 0.0, 1.0), size_mm)

    settings = dataclasses.replace(settings or SlicerSettings(), size_mm=size_mm)
    known: dict[tuple[str, str, float], float] = {}  # (reference, mesh, turn) -> support mm; successes only

    def digest(mesh) -> str:
        # Up to a translation (the part is put on the bed and centred anyway) and to
        # 1e-7 of its extent (below the STL's float32): the rest pose skinned at
        # x = 0 and the shape as given differ by a shift and in the last bits only.
        V, F = mesh
        V = np.asarray(V, dtype=float)
        V = V - V.min(axis=0)
        grid = np.round(V / max(float(V.max()), 1e-300) * 1e7).astype(np.int64)
        return hashlib.sha1(np.ascontiguousarray(grid).tobytes() + np.ascontiguousarray(F, dtype=np.int64).tobytes()).hexdigest()

    def support_mm(meshes, angles=(0.0,)):
        angles = [float(a) for a in angles]
        keys = [digest(m) for m in meshes]
        out = np.full((len(meshes), len(angles)), np.nan)
        todo = [i for i, k in enumerate(keys) if not all((keys[0], k, a) in known for a in angles)]
        if todo:
            up3 = np.asarray(up, dtype=float)
            first = np.asarray(meshes[0][0])
            if fixed_scale is not None:
                results = slicer.slice_meshes([meshes[i] for i in todo], up, alpha_max, settings=settings, angles=angles, scale=fixed_scale)
            elif len(up3) == 3 and first.ndim == 2 and first.shape[1] == 3:
                scale = common_scale([to_z_up(first.astype(float), up3)], (0.0, 0.0, 1.0), size_mm)
                results = slicer.slice_meshes([meshes[i] for i in todo], up, alpha_max, settings=settings, angles=angles, scale=scale)
            else:
                results = slicer.slice_meshes([meshes[i] for i in todo], up, alpha_max, settings=settings, angles=angles)
            for i, r in zip(todo, results):
                for a, v in zip(angles, r.support_turns_mm):
                    if math.isfinite(v):
                        known[(keys[0], keys[i], a)] = float(v)
                out[i] = r.support_turns_mm
        for i, k in enumerate(keys):
            for j, a in enumerate(angles):
                if (keys[0], k, a) in known:
                    out[i, j] = known[(keys[0], k, a)]
        return out

    return support_mm
