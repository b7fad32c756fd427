"""The report's figures as PNG bytes: convergence per optimizer, the Pareto view, support reduction per mesh."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from supportless.experiments.render import figure_png_bytes, pyplot
from supportless.framework.errors import ConfigError
from supportless.experiments.schema import Mode

from .load import RunRow
from .tables import SUMMARY_SOURCES, Group, leading_column

__all__ = [
    "REST_SHAPE_NOTE",
    "Figure",
    "ReferencePoint",
    "kept_rest_shape",
    "all_kept_rest_shape",
    "plot_convergence",
    "pareto_front",
    "plot_pareto",
    "plot_mesh_bars",
    "report_plots",
]

#: What the report says in place of a support plot when no run changed anything.
REST_SHAPE_NOTE = "Every run kept its rest shape: no candidate needed less support within the limits; nothing to plot."
#: Below this (a fraction: of the diagonal, the volume, the rest's support) a figure counts as
#: unchanged: the rest shape measured against itself comes out at ~1e-13, not 0.
REST_TOLERANCE = 1e-9


def _series(row: RunRow) -> str:
    """A convergence curve's legend: the optimizer, and the mode when it is not plain deformation."""
    return row.optimizer if row.mode == Mode.deform.value else f"{row.optimizer}, {row.mode}"


def plot_convergence(rows: Sequence[RunRow]) -> bytes | None:
    """Best objective against evaluations, one panel per mesh and one colour per optimizer:
    thin lines per run, the thick line is the median over that optimizer's runs on that mesh."""
    with_history = [r for r in rows if r.history]
    if not with_history:
        return None
    plt = pyplot()
    meshes = list(dict.fromkeys(r.mesh for r in with_history))
    optimizers = list(dict.fromkeys(_series(r) for r in with_history))
    columns = min(3, len(meshes))
    lines = math.ceil(len(meshes) / columns)
    figure, grid = plt.subplots(lines, columns, figsize=(4.2 * columns + 1.0, 3.6 * lines), squeeze=False)
    for axes in grid.ravel()[len(meshes):]:
        axes.set_visible(False)
    for axes, mesh in zip(grid.ravel(), meshes):
        positive = True
        for i, name in enumerate(optimizers):
            colour = f"C{i % 10}"
            curves = []
            for row in with_history:
                if _series(row) != name or row.mesh != mesh:
                    continue
                nfev = np.array([h["nfev"] for h in row.history], float)
                best = np.array([math.nan if h.get("best") is None else h["best"] for h in row.history], float)
                axes.plot(nfev, best, color=colour, alpha=0.3, linewidth=0.8)
                curves.append((nfev, best))
                positive &= bool(np.all(best[np.isfinite(best)] > 0))
            if not curves:
                continue
            grid_x = np.linspace(min(c[0].min() for c in curves), max(c[0].max() for c in curves), 200)
            # Best-so-far is a step function: hold each value until the next record.
            stacked = np.array([c[1][np.clip(np.searchsorted(c[0], grid_x, side="right") - 1, 0, len(c[0]) - 1)] for c in curves])
            axes.plot(grid_x, np.nanmedian(stacked, axis=0), color=colour, linewidth=2.2, label=f"{name} (median of {len(curves)})")
        if positive:
            axes.set_yscale("log")
        axes.set_title(mesh, fontsize=10)
        axes.set_xlabel("objective evaluations")
        axes.set_ylabel("best objective so far")
        axes.grid(alpha=0.3)
        axes.legend(fontsize=7)
    figure.suptitle("Convergence per optimizer")
    figure.tight_layout()
    return figure_png_bytes(figure, dpi=100)


