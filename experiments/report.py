"""Comparison reports of runs and sweeps: ``supportless report DIR [DIR ...]``.

Reads every run directory under the given folders (single runs and Hydra
multirun sweeps alike: a run directory is one with ``.hydra/``, ``result.json``
or ``error.json``) and writes, into ``--out`` (default: the one DIR given, or
``./report``):

* ``report.csv``  -- one row per run: status, the swept parameters (from
  ``.hydra/overrides.yaml``), final objective and terms, outcome metrics, time;
* ``report.md``   -- the same tables in Markdown plus group summaries, with the
  plots as PNG files beside it;
* ``report.html`` -- a self-contained page (images embedded as data URIs,
  no script, no external resource).

Groups are runs that differ only in their seed: each gets the mean and sample
standard deviation of its objective, support reduction, distortion and time.
A run that failed (an ``error.json``, or no ``result.json`` at all) is listed
with its error, never dropped.
"""

from __future__ import annotations

import argparse
import base64
import csv
import html
import io
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from supportless.experiments.names import OK_STATUSES
from supportless.framework.errors import ConfigError

__all__ = ["RunRow", "Group", "Report", "find_runs", "load_run", "summarise", "pareto_front", "write_report", "main"]

#: (column, result path, description) of the metric columns, in order.
METRIC_COLUMNS = (
    ("support_before", ("metrics", "before", "support_volume"), "support volume of the rest shape"),
    ("support_after", ("metrics", "after", "support_volume"), "support volume of the result"),
    ("support_reduction", ("metrics", "after", "support_reduction"), "1 - after / before"),
    ("risky_area_before", ("metrics", "before", "risky_area"), "risky area, rest"),
    ("risky_area_after", ("metrics", "after", "risky_area"), "risky area, result"),
    ("hausdorff_rel", ("metrics", "after", "hausdorff_rel"), "Hausdorff distance after rigid alignment / diagonal"),
    ("volume_change_rel", ("metrics", "after", "volume_change_rel"), "relative volume change"),
    ("inverted_elements", ("metrics", "after", "inverted_elements"), "inverted volume elements"),
    ("self_intersection", ("metrics", "after", "self_intersection_volume"), "self-intersection volume"),
    ("slicer_support_before", ("slicer", "before", "slicer_support_mm"), "PrusaSlicer support filament (mm), rest"),
    ("slicer_support_after", ("slicer", "after", "slicer_support_mm"), "PrusaSlicer support filament (mm), result"),
    ("slicer_support_reduction", ("slicer", "after", "slicer_support_reduction"), "1 - after / before, slicer"),
)
SUMMARY_COLUMNS = ("objective", "support_reduction", "hausdorff_rel", "seconds")
MODES_CAPTION = (
    "Support volume by column casting (medians over runs; the change against the rest shape in brackets), "
    "PrusaSlicer's support filament where measured, and the distortion after rigid alignment."
)


@dataclass
class RunRow:
    """One run directory as the report sees it."""

    path: Path
    status: str
    error: str | None
    overrides: dict[str, str]
    result: dict[str, Any] | None
    history: list[dict] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.status in OK_STATUSES

    def get(self, *keys: str) -> Any:
        value: Any = self.result
        for key in keys:
            if not isinstance(value, dict):
                return None
            value = value.get(key)
        return value

    def number(self, *keys: str) -> float:
        value = self.get(*keys)
        return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan

    @property
    def mesh(self) -> str:
        return str(self.get("mesh", "name") or _config(self, "mesh", "name") or _config(self, "mesh", "spec") or "?")

    @property
    def optimizer(self) -> str:
        return str(self.get("optimizer", "label") or _config(self, "optimizer", "label") or _config(self, "optimizer", "name") or "?")

    @property
    def energy(self) -> str:
        return str(self.get("energy", "label") or _config(self, "energy", "label") or "?")

    @property
    def mode(self) -> str:
        return str(self.get("mode") or _config(self, "mode") or "deform")

    @property
    def seed(self) -> Any:
        seed = self.get("seed")
        return seed if seed is not None else _config(self, "seed")


def _config(row: RunRow, *keys: str) -> Any:
    value: Any = (row.result or {}).get("config")
    for key in keys:
        if not isinstance(value, dict):
            return None
        value = value.get(key)
    return value


# --------------------------------------------------------------------------- reading


