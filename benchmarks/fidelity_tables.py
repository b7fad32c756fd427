"""The fidelity benchmark's statistics and tables: rank agreement, top-1 regret and calibrated error per mesh.

Rows are dicts (one shape each) with ``mesh``, ``source``, ``slicer_mm`` and one
value per proxy (:data:`PROXIES`); see :mod:`benchmarks.bench_fidelity`.
"""

from __future__ import annotations

import math

import numpy as np

PROXIES = (
    "overhang/count", "overhang/area", "overhang/prism", "overhang/smooth", "overhang/prism-m10",
    "column-cast", "support", "support/no-bridges", "reference",
)
#: Proxies that estimate a volume in mm^3 (calibrated to filament mm).
CALIBRATED = ("support", "support/no-bridges", "reference")
#: The default energy's support term (framework.problems.pipeline.DEFAULT_TERMS) and the layer model.
HEADLINE = ("overhang/prism-m10", "column-cast", "support", "support/no-bridges", "reference")
#: The issue's goals.
GOAL_RHO, GOAL_REGRET, GOAL_ERROR = 0.9, 0.05, 0.10


def optimizer_rows(rows: list[dict]) -> list[dict]:
    """The shapes PSO runs proposed (sources ``pso-*``)."""
    return [r for r in rows if str(r.get("source", "")).startswith("pso-")]


def calibration(rows: list[dict], proxy: str) -> float:
    """The one global factor: median over every shape of slicer mm / model mm^3."""
    ratios = [r["slicer_mm"] / r[proxy] for r in rows if proxy in r and r[proxy] > 0 and np.isfinite(r["slicer_mm"])]
    return float(np.median(ratios)) if ratios else math.nan


def proxy_statistics(value: np.ndarray, slicer: np.ndarray, factor: float = math.nan) -> dict[str, float]:
    """Spearman rho, Kendall tau, top-1 regret and (with a calibration ``factor``) the median
    |error| of one proxy against the slicer over the shapes where the slicer measured."""
    from scipy.stats import kendalltau, spearmanr

    value, slicer = np.asarray(value, float), np.asarray(slicer, float)
    ok = np.isfinite(slicer) & np.isfinite(value)
    value, s = value[ok], slicer[ok]
    stats: dict[str, float] = {"n": int(ok.sum())}
    if len(s) >= 3 and np.ptp(value) > 0 and np.ptp(s) > 0:
        stats["rho"] = float(spearmanr(value, s).statistic)
        stats["tau"] = float(kendalltau(value, s).statistic)
    else:
        stats["rho"] = stats["tau"] = math.nan
    if len(s):
        pick, best = float(s[int(np.argmin(value))]), float(s.min())
        stats["regret"] = (pick - best) / best if best > 0 else (0.0 if pick == best else math.inf)
    else:
        stats["regret"] = math.nan
    if np.isfinite(factor) and len(s):
        error = np.abs(factor * value - s) / np.where(s > 0, s, np.nan)
        stats["median_error"] = float(np.nanmedian(error)) if np.isfinite(error).any() else math.nan
    return stats


def mesh_statistics(rows: list[dict], factors: dict[str, float]) -> dict[str, dict[str, float]]:
    """Per proxy present in the rows: :func:`proxy_statistics`."""
    slicer = np.array([r["slicer_mm"] for r in rows], float)
    return {
        proxy: proxy_statistics(np.array([r[proxy] for r in rows], float), slicer, factors.get(proxy, math.nan))
        for proxy in PROXIES
        if rows and all(proxy in r for r in rows)
    }


def _fmt(v, pct: bool = False) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return f"{100 * v:.0f} %" if pct else f"{v:.2f}"