def pareto_front(distortion: np.ndarray, reduction: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated points (less distortion, more reduction), by distortion.

    Parameters
    ----------
    distortion, reduction : (n,) arrays

    Returns
    -------
    (k,) int array
    """
    order = np.lexsort((-reduction, distortion))
    front, best = [], -math.inf
    for index in order:
        if reduction[index] > best:
            front.append(index)
            best = reduction[index]
    return np.array(front, dtype=int)


def _reduction_source(rows: Sequence[RunRow]) -> tuple[tuple[str, ...], str]:
    """Where the support reduction is read (:func:`tables.leading_column`: the slicer's when
    every finished run has it, else the column-cast proxy's) and its axis label."""
    column = leading_column(rows)
    label = "support reduction, PrusaSlicer (%)" if column == "slicer_support_reduction" else "support reduction, column-cast (%)"
    return SUMMARY_SOURCES[column], label


def _chosen_source(row: RunRow) -> str | None:
    """The source of the candidate the run's judge returned (result.json's selection), e.g. "rest"; None when unknown."""
    candidates, chosen = row.get("selection", "candidates"), row.get("selection", "chosen")
    if isinstance(candidates, list) and isinstance(chosen, int) and 0 <= chosen < len(candidates) and isinstance(candidates[chosen], dict):
        return candidates[chosen].get("source")
    return None


def kept_rest_shape(row: RunRow) -> bool:
    """Whether a run returned the shape as given: its judge chose the rest candidate, or its
    distortion and volume change are (within :data:`REST_TOLERANCE`) zero; and its support,
    by every measure it has, did not change either (a turn alone changes the support but
    not the shape: that run did not keep its rest shape in the sense that matters here)."""
    near_zero = lambda values: all(abs(v) <= REST_TOLERANCE for v in values if math.isfinite(v))  # noqa: E731
    distortion = [row.number("metrics", "after", "hausdorff_rel"), row.number("metrics", "after", "volume_change_rel")]
    shape_kept = _chosen_source(row) == "rest" or (any(math.isfinite(v) for v in distortion) and near_zero(distortion))
    support = [row.number(*SUMMARY_SOURCES["slicer_support_reduction"]), row.number(*SUMMARY_SOURCES["support_reduction"])]
    return shape_kept and near_zero(support)


def all_kept_rest_shape(rows: Sequence[RunRow]) -> bool:
    """Whether there are finished runs and every one kept its rest shape (:func:`kept_rest_shape`):
    a support plot of them would only draw the numerical noise of zero."""
    ok = [r for r in rows if r.ok]
    return bool(ok) and all(kept_rest_shape(r) for r in ok)


@dataclass(frozen=True)
class ReferencePoint:
    """A result from elsewhere drawn on the Pareto view (fractions, like the runs'):
    its support reduction, Hausdorff after alignment and volume change."""

    label: str
    reduction: float
    hausdorff: float
    volume_change: float = math.nan

    @classmethod
    def parse(cls, text: str) -> "ReferencePoint":
        """``LABEL=REDUCTION,HAUSDORFF[,VOLUME]`` in per cent, e.g. ``prototype=41.5,22,0.04``."""
        label, _, numbers = text.partition("=")
        try:
            values = [float(v) / 100.0 for v in numbers.split(",")]
        except ValueError:
            values = []
        if not label.strip() or len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
            raise ConfigError(
                f"reference point {text!r} is not LABEL=REDUCTION,HAUSDORFF[,VOLUME]",
                "give per cents, e.g. --point prototype=41.5,22,0.04",
            )
        return cls(label.strip(), *values)


#: The slicer reduction's noise: the judge's allowance over the rest's support (half of both spreads over the turns).
SLICER_NOISE = ("slicer", "after", "slicer_support_reduction_noise")


def _noise(row: RunRow, source: tuple[str, ...]) -> float:
    """The error bar of a run's support reduction: the turn noise for the slicer's, 0 otherwise or when unknown."""
    if source[0] != "slicer":
        return 0.0
    value = row.number(*SLICER_NOISE)
    return value if math.isfinite(value) else 0.0


def plot_pareto(rows: Sequence[RunRow], groups: Sequence[Group], references: Sequence[ReferencePoint] = ()) -> bytes | None:
    """Support reduction (the slicer's where every run measured it) against distortion:
    the Hausdorff distance after alignment (left, the front as a line) and the volume
    change (right), one colour per group; ``references`` as labelled stars. The slicer's
    reductions carry the turn noise as error bars (result.json's ``slicer_support_reduction_noise``)."""
    source, ylabel = _reduction_source(rows)
    points = [
        (g.label, r.number("metrics", "after", "hausdorff_rel"), r.number(*source), r.number("metrics", "after", "volume_change_rel"), _noise(r, source))
        for g in groups
        for r in g.ok_rows
    ]
    points = [p for p in points if math.isfinite(p[1]) and math.isfinite(p[2])]
    if not points:
        return None
    plt = pyplot()
    figure, (axes, volume_axes) = plt.subplots(1, 2, figsize=(11.0, 4.6), sharey=True, gridspec_kw={"width_ratios": [3, 2]})
    labels = [g.label for g in groups]
    for i, label in enumerate(labels):
        mine = [p for p in points if p[0] == label]
        if mine:
            axes.scatter([100 * p[1] for p in mine], [100 * p[2] for p in mine], s=28, color=f"C{i % 10}", label=label, alpha=0.85)
            volume_axes.scatter([100 * p[3] for p in mine], [100 * p[2] for p in mine], s=28, color=f"C{i % 10}", alpha=0.85)
            if any(p[4] > 0 for p in mine):  # the slicer's turn noise
                for ax, x in ((axes, 1), (volume_axes, 3)):
                    ax.errorbar([100 * p[x] for p in mine], [100 * p[2] for p in mine], yerr=[100 * p[4] for p in mine],
                                fmt="none", ecolor=f"C{i % 10}", alpha=0.5, capsize=2)
    distortion = np.array([p[1] for p in points])
    reduction = np.array([p[2] for p in points])
    front = pareto_front(distortion, reduction)
    axes.plot(100 * distortion[front], 100 * reduction[front], color="black", linewidth=1, alpha=0.6, label="Pareto front")
    for point in references:
        axes.scatter([100 * point.hausdorff], [100 * point.reduction], marker="*", s=160, color="black", zorder=3)
        axes.annotate(point.label, (100 * point.hausdorff, 100 * point.reduction), textcoords="offset points", xytext=(6, 4), fontsize=8)
        if math.isfinite(point.volume_change):
            volume_axes.scatter([100 * point.volume_change], [100 * point.reduction], marker="*", s=160, color="black", zorder=3)
            volume_axes.annotate(point.label, (100 * point.volume_change, 100 * point.reduction), textcoords="offset points",
                                 xytext=(6, 4), fontsize=8)
    for ax in (axes, volume_axes):
        ax.axhline(0, color="grey", linewidth=0.8)
        ax.grid(alpha=0.3)
    axes.set_xlabel("distortion: Hausdorff after rigid alignment (% of diagonal)")
    axes.set_ylabel(ylabel)
    axes.set_title("Support reduction against distortion")
    axes.legend(fontsize=7, loc="best")
    volume_axes.axvline(0, color="grey", linewidth=0.8)
    volume_axes.set_xlabel("volume change (%)")
    volume_axes.set_title("... and against the volume change")
    figure.tight_layout()
    return figure_png_bytes(figure, dpi=100)


def plot_mesh_bars(rows: Sequence[RunRow]) -> bytes | None:
    """Mean support reduction per mesh, one bar per optimizer and energy: the slicer's
    where every run measured it (error bar: the std over seeds and the turn noise,
    added in quadrature), else the column-cast proxy's (error bar: std)."""
    source, ylabel = _reduction_source(rows)
    ok = [r for r in rows if r.ok and math.isfinite(r.number(*source))]
    if not ok:
        return None
    meshes = list(dict.fromkeys(r.mesh for r in ok))
    series = list(dict.fromkeys(f"{r.optimizer} / {r.energy}" for r in ok))
    plt = pyplot()
    figure, axes = plt.subplots(figsize=(max(5.0, 1.6 * len(meshes) * max(1, len(series)) ** 0.5 + 3), 4.2))
    width = 0.8 / len(series)
    for j, name in enumerate(series):
        means, spreads = [], []
        for mesh in meshes:
            mine = [r for r in ok if r.mesh == mesh and f"{r.optimizer} / {r.energy}" == name]
            data = np.array([100 * r.number(*source) for r in mine])
            noise = np.mean([100 * _noise(r, source) for r in mine]) if mine else 0.0
            means.append(data.mean() if data.size else math.nan)
            spreads.append(math.hypot(data.std(ddof=1) if data.size > 1 else 0.0, noise))
        x = np.arange(len(meshes)) + (j - (len(series) - 1) / 2) * width
        axes.bar(x, means, width, yerr=spreads, capsize=3, color=f"C{j % 10}", label=name)
    axes.set_xticks(np.arange(len(meshes)), meshes)
    axes.axhline(0, color="grey", linewidth=0.8)
    axes.set_ylabel(ylabel)
    axes.set_title("Support reduction per mesh (mean over seeds)")
    axes.grid(alpha=0.3, axis="y")
    axes.legend(fontsize=7)
    figure.tight_layout()
    return figure_png_bytes(figure, dpi=100)


@dataclass(frozen=True)
class Figure:
    """One figure of the report: its caption, the PNG (None: nothing drawn) and, in place
    of a drawing that would mislead, a sentence that says why there is none."""

    caption: str
    png: bytes | None
    note: str | None = None


def report_plots(rows: Sequence[RunRow], groups: Sequence[Group], references: Sequence[ReferencePoint] = ()) -> dict[str, Figure]:
    """Every figure of the report, ``{key: Figure}`` in page order; the key names the file
    ``report_<key>.png``. When every run kept its rest shape the two support plots are
    replaced by :data:`REST_SHAPE_NOTE` (their axes would span only rounding noise, e.g.
    6.8e-14 to 7.5e-14); the convergence plot is still drawn: the search did run."""
    figures = {"convergence": Figure("Convergence per optimizer", plot_convergence(rows))}
    support = {"pareto": "Support reduction against distortion (Pareto view)", "meshes": "Support reduction per mesh"}
    if all_kept_rest_shape(rows):
        return figures | {key: Figure(caption, None, REST_SHAPE_NOTE) for key, caption in support.items()}
    figures["pareto"] = Figure(support["pareto"], plot_pareto(rows, groups, references))
    figures["meshes"] = Figure(support["meshes"], plot_mesh_bars(rows))
    return figures
