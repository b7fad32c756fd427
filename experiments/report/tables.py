"""The report's tables as (header, rows) of plain values: per run, per group of seeds, and modes side by side."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from supportless.experiments.outputs import AFTER_PNG, BEFORE_PNG
from supportless.experiments.schema import Mode

from .load import RunRow

__all__ = [
    "METRIC_COLUMNS",
    "SUMMARY_COLUMNS",
    "SUMMARY_SOURCES",
    "SUMMARY_HEADINGS",
    "MODES_CAPTION",
    "table",
    "compact_table",
    "gallery",
    "swept_keys",
    "Group",
    "summarise",
    "leading_column",
    "summary_columns",
    "summary_table",
    "modes_table",
    "fmt",
    "percent",
    "relative",
]

#: (column, result path, description) of the metric columns, in order.
METRIC_COLUMNS = (
    ("support_before", ("metrics", "before", "support_volume"), "column-cast support volume of the rest shape"),
    ("support_after", ("metrics", "after", "support_volume"), "column-cast support volume of the result"),
    ("support_reduction", ("metrics", "after", "support_reduction"), "1 - after / before, column-cast"),
    ("risky_area_before", ("metrics", "before", "risky_area"), "risky area, rest"),
    ("risky_area_after", ("metrics", "after", "risky_area"), "risky area, result"),
    ("hausdorff_rel", ("metrics", "after", "hausdorff_rel"), "Hausdorff distance after rigid alignment / diagonal"),
    ("strain_p50", ("metrics", "after", "strain_p50"), "median surface edge strain |l'/l - 1|, area-weighted"),
    ("strain_p90", ("metrics", "after", "strain_p90"), "90th percentile of the surface edge strain, area-weighted"),
    ("strain_p99", ("metrics", "after", "strain_p99"), "99th percentile of the surface edge strain, area-weighted"),
    ("strain_max", ("metrics", "after", "strain_max"), "largest surface edge strain"),
    ("volume_change_rel", ("metrics", "after", "volume_change_rel"), "relative volume change"),
    ("inverted_elements", ("metrics", "after", "inverted_elements"), "inverted volume elements"),
    ("self_intersection", ("metrics", "after", "self_intersection_volume"), "self-intersection volume"),
    ("slicer_support_before", ("slicer", "before", "slicer_support_mm"), "PrusaSlicer support filament (mm), rest"),
    ("slicer_support_after", ("slicer", "after", "slicer_support_mm"), "PrusaSlicer support filament (mm), result"),
    ("slicer_support_reduction", ("slicer", "after", "slicer_support_reduction"), "1 - after / before, slicer"),
    ("slicer_support_before_min", ("slicer", "before", "slicer_support_min_mm"), "least support of one turn (mm), rest"),
    ("slicer_support_before_max", ("slicer", "before", "slicer_support_max_mm"), "most support of one turn (mm), rest"),
    ("slicer_support_after_min", ("slicer", "after", "slicer_support_min_mm"), "least support of one turn (mm), result"),
    ("slicer_support_after_max", ("slicer", "after", "slicer_support_max_mm"), "most support of one turn (mm), result"),
    ("slicer_support_before_g", ("slicer", "before", "slicer_support_g"), "PrusaSlicer support filament (g), rest"),
    ("slicer_support_after_g", ("slicer", "after", "slicer_support_g"), "PrusaSlicer support filament (g), result"),
    ("slicer_support_reduction_noise", ("slicer", "after", "slicer_support_reduction_noise"),
     "the judge's noise allowance / rest support (half of both spreads over the turns)"),
    ("limit_hausdorff", ("limits", "values", "hausdorff", "value"), "aligned deviation bound / diagonal, as the limit measures it"),
    ("limit_volume", ("limits", "values", "volume", "value"), "|volume change| as the limit measures it"),
    ("limit_stretch", ("limits", "values", "stretch", "value"), "largest edge strain of the volume mesh"),
    ("limit_strain", ("limits", "values", "strain", "value"), "the strain limit's quantile of the surface edge strain, as it measures it"),
    ("step_back", ("limits", "step_back"), "scale t of the optimizer's point kept (1: as found)"),
)
#: Every column the summary can show, in its default order (:func:`summary_columns` puts the leading one first).
SUMMARY_COLUMNS = ("objective", "slicer_support_reduction", "support_reduction", "hausdorff_rel", "volume_change_rel", "seconds")
#: Where each summary column is read in result.json.
SUMMARY_SOURCES = {
    "objective": ("objective", "after"),
    "slicer_support_reduction": ("slicer", "after", "slicer_support_reduction"),
    "support_reduction": ("metrics", "after", "support_reduction"),
    "hausdorff_rel": ("metrics", "after", "hausdorff_rel"),
    "volume_change_rel": ("metrics", "after", "volume_change_rel"),
    "seconds": ("seconds",),
}
SUMMARY_HEADINGS = {
    "objective": "objective",
    "slicer_support_reduction": "support reduction (slicer)",
    "support_reduction": "support reduction (column-cast)",
    "hausdorff_rel": "distortion (Hausdorff)",
    "volume_change_rel": "volume change",
    "seconds": "seconds",
}
PERCENT_COLUMNS = ("slicer_support_reduction", "support_reduction", "hausdorff_rel", "volume_change_rel")
MODES_CAPTION = (
    "Support volume by column casting (medians over runs; the change against the rest shape in brackets), "
    "PrusaSlicer's support filament where measured, and the distortion after rigid alignment."
)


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
    # bounded: which distortion the result was held to and where it came out (result.json limits.bounded).
    header += [f"term_{t}" for t in terms] + [c[0] for c in METRIC_COLUMNS] + ["bounded", "evaluations", "seconds", "error"]
    out = []
    for row in rows:
        values: list[Any] = [relative(row.path, base), row.status, *[row.overrides.get(k, "") for k in keys]]
        values += [row.mesh, row.optimizer, row.energy, row.seed]
        values += [row.number("objective", "before"), row.number("objective", "after")]
        values += [row.number("terms", "after", t) for t in terms]
        values += [row.number(*c[1]) for c in METRIC_COLUMNS]
        values += [row.get("limits", "bounded") or "", row.number("evaluations"), row.number("seconds"), row.error or ""]
        out.append(values)
    return header, out


def relative(path: Path, base: Path) -> str:
    try:
        return str(path.resolve().relative_to(base.resolve())) or "."
    except ValueError:
        return str(path)


def group_label(row: RunRow, keys: Sequence[str], ignored: Sequence[str] = ("seed",)) -> str:
    """Runs differing only in the ``ignored`` keys (the seed) share a label: the other swept
    overrides, or (nothing else swept) the mesh, unless ignored, the optimizer and energy."""
    parts = [f"{k}={row.overrides[k]}" for k in keys if k not in ignored and k in row.overrides]
    if not parts:
        parts = ([] if "mesh" in ignored else [row.mesh]) + [row.optimizer, row.energy]
    return ", ".join(parts)


@dataclass
class Group:
    label: str
    rows: list[RunRow]

    @property
    def ok_rows(self) -> list[RunRow]:
        return [r for r in self.rows if r.ok]

    def values(self, column: str) -> np.ndarray:
        """A summary column's finite values over the group's finished runs."""
        data = np.array([r.number(*SUMMARY_SOURCES[column]) for r in self.ok_rows], float)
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


def fmt(value: Any) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "–"
        if value == int(value) and abs(value) < 1e9:
            return str(int(value))
        return f"{value:.4g}"
    return str(value)


def percent(value: float) -> str:
    return "–" if not math.isfinite(value) else f"{100 * value:.1f}%"


def leading_column(rows: Sequence[RunRow]) -> str:
    """The outcome the report leads with (summary, comparison, plots): the slicer's support
    reduction when every finished run has it (a slicer judged them), else the column-cast
    proxy's. One source for the whole report, so that no table mixes the two."""
    slicer = SUMMARY_SOURCES["slicer_support_reduction"]
    ok = [r for r in rows if r.ok]
    if ok and all(math.isfinite(r.number(*slicer)) for r in ok):
        return "slicer_support_reduction"
    return "support_reduction"