def _full_table(per_mesh: dict[str, dict], counts: dict[str, int]) -> list[str]:
    meshes = list(per_mesh)
    header = ["proxy"] + [f"{m} (n={counts[m]})" for m in meshes]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for proxy in PROXIES:
        if not any(proxy in per_mesh[m] for m in meshes):
            continue
        cells = [proxy]
        for m in meshes:
            st = per_mesh[m].get(proxy)
            if st is None:
                cells.append("-")
                continue
            cell = f"{_fmt(st['rho'])} / {_fmt(st['tau'])} / {_fmt(st['regret'], pct=True)}"
            if "median_error" in st:
                cell += f" / err {_fmt(st['median_error'], pct=True)}"
            cells.append(cell)
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def goal_lines(per_mesh: dict[str, dict], proxy: str) -> str:
    """Whether ``proxy`` meets rho >= 0.9, regret <= 5 % and (calibrated) error <= 10 % on every mesh."""
    meshes = [m for m in per_mesh if proxy in per_mesh[m]]
    rho = [m for m in meshes if per_mesh[m][proxy]["rho"] >= GOAL_RHO]
    regret = [m for m in meshes if per_mesh[m][proxy]["regret"] <= GOAL_REGRET]
    parts = [f"rho >= {GOAL_RHO:g} on {len(rho)} of {len(meshes)} meshes" + (f" ({', '.join(rho)})" if rho else ""),
             f"top-1 regret <= {100 * GOAL_REGRET:g} % on {len(regret)} of {len(meshes)}"]
    if proxy in CALIBRATED:
        error = [m for m in meshes if per_mesh[m][proxy].get("median_error", math.inf) <= GOAL_ERROR]
        parts.append(f"median |error| <= {100 * GOAL_ERROR:g} % on {len(error)} of {len(meshes)}")
    held = len(rho) == len(regret) == len(meshes) and (proxy not in CALIBRATED or len(error) == len(meshes))
    return f"- `{proxy}`: " + "; ".join(parts) + f": the goal {'holds' if held else 'does NOT hold'}."


def slicer_spread(rows: list[dict]) -> float:
    """(largest - smallest) slicer support over the rest shape's."""
    values = np.array([r["slicer_mm"] for r in rows], float)
    values = values[np.isfinite(values)]
    rest = next((r["slicer_mm"] for r in rows if r.get("source") == "rest"), math.nan)
    return float(np.ptp(values) / rest) if len(values) and rest > 0 else math.nan


def noise_spread(values: list[float]) -> float:
    """(largest - smallest) over the first (the unturned rest) of one geometry's slicer figures."""
    v = np.array(values, float)
    v = v[np.isfinite(v)]
    return float(np.ptp(v) / values[0]) if len(v) >= 2 and np.isfinite(values[0]) and values[0] > 0 else math.nan


def noise_floor(rows: list[dict]) -> tuple[float, float]:
    """The slicer against itself: (rho between two halves of the turns, the ceiling of any proxy's rho).

    Each shape's slicer figure is the mean over S turns (``slicer_turns_mm``). The
    mean over the even turns and the mean over the odd ones are two measurements
    of the same shapes whose only difference is the slicer's turn-to-turn noise;
    their Spearman rho says how well the slicer ranks the shapes against itself.
    The S-turn mean is twice as long a "test" (Spearman-Brown: r = 2 r_h / (1 + r_h)),
    and a proxy free of noise can correlate with it by at most sqrt(r) (attenuation):
    a proxy's rho near that ceiling is as good as the slicer's noise lets it be.
    NaN without at least 2 turns and 3 shapes.
    """
    from scipy.stats import spearmanr

    turns = [r.get("slicer_turns_mm") or [] for r in rows]
    turns = [t for t in turns if len(t) >= 2 and len(t) % 2 == 0 and all(v is not None and math.isfinite(v) for v in t)]
    if len(turns) < 3:
        return math.nan, math.nan
    even = np.array([np.mean(t[0::2]) for t in turns])
    odd = np.array([np.mean(t[1::2]) for t in turns])
    if np.ptp(even) == 0 or np.ptp(odd) == 0:
        return math.nan, math.nan
    half = float(spearmanr(even, odd).statistic)
    whole = 2.0 * half / (1.0 + half) if half > -1.0 else math.nan
    return half, (math.sqrt(whole) if whole >= 0 else 0.0)


