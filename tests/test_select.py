"""The final judge: candidates stepped back into the limits, the rest pose added,
the least slicer support returned."""

from __future__ import annotations

import math

import numpy as np
import pytest

from supportless.experiments.select import Candidate, candidate_points, select
from supportless.framework.limits import Limits, measure_result, within
from supportless.framework.pipeline import build_problem, prepare
from supportless.optimizers import Archive, Termination, minimize

from supportless.experiments.measure.slicer import slicer_available

from solids import rigid_parameters

needs_slicer = pytest.mark.skipif(not slicer_available(), reason="prusa-slicer is not installed (Debian package prusa-slicer)")


@pytest.fixture(scope="module")
def mushroom_run():
    problem = build_problem(prepare("builtin:mushroom"), limits=Limits())
    result = minimize(problem, problem.lower, problem.upper, "pso", termination=Termination(max_evaluations=1_500), seed=0,
                      archive=Archive(problem.lower, problem.upper, size=8))
    return problem, result


def test_candidates_are_the_optimum_then_the_archive_by_objective(mushroom_run):
    problem, result = mushroom_run
    candidates = candidate_points(result, problem)
    assert candidates[0].source == "optimum" and np.array_equal(candidates[0].x, result.x)
    values = [c.objective for c in candidates[1:]]
    assert values == sorted(values) and len(candidates) == len(result.archive)  # the optimum heads the archive


def test_without_a_slicer_the_stepped_back_optimum_is_returned(mushroom_run):
    problem, result = mushroom_run
    selection = select(problem, candidate_points(result, problem), top_k=4, slice_fn=None)
    assert selection.judged_by == "objective" and selection.chosen.source == "optimum"
    assert within(problem.limits, measure_result(problem, selection.chosen.x))
    assert selection.candidates[-1].source == "rest"


def test_the_least_support_wins_and_nan_is_never_chosen(mushroom_run):
    problem, result = mushroom_run
    candidates = candidate_points(result, problem)
    fake = [4.0, 5.0, 3.0, math.nan]  # the rest pose (sliced first: it sets the scale) and three candidates

    selection = select(problem, candidates, top_k=3, slice_fn=lambda meshes: fake[: len(meshes)])
    assert [c.source for c in selection.candidates][-1] == "rest" and len(selection.candidates) == 4
    assert selection.chosen is selection.candidates[1] and selection.judged_by == "slicer"
    record = selection.as_dict()
    assert record["chosen"] == 1 and record["candidates"][2]["slicer_support_mm"] is None


def test_where_every_deformation_is_worse_the_rest_shape_is_returned(mushroom_run, prusa_slicer):
    # The mushroom's flat cap underside is a bridge the slicer leaves unsupported;
    # every tilt of it within the limits needs more support (measured below).
    from supportless.experiments.measure.slicer import SlicerSettings, slice_meshes

    problem, result = mushroom_run
    slice_fn = lambda meshes: [r.support_mm for r in slice_meshes(meshes, problem.printer.up, 45.0, settings=SlicerSettings(size_mm=50))]
    selection = select(problem, candidate_points(result, problem), top_k=3, slice_fn=slice_fn)
    rest = selection.candidates[-1]
    assert all(c.slicer_support_mm > rest.slicer_support_mm for c in selection.candidates[:-1])
    assert selection.chosen is rest


def test_a_known_better_pose_is_the_slicer_pick(mushroom_run, prusa_slicer):
    from supportless.experiments.measure.slicer import SlicerSettings, slice_meshes

    problem, result = mushroom_run
    centroids = problem.rig.handles.centroids
    # Upside down (a rigid half turn about x: no distortion at all), the cap lies on the plate.
    flipped = rigid_parameters(centroids, [math.pi, 0.0, 0.0], [0.0, 0.0, 0.0])
    candidates = candidate_points(result, problem)[:2] + [Candidate("flipped", flipped, float(problem.evaluate(flipped[None])[0]))]
    slice_fn = lambda meshes: [r.support_mm for r in slice_meshes(meshes, problem.printer.up, 45.0, settings=SlicerSettings(size_mm=50))]
    selection = select(problem, candidates, top_k=3, slice_fn=slice_fn)
    assert selection.chosen.source == "flipped"
    assert selection.chosen.slicer_support_mm < selection.candidates[-1].slicer_support_mm


def test_an_interrupt_while_the_judge_slices_keeps_the_stepped_back_optimum():
    from supportless.experiments.solve import Budget, Judge, ProblemSpec, plan
    from supportless.framework.energy import Printer
    from supportless.framework.pipeline import DEFAULT_TERMS
    from supportless.framework.registry import OPTIMIZERS
    from supportless.optimizers import Status

    prepared = prepare("builtin:mushroom")
    spec = ProblemSpec(Printer.default(3), DEFAULT_TERMS, 15.0, 0.05, Limits())

    def ctrl_c(meshes):
        raise KeyboardInterrupt("signal 15")

    solving = plan(prepared, spec, "deform", Budget(Termination(max_evaluations=300)), seed=0)
    solution = solving.run(OPTIMIZERS.create("pso"), judge=Judge(4, 8, ctrl_c))
    assert solution.result.status == Status.INTERRUPTED and "final judge" in solution.result.message
    assert solution.selection.judged_by == "objective" and solution.selection.chosen.source == "optimum"
    assert within(solution.problem.limits, measure_result(solution.problem, solution.x))


