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


def judged(mesh, mode, support_mm, rest_mm, said, noise, reference_mm=None, kept=False):
    r = row(mesh, mode, support_mm, rest_mm)
    r.extra.update({"judge_reduction": said, "judge_noise": noise, "judge_kept": kept, "judge_turns": 4, "picked": "optimum",
                    "reference_slicer": {"support_mm": rest_mm if reference_mm is None else reference_mm}})
    r.slicer["turns_deg"] = [0.0, 11.25, 22.5, 33.75, 45.0, 56.25, 67.5, 78.75]
    return r


def test_the_judge_check_compares_the_judges_figure_with_the_re_measurement():
    from benchmarks.outcome_tables import judge_check_table

    rows = [
        judged("a", "deform", 80, 100, 0.22, 0.05),  # re-measured 20 %, said 22 +- 5: agrees
        judged("b", "deform", 90, 100, 0.25, 0.05),  # re-measured 10 %, said 25 +- 5: does not agree
        judged("c", "deform", 103, 100, 0.01, 0.05),  # re-measured -3 %, said 1 +- 5: agrees, but worse than the rest
        judged("d", "deform", 100.0001, 100, 0.0, 0.04, kept=True),  # the kept rest, last bits apart: the same
        # orient_deform against the oriented shape (50 mm): 40 of 50 is 20 % less, 60 % less than the rest's 100
        judged("e", "orient_deform", 40, 100, 0.2, 0.02, reference_mm=50),
    ]
    text = judge_check_table(rows)
    lines = {line.split(" | ")[0][2:]: line for line in text.splitlines() if line.startswith("| ") and " | " in line}
    assert "| -20.0 % (8) | yes | yes | yes (-20.0 %) |" in lines["a"]
    assert "| -10.0 % (8) | no | yes |" in lines["b"]
    assert "| +3.0 % (8) | yes | no | no (+3.0 %) |" in lines["c"]
    assert "| the reference |" in lines["d"] and "| yes | yes | yes (0 %) |" in lines["d"]
    assert "| -20.0 % (8) | yes | yes | yes (-60.0 %) |" in lines["e"]
    assert "Agrees within the judge's noise: 4 / 5 (within twice it, the sum of both spreads: 4 / 5); worse than its reference by the re-measurement: 1 / 5; worse than the rest shape as given: 1 / 5." in text