def source_table(rows: list[dict]) -> list[str]:
    """Per mesh and source: how many shapes and the median slicer support over the rest's."""
    meshes = list(dict.fromkeys(r["mesh"] for r in rows))
    sources = list(dict.fromkeys(r.get("source", "?") for r in rows))
    lines = ["| mesh | rest (mm) | " + " | ".join(sources) + " |", "|" + "---|" * (len(sources) + 2)]
    for m in meshes:
        mine = [r for r in rows if r["mesh"] == m]
        rest = next((r["slicer_mm"] for r in mine if r.get("source") == "rest"), math.nan)
        cells = [m, f"{rest:.0f}"]
        for source in sources:
            values = [r["slicer_mm"] for r in mine if r.get("source") == source and np.isfinite(r["slicer_mm"])]
            cells.append(f"{len(values)}: {np.median(values) / rest:.2f}" if values and rest > 0 else (f"{len(values)}" if values else "-"))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def picks_table(rows: list[dict], factors: dict[str, float], proxies=("overhang/prism-m10", "support", "reference")) -> list[str]:
    """Per mesh and proxy: the shape the proxy ranks best, its slicer support over the rest's,
    and (calibrated proxies) what the proxy predicted for it and for the rest, over the slicer's."""
    meshes = list(dict.fromkeys(r["mesh"] for r in rows))
    shown = [p for p in proxies if rows and all(p in r for r in rows)]
    lines = ["| mesh | proxy | its best shape | slicer there / rest | proxy / slicer there | proxy / slicer at rest |", "|---|---|---|---|---|---|"]
    for m in meshes:
        mine = [r for r in rows if r["mesh"] == m and np.isfinite(r["slicer_mm"])]
        rest = next((r for r in mine if r.get("source") == "rest"), None)
        if not mine or rest is None or not rest["slicer_mm"] > 0:
            continue
        for p in shown:
            pick = min(mine, key=lambda r: r[p])
            factor = factors.get(p, math.nan)
            there = _fmt(factor * pick[p] / pick["slicer_mm"]) if np.isfinite(factor) and pick["slicer_mm"] > 0 else "-"
            at_rest = _fmt(factor * rest[p] / rest["slicer_mm"]) if np.isfinite(factor) else "-"
            lines.append(f"| {m} | {p} | {pick['shape']} | {pick['slicer_mm'] / rest['slicer_mm']:.2f} | {there} | {at_rest} |")
    return lines