def _is_run_dir(path: Path) -> bool:
    return (path / ".hydra").is_dir() or (path / "result.json").is_file() or (path / "error.json").is_file()


def find_runs(directories: Iterable[str | Path]) -> list[Path]:
    """Every run directory under the given folders, sorted (a sweep's jobs by number)."""
    found: list[Path] = []
    for directory in directories:
        root = Path(directory)
        if not root.exists():
            raise ConfigError(f"report folder {root} does not exist", "give the output folder of a run or a sweep")
        if _is_run_dir(root):
            found.append(root)
            continue
        for current, subdirs, _files in os.walk(root):
            here = Path(current)
            if _is_run_dir(here):
                found.append(here)
                subdirs[:] = []  # runs are not nested
                continue
            subdirs[:] = [d for d in subdirs if not d.startswith(".")]
    unique = sorted(set(p.resolve() for p in found), key=_natural_key)
    return unique


def _natural_key(path: Path):
    return [int(part) if part.isdigit() else part for part in path.parts]


def _read_overrides(path: Path) -> dict[str, str]:
    file = path / ".hydra" / "overrides.yaml"
    if not file.is_file():
        return {}
    from omegaconf import OmegaConf

    try:
        items = OmegaConf.to_container(OmegaConf.load(file))
    except Exception:
        return {}
    overrides: dict[str, str] = {}
    for item in items or []:
        key, _, value = str(item).partition("=")
        overrides[key.lstrip("+~")] = value
    return overrides


def _read_json(path: Path) -> dict | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return data if isinstance(data, dict) else None
    except (OSError, json.JSONDecodeError):
        return None


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return float("-inf")


def load_run(path: Path) -> RunRow:
    """Read one run directory; a failure becomes a row with status "failed" and its error."""
    from supportless.experiments.render import read_history

    result = _read_json(path / "result.json")
    error = _read_json(path / "error.json")
    overrides = _read_overrides(path)
    if result is not None and error is not None and _mtime(path / "result.json") > _mtime(path / "error.json"):
        # A folder reused by a run that succeeded after one that failed (runs since the
        # change clear the folder first; older ones did not).
        error = None
    if error is not None:
        status = "interrupted" if error.get("status") == "interrupted" and result is not None else "failed"
        message = str(error.get("error") or error.get("type") or "unknown error")
        if result is None:
            result = {"config": error.get("config")}
    elif result is None:
        status = "failed"
        message = "no result.json: the run crashed or was killed before it started optimising"
    elif result.get("status") == "running":
        status = "failed"
        message = "killed while running (result.json holds the best point so far)"
    else:
        status = str(result.get("status", "unknown"))
        message = None if status in OK_STATUSES else str(result.get("message") or status)
    return RunRow(path, status, message, overrides, result, read_history(path / "history.jsonl"))


# --------------------------------------------------------------------------- tables


FIXED_COLUMNS = ("mesh", "optimizer", "energy", "seed")


def override_keys(rows: Sequence[RunRow]) -> list[str]:
    """Every override key of any run, in first-seen order."""
    keys: list[str] = []
    for row in rows:
        keys.extend(k for k in row.overrides if k not in keys)
    return keys


def swept_keys(rows: Sequence[RunRow]) -> list[str]:
    """Override keys whose value differs between runs (a constant override is not swept)."""
    return [k for k in override_keys(rows) if len({row.overrides.get(k) for row in rows}) > 1]


def term_names(rows: Sequence[RunRow]) -> list[str]:
    names: list[str] = []
    for row in rows:
        names.extend(k for k in (row.get("terms", "after") or {}) if k not in names)
    return names


def table(rows: Sequence[RunRow], base: Path, keys: Sequence[str] | None = None) -> tuple[list[str], list[list[Any]]]:
    """The per-run table: (header, rows of plain values; NaN where unknown).

    ``keys`` are the override columns (default: every override key); mesh,
    optimizer, energy and seed always have their own columns.
    """
    keys = [k for k in (override_keys(rows) if keys is None else keys) if k not in FIXED_COLUMNS]
    terms = term_names(rows)
    header = ["run", "status", *keys, "mesh", "optimizer", "energy", "seed", "objective_before", "objective"]
    header += [f"term_{t}" for t in terms] + [c[0] for c in METRIC_COLUMNS] + ["evaluations", "seconds", "error"]
    out = []
    for row in rows:
        values: list[Any] = [_relative(row.path, base), row.status, *[row.overrides.get(k, "") for k in keys]]
        values += [row.mesh, row.optimizer, row.energy, row.seed]
        values += [row.number("objective", "before"), row.number("objective", "after")]
        values += [row.number("terms", "after", t) for t in terms]
        values += [row.number(*c[1]) for c in METRIC_COLUMNS]
        values += [row.number("evaluations"), row.number("seconds"), row.error or ""]
        out.append(values)
    return header, out


