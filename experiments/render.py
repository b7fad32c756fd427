"""Headless pictures of a run: the shape with its risky facets, and convergence.

matplotlib with the Agg backend (no display needed, works on a cluster node).
Risky facets (those that need support, METHOD section 6) are drawn red on a
grey, shaded surface, in two views: from the side and from below, where the
overhangs are.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from supportless.framework.geometry.frames import to_z_up

__all__ = ["render_shape", "plot_convergence", "read_history", "risky_mask", "figure_to_png", "figure_png_bytes", "pyplot"]

RISKY = (0.84, 0.15, 0.16)
SAFE = (0.72, 0.74, 0.78)
PLATE = (0.30, 0.45, 0.70)


def pyplot():
    """matplotlib.pyplot on the Agg backend (headless: no display needed, works on a cluster node)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def figure_png_bytes(figure, dpi: int = 110) -> bytes:
    """A figure as PNG bytes; the figure is closed."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi)
    pyplot().close(figure)
    return buffer.getvalue()


def figure_to_png(figure, path: str | Path, dpi: int = 110) -> None:
    """Save a figure as PNG atomically and close it."""
    from supportless.framework.plumbing.atomic import atomic_write_bytes

    atomic_write_bytes(path, figure_png_bytes(figure, dpi))


def _boundary_edges(faces: np.ndarray) -> np.ndarray:
    from supportless.framework.geometry.solid import boundary_facets

    return boundary_facets(faces)


def risky_mask(vertices: np.ndarray, facets: np.ndarray, up: np.ndarray, alpha_max: float) -> np.ndarray:
    """(f,) bool: facets that need support (the metrics module's definition).

    Parameters
    ----------
    vertices : (n, d); facets : (f, d) surface facets (triangles in 3D, edges in 2D)
    """
    from supportless.experiments.measure.support import risky_facets

    return risky_facets(vertices, facets, up, alpha_max)


def render_shape(
    path: str | Path,
    vertices: np.ndarray,
    faces: np.ndarray,
    up: np.ndarray,
    alpha_max: float,
    title: str = "",
    max_facets: int = 20_000,
) -> dict[str, float]:
    """Draw a shape with its risky facets in red and save a PNG.

    Parameters
    ----------
    path : output .png
    vertices : (n, d) float array, d = 3 or 2
    faces : (f, 3) int array: outward triangles (3D) or the planar triangles (2D)
    up : (d,) build direction; alpha_max : degrees
    title : shown above the views
    max_facets : above this many facets a decimated copy is drawn (the picture,
        not the counts, is approximate)

    Returns
    -------
    dict with ``facets`` and ``risky`` (counts of surface facets drawn as risky)
    """
    plt = pyplot()
    V = np.asarray(vertices, float)
    F = np.asarray(faces, np.int64)
    up = np.asarray(up, float)
    if V.shape[1] == 2:
        return _render_2d(plt, path, V, F, up, alpha_max, title)
    risky = risky_mask(V, F, up, alpha_max)
    counts = {"facets": float(len(F)), "risky": float(risky.sum())}
    if len(F) > max_facets:
        # Draw a decimated copy (mplot3d slows down with the facet count); the
        # counts in the title are those of the full mesh.
        from supportless.framework.rigging.volume import decimate

        V, F = decimate(V, F, max_facets)
        risky = risky_mask(V, F, up, alpha_max)
    W = to_z_up(V, up)
    W = W - np.array([W[:, 0].mean(), W[:, 1].mean(), W[:, 2].min()])
    corners = W[F]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    keep = np.arange(len(F))
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    figure = plt.figure(figsize=(9.0, 4.4))
    span = float(np.ptp(W, axis=0).max()) or 1.0
    for index, (elev, azim, label) in enumerate(((22, -58, "side"), (-32, -58, "from below"))):
        axes = figure.add_subplot(1, 2, index + 1, projection="3d")
        view = np.array(
            [
                math.cos(math.radians(elev)) * math.cos(math.radians(azim)),
                math.cos(math.radians(elev)) * math.sin(math.radians(azim)),
                math.sin(math.radians(elev)),
            ]
        )
        # Back-face culling: mplot3d sorts polygons by depth only roughly, so
        # facets turned away would show through; a closed surface hides them anyway.
        facing = keep[normals[keep] @ view > 0]
        # Lambert shading towards the viewer keeps the shape readable without a light setup.
        shade = 0.45 + 0.55 * (normals[facing] @ view)
        base = np.where(risky[facing, None], np.array(RISKY), np.array(SAFE))
        colours = np.clip(base * shade[:, None], 0, 1)
        half = 0.55 * span
        axes.set_xlim(-half, half)
        axes.set_ylim(-half, half)
        axes.set_zlim(0, 2 * half)
        # The plate is always drawn behind the shape, so that the underside
        # (where the support goes) stays visible in the view from below.
        axes.computed_zorder = False
        plate = np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]])
        axes.add_collection3d(Poly3DCollection([plate], facecolors=[(*PLATE, 0.12)], edgecolors=[(*PLATE, 0.5)], zorder=0))
        collection = Poly3DCollection(corners[facing], facecolors=colours, edgecolors="none", linewidths=0, zorder=1)
        axes.add_collection3d(collection)
        axes.view_init(elev=elev, azim=azim)
        axes.set_box_aspect((1, 1, 1))
        axes.set_axis_off()
        axes.set_title(label, fontsize=9)
    figure.suptitle(
        f"{title}\n{int(counts['risky'])} of {int(counts['facets'])} facets need support (red), alpha_max {alpha_max:g}°",
        fontsize=10,
    )
    figure.subplots_adjust(left=0, right=1, bottom=0, top=0.86, wspace=0)
    figure_to_png(figure, path)
    return counts


def _render_2d(plt, path, V, F, up, alpha_max, title) -> dict[str, float]:
    from matplotlib.collections import LineCollection, PolyCollection

    edges = _boundary_edges(F)
    risky = risky_mask(V, edges, up, alpha_max)
    # Rotate so that up is +y on the page.
    angle = math.atan2(up[0], up[1])
    R = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    W = V @ R.T
    W = W - np.array([W[:, 0].mean(), W[:, 1].min()])
    figure, axes = plt.subplots(figsize=(6.0, 4.6))
    axes.add_collection(PolyCollection(W[F], facecolors=SAFE, edgecolors=(1, 1, 1, 0.35), linewidths=0.3))
    axes.add_collection(LineCollection(W[edges[~risky]], colors=[(0.25, 0.25, 0.3)], linewidths=0.8))
    axes.add_collection(LineCollection(W[edges[risky]], colors=[RISKY], linewidths=2.5))
    lo, hi = W.min(axis=0), W.max(axis=0)
    pad = 0.08 * float((hi - lo).max() or 1.0)
    axes.plot([lo[0] - pad, hi[0] + pad], [0, 0], color=PLATE, linewidth=2)
    axes.set_xlim(lo[0] - pad, hi[0] + pad)
    axes.set_ylim(-pad, hi[1] + pad)
    axes.set_aspect("equal")
    axes.set_axis_off()
    axes.set_title(f"{title}\n{int(risky.sum())} of {len(edges)} boundary edges need support (red), alpha_max {alpha_max:g}°", fontsize=9)
    figure.tight_layout()
    figure_to_png(figure, path)
    return {"facets": float(len(edges)), "risky": float(risky.sum())}


def plot_convergence(path: str | Path, history: Sequence[Mapping], title: str = "", weights: Mapping[str, float] | None = None) -> None:
    """Best and mean objective against evaluations, and each term at the best point.

    Parameters
    ----------
    history : records as written to history.jsonl
        (``nfev``, ``best``, ``mean``, ``terms``)
    weights : term weights, to label the terms (values are unweighted)
    """
    plt = pyplot()
    figure, (left, right) = plt.subplots(1, 2, figsize=(9.0, 3.6))
    nfev = np.array([r["nfev"] for r in history], float)
    best = np.array([np.nan if r.get("best") is None else r["best"] for r in history], float)
    mean = np.array([np.nan if r.get("mean") is None else r["mean"] for r in history], float)
    if len(nfev):
        left.plot(nfev, best, color="C0", label="best")
        if np.isfinite(mean).any():
            left.plot(nfev, mean, color="C0", alpha=0.35, linewidth=0.8, label="batch mean")
        names: list[str] = []
        for r in history:
            names.extend(k for k in r.get("terms", {}) if k not in names)
        for i, name in enumerate(names):
            values = np.array([np.nan if r.get("terms", {}).get(name) is None else r["terms"][name] for r in history], float)
            label = name if not weights or name not in weights else f"{name} (w={weights[name]:g})"
            right.plot(nfev, values, color=f"C{i + 1}", label=label)
        positive = best[np.isfinite(best)]
        if positive.size and (positive > 0).all() and positive.max() / positive.min() > 20:
            left.set_yscale("log")
        if names:
            right.legend(fontsize=8)
        left.legend(fontsize=8)
    else:
        left.text(0.5, 0.5, "no iterations recorded", ha="center", va="center", transform=left.transAxes)
    left.set_xlabel("evaluations")
    left.set_ylabel("objective")
    left.set_title("objective", fontsize=9)
    right.set_xlabel("evaluations")
    right.set_ylabel("term value (unweighted)")
    right.set_title("terms at the best point", fontsize=9)
    for axes in (left, right):
        axes.grid(alpha=0.3)
    figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    figure_to_png(figure, path)


def read_history(path: str | Path) -> list[dict]:
    """Records of a history.jsonl (a truncated last line, from a killed run, is skipped)."""
    import json

    records = []
    path = Path(path)
    if not path.exists():
        return records
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records