def markdown(rows: list[dict], note: str, failures: dict[str, str] | None = None, noise: dict[str, list[float]] | None = None) -> str:
    """The page docs/bench/fidelity.md; ``noise``: per mesh, the slicer's support of one geometry
    turned about the print direction (its spread is the slicer's own noise)."""
    noise = noise or {}
    meshes = list(dict.fromkeys(r["mesh"] for r in rows))
    factors = {p: calibration(rows, p) for p in CALIBRATED}
    every = {m: mesh_statistics([r for r in rows if r["mesh"] == m], factors) for m in meshes}
    optimised = {m: mesh_statistics(optimizer_rows([r for r in rows if r["mesh"] == m]), factors) for m in meshes}
    counts = {m: sum(r["mesh"] == m for r in rows) for m in meshes}
    opt_counts = {m: len(optimizer_rows([r for r in rows if r["mesh"] == m])) for m in meshes}
    lines = [
        "# Fidelity of the support proxies against PrusaSlicer",
        "",
        "Written by `python -m benchmarks.bench_fidelity` (see its docstring and benchmarks/fidelity_shapes.py for the method).",
        "",
        note,
        "",
    ]
    if failures:
        lines += ["Meshes not measured:", ""] + [f"- {m}: {why}" for m, why in failures.items()] + [""]
    lines += [
        "## Goals (issue 15: rho >= 0.9 on every mesh, top-1 regret <= 5 %, median |error| <= 10 % after one calibration)",
        "",
        "On all shapes:",
        "",
    ]
    lines += [goal_lines(every, p) for p in HEADLINE if any(p in every[m] for m in meshes)]
    lines += ["", "On the optimizer points alone:", ""]
    lines += [goal_lines(optimised, p) for p in HEADLINE if any(p in optimised[m] for m in meshes)]
    lines += [
        "",
        "## Headline: Spearman rho on all shapes | on the optimizer points alone; top-1 regret on all shapes",
        "",
        "`overhang/prism-m10` is the default energy's support term. n: all shapes / optimizer points. "
        "Slicer spread: (largest - smallest slicer support) over the rest's, on all shapes: where it is a few "
        "per cent, the ranking is decided by differences close to the slicer's own noise. "
        "Slicer vs itself: Spearman rho between the means over the even and over the odd turns of each shape's "
        "turn-averaged figure; ceiling: the highest rho a noise-free proxy can reach against the full mean "
        "(sqrt of the Spearman-Brown reliability 2 r / (1 + r); `noise_floor`). "
        + ("Slicer noise: (largest - smallest) over the first, among the rest shape and copies of it turned "
           "1-8 degrees about the print direction (one geometry; `--noise`)." if noise else ""),
        "",
    ]
    shown = [p for p in HEADLINE if any(p in every[m] for m in meshes)]
    floors = {m: noise_floor([r for r in rows if r["mesh"] == m]) for m in meshes}
    with_floor = any(math.isfinite(f[0]) for f in floors.values())
    header = (["mesh", "n", "slicer spread"] + (["slicer noise"] if noise else [])
              + (["slicer vs itself rho", "rho ceiling"] if with_floor else [])
              + [f"{p} rho" for p in shown] + [f"{p} regret" for p in shown])
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for m in meshes:
        cells = [m, f"{counts[m]} / {opt_counts[m]}", _fmt(slicer_spread([r for r in rows if r["mesh"] == m]), pct=True)]
        if noise:
            cells.append(_fmt(noise_spread(noise.get(m, [])), pct=True))
        if with_floor:
            cells += [_fmt(floors[m][0]), _fmt(floors[m][1])]
        for p in shown:
            a, o = every[m].get(p, {}), optimised[m].get(p, {})
            cells.append(f"{_fmt(a.get('rho'))} / {_fmt(o.get('rho'))}")
        for p in shown:
            cells.append(_fmt(every[m].get(p, {}).get("regret"), pct=True))
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Global calibration (slicer filament mm per model mm^3): "
        + ", ".join(f"{p} {factors[p]:.4f}" for p in CALIBRATED if np.isfinite(factors[p])),
        "",
        "## All shapes",
        "",
        "Spearman rho / Kendall tau / top-1 regret (slicer support of the proxy's best shape over the slicer's best, minus 1); "
        "for the calibrated proxies also the median |error| against the slicer.",
        "",
    ]
    lines += _full_table(every, counts)
    lines += ["", "## The optimizer points alone (pso-default and pso-support)", ""]
    lines += _full_table(optimised, opt_counts)
    lines += ["", "## Each proxy's best shape (what an optimizer of it, or a judge ranking by it, would pick)", "",
              "Calibrated proxies: the proxy times the global factor over the slicer, at that shape and at the rest "
              "(1.00: exact); a pick far below 1 is a blind spot the optimizer found.", ""]
    lines += picks_table(rows, factors)
    lines += ["", "## The shapes by source: count and median slicer support over the rest's", ""]
    lines += source_table(rows)
    seconds = [r["support_seconds"] for r in rows]
    ref_seconds = [r["reference_seconds"] for r in rows if "reference_seconds" in r]
    lines += ["", f"Support model: {1e3 * np.median(seconds):.2f} ms a shape in these batches (median over meshes)"
              + (f"; reference: {np.median(ref_seconds):.2f} s a shape." if ref_seconds else "."), ""]
    return "\n".join(lines)