def _relative(path: Path, base: Path) -> str:
    try:
        return str(path.resolve().relative_to(base.resolve())) or "."
    except ValueError:
        return str(path)


def group_label(row: RunRow, keys: Sequence[str]) -> str:
    """Runs differing only in their seed share a label."""
    parts = [f"{k}={row.overrides[k]}" for k in keys if k != "seed" and k in row.overrides]
    if not parts:
        parts = [row.mesh, row.optimizer, row.energy]
    return ", ".join(parts)


@dataclass
class Group:
    label: str
    rows: list[RunRow]

    @property
    def ok_rows(self) -> list[RunRow]:
        return [r for r in self.rows if r.ok]

    def values(self, column: str) -> np.ndarray:
        picks = {
            "objective": ("objective", "after"),
            "support_reduction": ("metrics", "after", "support_reduction"),
            "hausdorff_rel": ("metrics", "after", "hausdorff_rel"),
            "seconds": ("seconds",),
        }[column]
        data = np.array([r.number(*picks) for r in self.ok_rows], float)
        return data[np.isfinite(data)]

    def stats(self, column: str) -> tuple[float, float, int]:
        """(mean, sample standard deviation, count) of a column over the group's finished runs."""
        data = self.values(column)
        if data.size == 0:
            return math.nan, math.nan, 0
        spread = float(np.std(data, ddof=1)) if data.size > 1 else math.nan
        return float(np.mean(data)), spread, int(data.size)


def summarise(rows: Sequence[RunRow]) -> list[Group]:
    """Groups of runs that differ only in their seed, in first-seen order."""
    keys = swept_keys(rows)
    groups: dict[str, Group] = {}
    for row in rows:
        label = group_label(row, keys)
        groups.setdefault(label, Group(label, [])).rows.append(row)
    return list(groups.values())


# --------------------------------------------------------------------------- plots


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _png(figure) -> bytes:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=100)
    _pyplot().close(figure)
    return buffer.getvalue()


def _series(row: RunRow) -> str:
    """A convergence curve's legend: the optimizer, and the mode when it is not plain deformation."""
    return row.optimizer if row.mode == "deform" else f"{row.optimizer}, {row.mode}"


def plot_convergence(rows: Sequence[RunRow]) -> bytes | None:
    """Best objective against evaluations, one panel per mesh and one colour per optimizer:
    thin lines per run, the thick line is the median over that optimizer's runs on that mesh."""
    with_history = [r for r in rows if r.history]
    if not with_history:
        return None
    plt = _pyplot()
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
    return _png(figure)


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


def plot_pareto(rows: Sequence[RunRow], groups: Sequence[Group]) -> bytes | None:
    """Support reduction against distortion, one colour per group, the front as a line."""
    points = [
        (g.label, r.number("metrics", "after", "hausdorff_rel"), r.number("metrics", "after", "support_reduction"))
        for g in groups
        for r in g.ok_rows
    ]
    points = [p for p in points if math.isfinite(p[1]) and math.isfinite(p[2])]
    if not points:
        return None
    plt = _pyplot()
    figure, axes = plt.subplots(figsize=(7.5, 4.6))
    labels = [g.label for g in groups]
    for i, label in enumerate(labels):
        xs = [100 * p[1] for p in points if p[0] == label]
        ys = [100 * p[2] for p in points if p[0] == label]
        if xs:
            axes.scatter(xs, ys, s=28, color=f"C{i % 10}", label=label, alpha=0.85)
    distortion = np.array([p[1] for p in points])
    reduction = np.array([p[2] for p in points])
    front = pareto_front(distortion, reduction)
    axes.plot(100 * distortion[front], 100 * reduction[front], color="black", linewidth=1, alpha=0.6, label="Pareto front")
    axes.axhline(0, color="grey", linewidth=0.8)
    axes.set_xlabel("distortion: Hausdorff after rigid alignment (% of diagonal)")
    axes.set_ylabel("support reduction (%)")
    axes.set_title("Support reduction against distortion")
    axes.grid(alpha=0.3)
    axes.legend(fontsize=7, loc="best")
    figure.tight_layout()
    return _png(figure)