def summary_columns(rows: Sequence[RunRow]) -> list[str]:
    """The summary's columns: the leading outcome first, then the other support figure
    (left out when no run has it: a column of dashes says nothing), the distortion, the
    objective and the time."""
    leading = leading_column(rows)
    other = "support_reduction" if leading == "slicer_support_reduction" else "slicer_support_reduction"
    measured = any(math.isfinite(r.number(*SUMMARY_SOURCES[other])) for r in rows if r.ok)
    return [leading, *([other] if measured else []), "hausdorff_rel", "volume_change_rel", "objective", "seconds"]


def summary_table(groups: Sequence[Group], columns: Sequence[str] = SUMMARY_COLUMNS) -> tuple[list[str], list[list[str]]]:
    """One line per group: runs, failures and each column's mean ± sample standard deviation."""
    header = ["group", "runs", "failed"] + [SUMMARY_HEADINGS[c] for c in columns]
    body = []
    for g in groups:
        cells = [g.label, str(len(g.ok_rows)), str(len(g.rows) - len(g.ok_rows))]
        for column in columns:
            mean, spread, n = g.stats(column)
            as_percent = column in PERCENT_COLUMNS
            show = percent if as_percent else (lambda v: fmt(float(v)))
            cells.append("–" if n == 0 else show(mean) + ("" if not math.isfinite(spread) else f" ± {show(spread)}"))
        body.append(cells)
    return header, body


#: Each mode (named once, by :class:`experiments.schema.Mode`) and its column heading, in column order.
MODES = ((Mode.orient.value, "orientation only"), (Mode.deform.value, "deformation only"), (Mode.orient_deform.value, "orient and deform"))


