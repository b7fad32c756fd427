"""What the final judge's own slices say about a run: result.json's slicer section and the summary's shares.

Every mode's reference is the shape as given: ``deform`` compares the pick with
the rest shape, ``orient`` the kept turn with the shape as given, and
``orient_deform`` (sequential or joint) splits the reduction in two over the
same turns:

- the **turn's share**: (given - placement alone) / given,
- the **deformation's share**: (placement alone - result) / given,

so the two add up to the whole reduction; each is also given in grams of
filament. The noise is the judge's allowance: half the spread over the turns
of the shape as given plus half the result's (:func:`experiments.select.clear_gain`).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from .measure.outcome import AFTER, BEFORE

__all__ = ["ORIENTED", "judged_slicer_outcome", "selection_slicer_outcome", "shares_text"]

#: result.json's slicer section: the placement the result was deformed from, alone.
ORIENTED = "oriented"


def _figures(turns: Sequence[float], slicer_settings) -> dict[str, Any]:
    turns = np.asarray([math.nan if v is None else float(v) for v in turns], dtype=float)
    full = turns.size > 0 and bool(np.isfinite(turns).all())
    mean = float(turns.mean()) if full else math.nan
    return {
        "slicer_support_mm": mean,
        "slicer_support_min_mm": float(turns.min()) if full else math.nan,
        "slicer_support_max_mm": float(turns.max()) if full else math.nan,
        "slicer_support_g": slicer_settings.filament_g(mean),
        "slicer_turns_mm": [float(v) for v in turns],
    }


def _outcome(given, alone, after, slicer_settings, size_mm: float, turns_deg, note, source: str) -> dict[str, Any]:
    """The section from three rows of per-turn figures (the shape as given, the placement alone, the result)."""
    before, oriented, done = (_figures(t, slicer_settings) for t in (given, alone, after))
    g, a, f = before["slicer_support_mm"], oriented["slicer_support_mm"], done["slicer_support_mm"]
    ratio = (lambda v: v / g) if g > 0 else (lambda v: math.nan)  # noqa: E731
    same = np.allclose(np.asarray(given, dtype=float), np.asarray(after, dtype=float), equal_nan=True)
    spread = lambda fig: fig["slicer_support_max_mm"] - fig["slicer_support_min_mm"]  # noqa: E731
    noise = 0.5 * spread(before) + (0.0 if same else 0.5 * spread(done))
    return {
        BEFORE: before,
        ORIENTED: oriented,
        AFTER: {
            **done,
            "slicer_support_reduction": 1.0 - ratio(f),
            "slicer_support_reduction_noise": ratio(noise),
            "orientation_share": ratio(g - a),
            "deformation_share": ratio(a - f),
            "orientation_share_g": slicer_settings.filament_g(g) - slicer_settings.filament_g(a),
            "deformation_share_g": slicer_settings.filament_g(a) - slicer_settings.filament_g(f),
        },
        "message": note,
        "source": source,
        "size_mm": size_mm,
        "turns_deg": list(turns_deg),
    }


def selection_slicer_outcome(selection, size_mm: float, slicer_settings=None) -> dict[str, Any]:
    """result.json's slicer section of a deformation judge: its reference (the last
    candidate, the rest shape) against its pick, each the mean over the same turns."""
    from .measure.slicer import SlicerSettings

    slicer_settings = slicer_settings or SlicerSettings(size_mm=size_mm)
    rest, chosen = selection.candidates[-1], selection.chosen
    return _outcome(rest.slicer_turns_mm, rest.slicer_turns_mm, chosen.slicer_turns_mm, slicer_settings, size_mm, selection.turns_deg, selection.note, "select")


def judged_slicer_outcome(solution, size_mm: float, slicer_settings=None) -> dict[str, Any] | None:
    """result.json's slicer section of any mode against the shape as given (module docstring);
    None when the slicer did not judge the run."""
    from .measure.slicer import SlicerSettings

    slicer_settings = slicer_settings or SlicerSettings(size_mm=size_mm)
    selection, oriented = solution.selection, solution.oriented
    if solution.placements:  # the joint search: one judge, the shape as given last
        if selection is None or selection.judged_by != "slicer":
            return None
        given = selection.candidates[-1]
        alone = _alone_of(selection, {p["label"] for p in solution.placements}) or given
        return _outcome(given.slicer_turns_mm, alone.slicer_turns_mm, selection.chosen.slicer_turns_mm, slicer_settings, size_mm,
                        selection.turns_deg, selection.note, "joint")
    if oriented is None:  # deform
        if selection is None or selection.judged_by != "slicer":
            return None
        return selection_slicer_outcome(selection, size_mm, slicer_settings)
    judged = list(oriented.judged)
    if not judged:
        return None
    given = judged[0]["slicer_turns_mm"]
    kept = _judged_entry(judged, oriented.orientation.angles)
    if kept is None:
        return None
    if selection is None:  # orient: the kept turn is the result
        return _outcome(given, kept["slicer_turns_mm"], kept["slicer_turns_mm"], slicer_settings, size_mm, judged[0]["turns_deg"], None, "orientation")
    if selection.judged_by != "slicer":
        return None
    # The sequential search: the deformation judge's reference is the kept turn alone.
    turned = selection.candidates[-1].slicer_turns_mm
    if not np.allclose(np.asarray(selection.turns_deg), np.asarray(judged[0]["turns_deg"])):
        return None
    return _outcome(given, turned, selection.chosen.slicer_turns_mm, slicer_settings, size_mm, selection.turns_deg, selection.note, "sequential")


def _alone_of(selection, labels: set[str]):
    """The turned placement alone in a joint Selection (its source is the placement's label);
    None when the chosen placement is the shape as given."""
    return next((c for c in selection.candidates[:-1] if c.source in labels), None)


def _judged_entry(judged: list[dict], angles) -> dict | None:
    """The orientation judge's entry of the turn that was kept (matched by its angles)."""
    angles = np.asarray(angles, dtype=float)
    for entry in judged:
        if np.allclose(np.asarray(entry["angles"], dtype=float), angles, atol=1e-12):
            return entry
    return None


def shares_text(slicer: dict[str, Any] | None, turn: str | None) -> str:
    """The summary's split of the reduction, e.g. "1849 -> 666 mm, 5.51 -> 1.98 g: the turn
    -41.0% (-2.29 g), the deformation -23.0% (-1.24 g)"; empty when not known."""
    if not slicer or AFTER not in slicer:
        return ""
    b, a = slicer[BEFORE], slicer[AFTER]
    if not (math.isfinite(b["slicer_support_mm"]) and math.isfinite(a["slicer_support_mm"])):
        return ""
    text = (
        f"{b['slicer_support_mm']:.0f} -> {a['slicer_support_mm']:.0f} mm of filament, "
        f"{b['slicer_support_g']:.2f} -> {a['slicer_support_g']:.2f} g"
    )
    turn_share, deform_share = a.get("orientation_share"), a.get("deformation_share")
    if turn_share is None or deform_share is None or not (math.isfinite(turn_share) and math.isfinite(deform_share)):
        return text
    parts = []
    if turn is not None:
        parts.append(f"the turn {-100 * turn_share + 0.0:+.1f}% ({-a['orientation_share_g'] + 0.0:+.2f} g)")
    if slicer.get("source") != "orientation":  # mode=orient deforms nothing
        parts.append(f"the deformation {-100 * deform_share + 0.0:+.1f}% ({-a['deformation_share_g'] + 0.0:+.2f} g)")
    return text + (": " + ", ".join(parts) if parts else "")