def plot_mesh_bars(rows: Sequence[RunRow]) -> bytes | None:
    """Mean support reduction per mesh, one bar per optimizer and energy (error bar: std)."""
    ok = [r for r in rows if r.ok and math.isfinite(r.number("metrics", "after", "support_reduction"))]
    if not ok:
        return None
    meshes = list(dict.fromkeys(r.mesh for r in ok))
    series = list(dict.fromkeys(f"{r.optimizer} / {r.energy}" for r in ok))
    plt = _pyplot()
    figure, axes = plt.subplots(figsize=(max(5.0, 1.6 * len(meshes) * max(1, len(series)) ** 0.5 + 3), 4.2))
    width = 0.8 / len(series)
    for j, name in enumerate(series):
        means, spreads = [], []
        for mesh in meshes:
            data = np.array(
                [100 * r.number("metrics", "after", "support_reduction") for r in ok if r.mesh == mesh and f"{r.optimizer} / {r.energy}" == name]
            )
            means.append(data.mean() if data.size else math.nan)
            spreads.append(data.std(ddof=1) if data.size > 1 else 0.0)
        x = np.arange(len(meshes)) + (j - (len(series) - 1) / 2) * width
        axes.bar(x, means, width, yerr=spreads, capsize=3, color=f"C{j % 10}", label=name)
    axes.set_xticks(np.arange(len(meshes)), meshes)
    axes.axhline(0, color="grey", linewidth=0.8)
    axes.set_ylabel("support reduction (%)")
    axes.set_title("Support reduction per mesh (mean over seeds)")
    axes.grid(alpha=0.3, axis="y")
    axes.legend(fontsize=7)
    figure.tight_layout()
    return _png(figure)


# --------------------------------------------------------------------------- writing


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "–"
        if value == int(value) and abs(value) < 1e9:
            return str(int(value))
        return f"{value:.4g}"
    return str(value)


def _percent(value: float) -> str:
    return "–" if not math.isfinite(value) else f"{100 * value:.1f}%"


def _summary_table(groups: Sequence[Group]) -> tuple[list[str], list[list[str]]]:
    header = ["group", "runs", "failed", "objective", "support reduction", "distortion (Hausdorff)", "seconds"]
    body = []
    for g in groups:
        cells = [g.label, str(len(g.ok_rows)), str(len(g.rows) - len(g.ok_rows))]
        for column in SUMMARY_COLUMNS:
            mean, spread, n = g.stats(column)
            as_percent = column in ("support_reduction", "hausdorff_rel")
            show = _percent if as_percent else (lambda v: _fmt(float(v)))
            cells.append("–" if n == 0 else show(mean) + ("" if not math.isfinite(spread) else f" ± {show(spread)}"))
        body.append(cells)
    return header, body


MODES = (("orient", "orientation only"), ("deform", "deformation only"), ("orient_deform", "orient, then deform"))


def _modes_table(rows: Sequence[RunRow]) -> tuple[list[str], list[list[str]]] | None:
    """Rest against each mode, side by side per mesh (medians over the
    successful runs of each mode): support by column casting and, where
    measured, by the slicer, with the distortion. None with a single mode."""
    ok = [r for r in rows if r.ok]
    present = [m for m, _ in MODES if any(r.mode == m for r in ok)]
    if len(present) < 2 and present != ["orient"] and present != ["orient_deform"]:
        return None

    def median(values: list[float]) -> float:
        finite = [v for v in values if math.isfinite(v)]
        return float(np.median(finite)) if finite else math.nan

    def cell(runs: list[RunRow], stage: str) -> str:
        if not runs:
            return "–"
        column = median([r.number("metrics", stage, "support_volume") for r in runs])
        text = _fmt(column)
        if stage == "after":
            text += f" ({_percent(-median([r.number('metrics', 'after', 'support_reduction') for r in runs]))})"
        slicer = median([r.number("slicer", stage, "slicer_support_mm") for r in runs])
        if math.isfinite(slicer):
            text += f"; slicer {_fmt(slicer)} mm"
            if stage == "after":
                text += f" ({_percent(-median([r.number('slicer', 'after', 'slicer_support_reduction') for r in runs]))})"
        if stage == "after":
            text += f"; Hausdorff {_percent(median([r.number('metrics', 'after', 'hausdorff_rel') for r in runs]))}"
        return text

    header = ["mesh", "rest"] + [label for _, label in MODES]
    body = []
    for mesh in sorted({r.mesh for r in ok}):
        mine = [r for r in ok if r.mesh == mesh]
        body.append([mesh, cell(mine, "before")] + [cell([r for r in mine if r.mode == m], "after") for m, _ in MODES])
    return header, body