def modes_table(rows: Sequence[RunRow]) -> tuple[list[str], list[list[str]]] | None:
    """Rest against each mode, side by side per mesh (medians over the
    successful runs of each mode): support by column casting and, where
    measured, by the slicer, with the distortion. None with a single mode."""
    ok = [r for r in rows if r.ok]
    present = [m for m, _ in MODES if any(r.mode == m for r in ok)]
    if len(present) < 2 and present != [Mode.orient.value] and present != [Mode.orient_deform.value]:
        return None

    def median(values: list[float]) -> float:
        finite = [v for v in values if math.isfinite(v)]
        return float(np.median(finite)) if finite else math.nan

    def cell(runs: list[RunRow], stage: str) -> str:
        if not runs:
            return "–"
        column = median([r.number("metrics", stage, "support_volume") for r in runs])
        text = fmt(column)
        if stage == "after":
            text += f" ({percent(-median([r.number('metrics', 'after', 'support_reduction') for r in runs]))})"
        slicer = median([r.number("slicer", stage, "slicer_support_mm") for r in runs])
        if math.isfinite(slicer):
            text += f"; slicer {fmt(slicer)} mm"
            if stage == "after":
                text += f" ({percent(-median([r.number('slicer', 'after', 'slicer_support_reduction') for r in runs]))})"
        if stage == "after":
            text += f"; Hausdorff {percent(median([r.number('metrics', 'after', 'hausdorff_rel') for r in runs]))}"
        return text

    header = ["mesh", "rest"] + [label for _, label in MODES]
    body = []
    for mesh in sorted({r.mesh for r in ok}):
        mine = [r for r in ok if r.mesh == mesh]
        body.append([mesh, cell(mine, "before")] + [cell([r for r in mine if r.mode == m], "after") for m, _ in MODES])
    return header, body


def compact_table(rows: Sequence[RunRow], base: Path) -> tuple[list[str], list[list[Any]]]:
    """The per-run table the Markdown and HTML pages show: the swept overrides only, without
    the risky areas and the rest objective, and without columns no run has a value for (e.g.
    no slicer); the CSV keeps every column (:func:`table`)."""
    header, body = table(rows, base, swept_keys(rows))

    def known(i: int) -> bool:
        return any(not (isinstance(v[i], float) and math.isnan(v[i])) and v[i] != "" for v in body)

    keep = [
        i for i, h in enumerate(header)
        if not h.startswith("risky") and h != "objective_before" and (known(i) or h in ("run", "status"))
    ]
    return [header[i] for i in keep], [[v[i] for i in keep] for v in body]


def gallery(rows: Sequence[RunRow]) -> list[tuple[str, Path, Path]]:
    """The best finished run of each mesh (most support reduction): (caption, before.png, after.png)."""
    picks = []
    for mesh in dict.fromkeys(r.mesh for r in rows):
        candidates = [r for r in rows if r.mesh == mesh and r.ok and (r.path / AFTER_PNG).is_file()]
        if not candidates:
            continue
        best = max(candidates, key=lambda r: np.nan_to_num(r.number("metrics", "after", "support_reduction"), nan=-math.inf))
        picks.append((f"{mesh}: {best.optimizer}, {best.energy}, seed {best.seed}", best.path / BEFORE_PNG, best.path / AFTER_PNG))
    return picks


PLACEMENTS_CAPTION = (
    "orient_deform's joint search: each placement a run deformed from (the part as given and the best distinct turns), "
    "its slicer support alone and after its deformation in mm (the mean over the judge's turns; '(1 turn)': only its first "
    "turn was sliced, it did not reach the finalists), and the one the run returned (*)."
)


def placements_table(rows: Sequence[RunRow], base: Path) -> tuple[list[str], list[list[str]]] | None:
    """One line per placement of every run that searched several (result.json's ``placements``); None when none did."""
    header = ["run", "mesh", "placement", "turn", "proxy", "support alone mm", "after deformation mm", "evaluations", "returned"]
    body: list[list[str]] = []
    for row in rows:
        placements = row.get("placements")
        if not isinstance(placements, list) or not placements:
            continue
        chosen = row.get("orientation", "turn")

        def support(figure: Any) -> str:
            if not isinstance(figure, dict) or figure.get("slicer_support_mm") is None:
                return ""
            value = f"{float(figure['slicer_support_mm']):.0f}"
            return value if figure.get("turns_sliced") != 1 else f"{value} (1 turn)"

        for p in placements:
            body.append([
                relative(row.path, base), row.mesh, str(p.get("label", "")), str(p.get("turn", "")), fmt(p.get("energy")),
                support(p.get("alone")), support(p.get("deformed")), fmt(p.get("evaluations")),
                "*" if p.get("turn") == chosen else "",
            ])
    return (header, body) if body else None