def _oriented_mushroom():
    from supportless.experiments.solve import orient, orientation_term
    from supportless.framework.energy import Printer
    from supportless.framework.pipeline import DEFAULT_TERMS

    prepared = prepare("builtin:mushroom")
    return prepared, orient(prepared, Printer.default(3), orientation_term(DEFAULT_TERMS), seed=0)


def test_the_orientation_is_kept_only_when_the_slicer_agrees():
    from supportless.experiments.solve import Judge, judge_orientation

    prepared, oriented = _oriented_mushroom()
    assert not np.allclose(oriented.orientation.rotation, np.eye(3))  # the search turned it
    # A slicer that prefers the shape as given: the turn is undone, and the notice says why.
    kept = judge_orientation(prepared, oriented, Judge(4, 16, lambda meshes: [1.0] + [2.0] * (len(meshes) - 1)))
    assert np.array_equal(kept.orientation.rotation, np.eye(3))
    assert np.array_equal(kept.prepared.output.vertices, prepared.output.vertices)
    assert "kept as given" in kept.prepared.notices[-1]
    assert [j["orientation"] for j in kept.judged][0] == "as given" and kept.judged[0]["slicer_support_mm"] == 1.0
    # One that prefers the search's best (or no slicer at all): the orientation found stays.
    liked = judge_orientation(prepared, oriented, Judge(4, 16, lambda meshes: [2.0, 1.0] + [3.0] * (len(meshes) - 2)))
    assert liked.prepared is oriented.prepared and liked.orientation is oriented.orientation
    assert judge_orientation(prepared, oriented, Judge()) is oriented


def test_the_slicer_picks_among_the_best_distinct_orientations():
    from supportless.experiments.solve import Judge, judge_orientation
    from supportless.optimizers.orientation import distinct_orientations

    prepared, oriented = _oriented_mushroom()
    up = np.array([0.0, 0.0, 1.0])
    choices = distinct_orientations(oriented.search, up, 4)
    assert len(choices) == 4 and np.array_equal(choices[0][0], oriented.search.x)
    assert [v for _, v in choices] == sorted(v for _, v in choices)
    # Distinct: the shape directions they turn up are more than 10 degrees apart.
    from supportless.framework.skinning import rotation_matrices

    ups = np.array([rotation_matrices(x[None, 3:], 3)[0].T @ up for x, _ in choices])
    cosines = ups @ ups.T
    assert (cosines[~np.eye(4, dtype=bool)] < np.cos(np.radians(10.0))).all()
    # A slicer that likes the third best: that orientation is returned, the shape turned by it.
    seen = []

    def third_best(meshes):
        seen.append(len(meshes))
        return [5.0, 4.0, 3.0, 1.0, 2.0][: len(meshes)]

    picked = judge_orientation(prepared, oriented, Judge(4, 16, third_best), up)
    assert seen == [5]  # the shape as given and the four best
    assert np.array_equal(picked.orientation.parameters, choices[2][0])
    np.testing.assert_allclose(picked.prepared.output.vertices, picked.orientation.apply(prepared.output.vertices))
    np.testing.assert_allclose(picked.prepared.rig.solid.vertices, picked.orientation.apply(prepared.rig.solid.vertices))
    assert [j["slicer_support_mm"] for j in picked.judged] == [5.0, 4.0, 3.0, 1.0, 2.0]
    assert "found 3 of 4" in picked.prepared.notices[-1]


def test_the_real_slicer_keeps_the_mushroom_upside_down(prusa_slicer):
    from supportless.experiments.measure.slicer import SlicerSettings, slice_meshes
    from supportless.experiments.solve import Judge, judge_orientation

    prepared, oriented = _oriented_mushroom()
    fn = lambda meshes: [r.support_mm for r in slice_meshes(meshes, (0.0, 0.0, 1.0), 45.0, settings=SlicerSettings(size_mm=50))]
    judged = judge_orientation(prepared, oriented, Judge(4, 16, fn), np.array([0.0, 0.0, 1.0]))
    supports = [j["slicer_support_mm"] for j in judged.judged]
    assert judged.judged[0]["orientation"] == "as given" and len(supports) == 5 and supports[0] > 0
    best = supports.index(min(supports))
    assert best > 0  # a turn (the cap on the plate) beats the mushroom as given
    np.testing.assert_allclose(judged.orientation.angles, judged.judged[best]["angles"])


def test_a_reused_orientation_is_judged_once():
    from supportless.experiments.solve import Budget, Judge, ProblemSpec, plan
    from supportless.framework.energy import Printer
    from supportless.framework.pipeline import DEFAULT_TERMS

    prepared, oriented = _oriented_mushroom()
    calls = []

    def prefers_as_given(meshes):
        calls.append(len(meshes))
        return [1.0] + [2.0] * (len(meshes) - 1)

    spec = ProblemSpec(Printer.default(3), tuple(DEFAULT_TERMS), 15.0, 0.05)
    solving = plan(prepared, spec, "orient", Budget(Termination(max_evaluations=300)), seed=0, oriented=oriented,
                   judge=Judge(4, 16, prefers_as_given))
    assert calls == [5] and np.array_equal(solving.oriented.orientation.rotation, np.eye(3))
    # Judged already: not sliced again.
    again = plan(prepared, spec, "orient_deform", Budget(Termination(max_evaluations=300), shared=False), seed=0, oriented=solving.oriented,
                 judge=Judge(4, 16, prefers_as_given))
    assert calls == [5] and again.oriented is solving.oriented