def _markdown_table(header: Sequence[str], body: Sequence[Sequence[Any]]) -> str:
    def cell(v: Any) -> str:
        return _fmt(v).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in body]
    return "\n".join(lines)


def _html_table(header: Sequence[str], body: Sequence[Sequence[Any]], status_column: int | None = None) -> str:
    parts = ["<table>", "<thead><tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in header) + "</tr></thead>", "<tbody>"]
    for row in body:
        failed = status_column is not None and str(row[status_column]) not in OK_STATUSES
        opening = '<tr class="failed">' if failed else "<tr>"
        parts.append(opening + "".join(f"<td>{html.escape(_fmt(v))}</td>" for v in row) + "</tr>")
    parts.append("</tbody></table>")
    return "\n".join(parts)


def _data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _gallery(rows: Sequence[RunRow]) -> list[tuple[str, Path, Path]]:
    """The best finished run of each mesh (most support reduction): its before/after renders."""
    picks = []
    for mesh in dict.fromkeys(r.mesh for r in rows):
        candidates = [r for r in rows if r.mesh == mesh and r.ok and (r.path / "after.png").is_file()]
        if not candidates:
            continue
        best = max(candidates, key=lambda r: np.nan_to_num(r.number("metrics", "after", "support_reduction"), nan=-math.inf))
        picks.append((f"{mesh}: {best.optimizer}, {best.energy}, seed {best.seed}", best.path / "before.png", best.path / "after.png"))
    return picks


CSS = """
body { font-family: system-ui, sans-serif; margin: 2em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: right; white-space: nowrap; }
.wide { overflow-x: auto; max-width: 100%; }
th { background: #f0f0f0; }
td:first-child, th:first-child { text-align: left; }
tr.failed td { background: #fde8e8; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.5em 0; }
.error { color: #a00; }
"""


@dataclass
class Report:
    """What :func:`write_report` wrote: ``files`` ("md", "html", "csv", plot keys) and the rows."""

    files: dict[str, Path]
    rows: list[RunRow]

    @property
    def failed(self) -> list[RunRow]:
        return [r for r in self.rows if not r.ok]


def _check_writable(folder: Path) -> None:
    """Create ``folder`` and make sure files can be written there, before any work."""
    import tempfile

    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as err:
        raise ConfigError(
            f"the report folder {folder} cannot be written ({err.strerror or type(err).__name__})",
            "give a writable folder with --out",
        ) from None


def write_report(directories: Sequence[str | Path], out: str | Path | None = None) -> Report:
    """Write report.md, report.html and report.csv for the runs under ``directories``."""
    from supportless.framework.atomic import atomic_write_bytes, atomic_write_text

    paths = find_runs(directories)
    if not paths:
        raise ConfigError(
            f"no runs found under {', '.join(str(d) for d in directories)}",
            "give the output folder of a run (outputs/DATE/TIME) or of a sweep (multirun/DATE/TIME)",
        )
    out_dir = Path(out) if out is not None else (Path(directories[0]) if len(directories) == 1 else Path("report"))
    _check_writable(out_dir)
    rows = [load_run(p) for p in paths]
    base = Path(os.path.commonpath([str(p) for p in paths])) if len(paths) > 1 else paths[0].parent
    header, body = table(rows, base)
    compact_header, compact_body = table(rows, base, swept_keys(rows))
    groups = summarise(rows)
    failed = [r for r in rows if not r.ok]

    # CSV: every column, plain numbers (empty for unknown).
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(header)
    for values in body:
        writer.writerow(["" if isinstance(v, float) and math.isnan(v) else v for v in values])
    written = {"csv": out_dir / "report.csv"}
    atomic_write_text(written["csv"], buffer.getvalue())

    plots = {
        "convergence": ("Convergence per optimizer", plot_convergence(rows)),
        "pareto": ("Support reduction against distortion (Pareto view)", plot_pareto(rows, groups)),
        "meshes": ("Support reduction per mesh", plot_mesh_bars(rows)),
    }
    for key, (_, png) in plots.items():
        if png is not None:
            written[key] = out_dir / f"report_{key}.png"
            atomic_write_bytes(written[key], png)
    gallery = _gallery(rows)
    summary_header, summary_body = _summary_table(groups)
    def known(i: int) -> bool:  # a column with no value in any run (e.g. no slicer) is left out
        return any(not (isinstance(v[i], float) and math.isnan(v[i])) and v[i] != "" for v in compact_body)

    compact = [
        i for i, h in enumerate(compact_header)
        if not h.startswith("risky") and h != "objective_before" and (known(i) or h in ("run", "status"))
    ]
    compact_header = [compact_header[i] for i in compact]
    compact_body = [[v[i] for i in compact] for v in compact_body]
    title = f"supportless report: {len(rows)} runs, {len(failed)} failed"

    # Markdown
    md = [f"# {title}", "", "Folders: " + ", ".join(f"`{d}`" for d in directories), ""]
    md += ["## Groups (mean ± standard deviation over seeds)", "", _markdown_table(summary_header, summary_body), ""]
    modes = _modes_table(rows)
    if modes is not None:
        md += ["## Rest, orientation and deformation side by side", "", MODES_CAPTION, "", _markdown_table(*modes), ""]
    if failed:
        md += ["## Failed runs", ""] + [f"- `{_relative(r.path, base)}` ({r.status}): {r.error}" for r in failed] + [""]
    md += ["## Runs", "", _markdown_table(compact_header, compact_body), "", "All columns: `report.csv`.", ""]
    for key, (caption, png) in plots.items():
        if png is not None:
            md += [f"## {caption}", "", f"![{caption}](report_{key}.png)", ""]
    if gallery:
        md += ["## Best run per mesh", ""]
        for caption, before, after in gallery:
            md += [f"**{caption}**", "", f"![before]({_relative(before, out_dir)}) ![after]({_relative(after, out_dir)})", ""]
    written["md"] = out_dir / "report.md"
    atomic_write_text(written["md"], "\n".join(md))

    # HTML: self-contained
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        "<p>Folders: " + ", ".join(f"<code>{html.escape(str(d))}</code>" for d in directories) + "</p>",
        "<h2>Groups (mean ± standard deviation over seeds)</h2>",
        _html_table(summary_header, summary_body),
    ]
    if modes is not None:
        parts += ["<h2>Rest, orientation and deformation side by side</h2>", f"<p>{html.escape(MODES_CAPTION)}</p>", _html_table(*modes)]
    if failed:
        parts.append("<h2>Failed runs</h2><ul>")
        parts += [
            f"<li><code>{html.escape(_relative(r.path, base))}</code> ({html.escape(r.status)}): "
            f"<span class=\"error\">{html.escape(str(r.error))}</span></li>"
            for r in failed
        ]
        parts.append("</ul>")
    parts += ["<h2>Runs</h2>", '<div class="wide">', _html_table(compact_header, compact_body, status_column=1), "</div>"]
    for key, (caption, png) in plots.items():
        if png is not None:
            parts += [f"<h2>{html.escape(caption)}</h2>", f'<img alt="{html.escape(caption)}" src="{_data_uri(png)}">']
    if gallery:
        parts.append("<h2>Best run per mesh</h2>")
        for caption, before, after in gallery:
            parts.append(f"<h3>{html.escape(caption)}</h3>")
            for name, image in (("before", before), ("after", after)):
                if image.is_file():
                    parts.append(f'<img alt="{name}: {html.escape(caption)}" src="{_data_uri(image.read_bytes())}">')
    parts.append("</body></html>")
    written["html"] = out_dir / "report.html"
    atomic_write_text(written["html"], "\n".join(parts))
    return Report(written, rows)


def main(argv: Sequence[str] | None = None) -> int:
    """``supportless report DIR [DIR ...] [--out DIR]``."""
    parser = argparse.ArgumentParser(prog="supportless report", description="Compare runs and sweeps.")
    parser.add_argument("dirs", nargs="+", metavar="DIR", help="run or sweep output folders")
    parser.add_argument("--out", metavar="DIR", help="where to write (default: the one DIR given, else ./report)")
    args = parser.parse_args(argv)
    report = write_report(args.dirs, args.out)
    files = report.files
    print(f"report of {len(report.rows)} runs ({len(report.failed)} failed): {files['md']}, {files['html']}, {files['csv']}")
    return 0
