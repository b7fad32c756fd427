"""The outcome benchmark's tables: rows, reductions, the validity rules, the results, goals and trade-off tables."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Sequence

import numpy as np

from supportless.experiments.schema import Mode

REST = "rest"
#: The table's modes: the rest shape, then the app's modes (one spelling, experiments.schema.Mode).
MODES = (REST, Mode.orient.value, Mode.deform.value, Mode.orient_deform.value)
ORIENT, ORIENT_DEFORM = Mode.orient.value, Mode.orient_deform.value
OPTIMISING = (Mode.deform.value, ORIENT_DEFORM)


@dataclass
class Row:
    """One mesh x mode x settings measurement."""

    mesh: str
    dim: int
    mode: str
    settings: str
    metrics: dict[str, float]
    slicer: dict[str, Any] | None
    rest_slicer: dict[str, Any] | None
    seconds: float
    evaluations: int
    extra: dict[str, Any] = field(default_factory=dict)


def _reduction(value: float, reference: float) -> float:
    return 1.0 - value / reference if reference and reference > 0 and math.isfinite(value) else math.nan


def slicer_reduction(row: Row) -> float:
    if not row.slicer or not row.rest_slicer:
        return math.nan
    return _reduction(row.slicer["support_mm"], row.rest_slicer["support_mm"])


def column_reduction(row: Row) -> float:
    return _reduction(row.metrics["support_volume"], row.metrics["rest_support_volume"])


# The default limits (framework.problems.limits.Limits), read by the independent outcome metrics.
HAUSDORFF_LIMIT = 0.05
VOLUME_LIMIT = 0.01
STRETCH_LIMIT = 0.10
INTERSECTION_LIMIT = 0.0
"""Allowed self-intersection volume relative to the rest volume: none at all
(the registered energy's ray grid must find no doubly covered length)."""


NOTHING_TO_REDUCE = 1e-3
"""A mesh whose rest shape needs less column-cast support than this fraction of
its own volume has nothing to reduce: its reductions are percentages of almost
nothing and it is left out of the medians (and said so)."""


def needs_support(row: Row) -> bool:
    return row.metrics["rest_support_volume"] > NOTHING_TO_REDUCE * abs(row.metrics["rest_volume"])


def valid(row: Row) -> bool:
    """Within the default limits by the outcome metrics: Hausdorff <= 5 % of the diagonal,
    |volume change| <= 1 %, edge strain <= 10 % (where measured), no self-intersection."""
    m = row.metrics
    stretch = m.get("stretch", 0.0)
    return (
        m["hausdorff_rel"] <= HAUSDORFF_LIMIT
        and abs(m.get("volume_change_rel", 0.0)) <= VOLUME_LIMIT
        and (not math.isfinite(stretch) or stretch <= STRETCH_LIMIT + 1e-9)
        and m["self_intersection_rel"] <= INTERSECTION_LIMIT
    )


def progress_line(r: Row) -> str:
    """One row as the benchmark prints it while it runs."""
    # Changes against the rest shape, as in the tables: negative is less support.
    s = f"{-slicer_reduction(r) + 0.0:+.1%}" if r.slicer else "n/a"
    return (
        f"{r.mesh:12s} {r.mode:14s} column {-column_reduction(r) + 0.0:+7.1%}  slicer {s:>7s}  "
        f"hausdorff {r.metrics['hausdorff_rel']:.2%}  overlap {r.metrics['self_intersection_rel']:.2e}  "
        f"{r.seconds:6.1f} s  {r.settings}"
    )


def _pct(v: float) -> str:
    if not math.isfinite(v):
        return ""
    text = f"{100 * v:+.1f} %"
    return "0 %" if text in ("+0.0 %", "-0.0 %") else text


def _num(v: float) -> str:
    if v is None or not math.isfinite(v):
        return ""
    if v == 0:
        return "0"
    if abs(v) >= 1000:
        return f"{v:,.0f}"
    return f"{v:.4g}"


def results_table(rows: Sequence[Row]) -> str:
    header = [
        "mesh", "mode", "column support", "change", "slicer support mm (cm3)", "change",
        "Hausdorff / diag", "volume change", "stretch", "self-intersection (vol. fraction)", "inverted", "within the limits", "seconds",
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        m = r.metrics
        if r.slicer and r.slicer.get("message") is None:
            slicer = f"{_num(r.slicer['support_mm'])} ({r.slicer['support_cm3']:.2f})"
        elif r.slicer:
            slicer = "failed: " + str(r.slicer["message"])[:40]
        else:
            slicer = ""
        # A rest shape that needs no support has nothing to reduce: percentages of it mean nothing.
        column_change = _pct(-column_reduction(r)) if needs_support(r) else "(none at rest)"
        slicer_change = _pct(-slicer_reduction(r)) if needs_support(r) else ""
        lines.append(
            "| " + " | ".join([
                r.mesh, r.mode, _num(m["support_volume"]), column_change, slicer,
                slicer_change, f"{100 * m['hausdorff_rel']:.2f} %", f"{100 * m.get('volume_change_rel', math.nan):+.2f} %",
                f"{100 * m.get('stretch', math.nan):.1f} %", _num(m["self_intersection_rel"]), _num(m["inverted_elements"]),
                "yes" if valid(r) else "**no**", f"{r.seconds:.1f}",
            ]) + " |"
        )
    return "\n".join(lines)


def _median(values: list[float]) -> float:
    values = [v for v in values if math.isfinite(v)]
    return float(np.median(values)) if values else math.nan


def goal_summary(rows: Sequence[Row]) -> tuple[str, dict[str, Any]]:
    """Medians per mode and whether each outcome goal (issue 15, :func:`_issue15_goals`) holds.

    Slicer medians are over the 3D meshes; a result that breaks a side
    condition (Hausdorff > 5 %, self-intersection) counts as 0 % reduction in
    the "valid" median: a user would print the rest shape instead.
    """
    lines = [
        "| mode | meshes (3D + 2D) | median slicer change (3D) | median slicer change, invalid results as 0 | "
        "median column change (3D) | median column change (2D) | valid results |",
        "|---|---|---|---|---|---|---|",
    ]
    summary: dict[str, Any] = {}
    for mode in MODES[1:]:  # every mode but the rest shape
        chosen = [r for r in rows if r.mode == mode and needs_support(r)]
        if not chosen:
            continue
        three = [r for r in chosen if r.dim == 3]
        two = [r for r in chosen if r.dim == 2]
        raw = _median([slicer_reduction(r) for r in three])
        # Over the meshes the slicer measured, valid or not; an invalid result counts as no change.
        measured = [r for r in three if r.slicer and math.isfinite(slicer_reduction(r))]
        constrained = _median([slicer_reduction(r) if valid(r) else 0.0 for r in measured])
        col3 = _median([column_reduction(r) for r in three])
        col2 = _median([column_reduction(r) for r in two])
        ok = sum(valid(r) for r in chosen)
        summary[mode] = {"slicer": raw, "slicer_valid": constrained, "column3d": col3, "column2d": col2, "valid": ok, "n": len(chosen)}
        lines.append(
            f"| {mode} | {len(chosen)} | {_pct(-raw)} | {_pct(-constrained)} | {_pct(-col3)} | {_pct(-col2)} | {ok} / {len(chosen)} |"
        )
    goals = []
    skipped = sorted({r.mesh for r in rows if not needs_support(r)})
    if skipped:
        goals.append(
            f"- Left out of the medians, as their rest shape needs (almost) no support "
            f"(column support < {NOTHING_TO_REDUCE:g} x volume): {', '.join(skipped)}."
        )
    goals += _issue15_goals(rows, summary)
    return "\n".join(lines + [""] + goals), summary


#: Issue 15's outcome goals, all judged by the slicer within the default limits.
DEFORM_GOAL = 0.35  # deform alone: median slicer reduction over the 3D meshes
BUNNY_GOAL = 0.45  # deform alone, the bunny
LEFT_GOAL = 0.40  # orient then deform: median share of what the best orientation leaves that is removed
LEFT_MIN = 0.05  # ... over the meshes whose best orientation leaves at least this share of the rest's support


def _slicer_mm(row: Row | None) -> float:
    return float(row.slicer["support_mm"]) if row is not None and row.slicer and row.slicer.get("support_mm") is not None else math.nan


def _issue15_goals(rows: Sequence[Row], summary: dict[str, Any]) -> list[str]:
    """The three outcome goals of issue 15, on the 3D meshes the slicer measured.

    1. deform alone: median slicer reduction >= 35 % (a result outside the
       default limits counts as 0 %), the bunny >= 45 %;
    2. orient then deform removes >= 40 % of the support the best orientation
       leaves: per mesh, (S_orient - S_orient_deform) / S_orient (0 when outside
       the limits), median over the meshes whose orientation leaves >= 5 % of
       the rest's support;
    3. orientation alone is never worse than the rest shape.
    """
    goals: list[str] = []
    three = [r for r in rows if r.dim == 3 and r.slicer and math.isfinite(slicer_reduction(r))]
    by = {(r.mesh, r.mode): r for r in three}
    deform = [r for r in three if r.mode == Mode.deform.value and needs_support(r)]
    if not deform:
        goals.append("- Goal 1 (deform alone): not measured (no slicer results).")
    else:
        median = _median([slicer_reduction(r) if valid(r) else 0.0 for r in deform])
        holds = median >= DEFORM_GOAL
        line = (
            f"- Goal 1 (deform alone, median slicer reduction >= {100 * DEFORM_GOAL:.0f} % within the default limits): "
            f"{100 * median:.1f} % over {len(deform)} meshes -> **{'holds' if holds else 'NOT reached'}**"
        )
        bunny = by.get(("bunny", Mode.deform.value))
        if bunny is not None:
            value = slicer_reduction(bunny) if valid(bunny) else 0.0
            summary["goal1 bunny"] = value >= BUNNY_GOAL
            line += f"; the bunny {100 * value:.1f} % (goal {100 * BUNNY_GOAL:.0f} %) -> **{'holds' if value >= BUNNY_GOAL else 'NOT reached'}**"
        goals.append(line + ".")
        summary["goal1"] = holds
    removed: dict[str, float] = {}
    for r in three:
        if r.mode != ORIENT_DEFORM:
            continue
        oriented, rest = by.get((r.mesh, ORIENT)), by.get((r.mesh, REST))
        left, start = _slicer_mm(oriented), _slicer_mm(rest)
        if not (math.isfinite(left) and math.isfinite(start) and start > 0) or left < LEFT_MIN * start:
            continue
        removed[r.mesh] = (1.0 - _slicer_mm(r) / left) if valid(r) else 0.0
    if removed:
        median = _median(list(removed.values()))
        holds = median >= LEFT_GOAL
        listed = ", ".join(f"{mesh} {100 * v:.1f} %" for mesh, v in removed.items())
        goals.append(
            f"- Goal 2 (orient then deform removes >= {100 * LEFT_GOAL:.0f} % of what the best orientation leaves, over the "
            f"meshes where it leaves >= {100 * LEFT_MIN:.0f} % of the rest's support): median {100 * median:.1f} % ({listed}) "
            f"-> **{'holds' if holds else 'NOT reached'}**."
        )
        summary["goal2"] = holds
    elif any(r.mode == ORIENT_DEFORM for r in three):
        goals.append(f"- Goal 2: no mesh where the best orientation leaves >= {100 * LEFT_MIN:.0f} % of the rest's support.")
    worse = []
    oriented_rows = [r for r in three if r.mode == ORIENT]
    for r in oriented_rows:
        start = _slicer_mm(by.get((r.mesh, REST)))
        if math.isfinite(start) and _slicer_mm(r) > start * (1.0 + 1e-6):
            worse.append(f"{r.mesh} {100 * (_slicer_mm(r) / start - 1.0):+.1f} %")
    if oriented_rows:
        summary["goal3"] = not worse
        goals.append(
            f"- Goal 3 (orientation alone never worse than the rest shape): "
            + (f"**holds** on all {len(oriented_rows)} meshes." if not worse else f"**NOT reached**: {', '.join(worse)}.")
        )
    return goals


def judge_check_table(rows: Sequence[Row]) -> str:
    """The app's judge against the table's own re-measurement (issue 22's goals).

    For every row the judge decided by the slicer: the reduction it reported
    (its S turns) with its noise allowance, the same shapes' reduction by the
    table's slicer figures (``--measure-turns``, e.g. 8), whether the two agree
    within the allowance, and whether the returned shape is no worse than the
    judge's reference and than the rest shape as given by the re-measurement.
    Empty when no row carries the judge's figures.
    """
    checked = [r for r in rows if "judge_reduction" in r.extra and r.slicer and r.extra.get("reference_slicer")]
    # "No worse" up to 0.1 %: a kept rest shape is written as the rest pose skinned at x = 0,
    # whose last bits differ from the mesh's, and PrusaSlicer's figure moves by ~1e-4 % with them.
    same = -1e-3
    if not checked:
        return ""
    lines = [
        "| mesh | mode | judge's pick | judge: reduction +- noise (turns) | re-measured (turns) | agrees | "
        "no worse than its reference | no worse than the rest |",
        "|---|---|---|---|---|---|---|---|",
    ]
    agree = within_spreads = worse_ref = worse_rest = 0
    for r in checked:
        said, noise = r.extra["judge_reduction"], r.extra["judge_noise"]
        reference = r.extra["reference_slicer"]
        again = _reduction(r.slicer["support_mm"], reference["support_mm"])
        against_rest = slicer_reduction(r)
        ok = math.isfinite(again) and abs(again - said) <= noise + 1e-12
        agree += ok
        within_spreads += math.isfinite(again) and abs(again - said) <= 2.0 * noise + 1e-12
        worse_ref += not (again >= same)
        worse_rest += not (against_rest >= same)
        turns = len(r.slicer.get("turns_deg") or ()) or "?"
        pick = "the reference" if r.extra.get("judge_kept") else str(r.extra.get("picked", "a found one"))
        lines.append(
            f"| {r.mesh} | {r.mode} | {pick} | {_pct(-said)} +- {100 * noise:.1f} % ({r.extra['judge_turns']}) | "
            f"{_pct(-again)} ({turns}) | {'yes' if ok else 'no'} | {'yes' if again >= same else 'no'} | "
            f"{'yes' if against_rest >= same else 'no'} ({_pct(-against_rest)}) |"
        )
    n = len(checked)
    lines += [
        "",
        f"- Agrees within the judge's noise: {agree} / {n} (within twice it, the sum of both spreads: {within_spreads} / {n}); "
        f"worse than its reference by the re-measurement: "
        f"{worse_ref} / {n}; worse than the rest shape as given: {worse_rest} / {n}.",
        "- The reference is the rest shape, or in orient_deform the oriented shape (the deformation judge's own reference);"
        " \"agrees\": |re-measured - reported| <= the reported noise (half of both spreads over the judge's turns);"
        " \"no worse\": the re-measured reduction >= -0.1 % (a kept shape is rewritten from the rest pose, which moves the slicer's figure by ~1e-4 %).",
    ]
    return "\n".join(lines)


def pareto_table(rows: Sequence[Row], mesh: str) -> str:
    """Support reduction against Hausdorff for every settings of one mesh's optimising modes."""
    chosen = sorted((r for r in rows if r.mesh == mesh and r.mode in OPTIMISING), key=lambda r: r.metrics["hausdorff_rel"])
    lines = [
        "| mode | settings | slicer change | column change | Hausdorff / diag | self-intersection | Pareto |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in chosen:
        dominated = any(
            o is not r and o.mode == r.mode and o.metrics["hausdorff_rel"] <= r.metrics["hausdorff_rel"]
            and slicer_reduction(o) > slicer_reduction(r)
            for o in chosen
        )
        lines.append(
            f"| {r.mode} | {r.settings} | {_pct(-slicer_reduction(r))} | {_pct(-column_reduction(r))} | "
            f"{100 * r.metrics['hausdorff_rel']:.2f} % | {_num(r.metrics['self_intersection_rel'])} | {'' if dominated else 'yes'} |"
        )
    return "\n".join(lines)


def to_json(rows: Sequence[Row]) -> list[dict]:
    return [asdict(r) for r in rows]


def from_json(data: list[dict]) -> list[Row]:
    return [Row(**d) for d in data]
