"""The outcome benchmark's goal lines (issue 15) on rows with hand-computed answers."""

from __future__ import annotations

from benchmarks.outcome_tables import Row, goal_summary


def row(mesh, mode, support_mm, rest_mm, hausdorff=0.01):
    metrics = {
        "hausdorff_rel": hausdorff, "volume_change_rel": 0.0, "stretch": 0.05, "self_intersection_rel": 0.0,
        "support_volume": support_mm, "rest_support_volume": rest_mm, "rest_volume": 1.0,
    }
    return Row(mesh, 3, mode, "s", metrics, {"support_mm": support_mm}, {"support_mm": rest_mm}, 1.0, 100)


def test_the_goals_read_the_slicer_within_the_limits():
    rows = [
        # a: deform -40 %; orientation leaves 50 of 100, orient+deform removes 20 of those 50 (40 %)
        row("a", "rest", 100, 100), row("a", "orient", 50, 100), row("a", "deform", 60, 100), row("a", "orient_deform", 30, 100),
        # bunny: deform -50 % but outside the Hausdorff limit: counts as 0; orientation worse than the rest
        row("bunny", "rest", 100, 100), row("bunny", "orient", 110, 100), row("bunny", "deform", 50, 100, hausdorff=0.08),
        row("bunny", "orient_deform", 99, 100),
        # c: deform -30 %; orientation leaves 2 % (< 5 %): not in goal 2's median
        row("c", "rest", 100, 100), row("c", "orient", 2, 100), row("c", "deform", 70, 100), row("c", "orient_deform", 1, 100),
    ]
    text, summary = goal_summary(rows)
    # Goal 1: median of 40, 0, 30 = 30 % < 35 %; the bunny 0 % (outside its limits).
    assert "30.0 % over 3 meshes -> **NOT reached**" in text and summary["goal1"] is False
    assert "the bunny 0.0 %" in text and summary["goal1 bunny"] is False
    # Goal 2 over a (40 %) and bunny (1 - 99 / 110 = 10 %): median 25 %.
    assert "median 25.0 % (a 40.0 %, bunny 10.0 %)" in text and summary["goal2"] is False
    # Goal 3: the bunny's orientation needs 10 % more.
    assert "**NOT reached**: bunny +10.0 %" in text and summary["goal3"] is False


def test_the_goals_hold_when_the_figures_do():
    rows = [
        row("a", "rest", 100, 100), row("a", "orient", 50, 100), row("a", "deform", 50, 100), row("a", "orient_deform", 20, 100),
        row("bunny", "rest", 100, 100), row("bunny", "orient", 100, 100), row("bunny", "deform", 40, 100),
        row("bunny", "orient_deform", 40, 100),
    ]
    text, summary = goal_summary(rows)
    assert summary["goal1"] and summary["goal1 bunny"] and summary["goal2"] and summary["goal3"], text
