"""The final judge: candidates stepped back into the limits, the rest pose added,
the least slicer support returned."""

from __future__ import annotations

import math

import numpy as np
import pytest

from supportless.experiments.select import Candidate, candidate_points, select
from supportless.framework.problems.limits import Limits, measure_result, within
from supportless.framework.problems.pipeline import build_problem, prepare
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


class ScriptedSlicer:
    """A synthetic slice function of known noise: mesh i (in the order of the first
    call, the reference first) needs ``true[i] * (1 + noise * sin(4 a + phase[i]))``
    at a turn of a degrees (a in radians; the pattern repeats every 90 degrees,
    and its mean over S >= 2 evenly spread turns is exactly ``true[i]``).
    Later calls are told the meshes apart by their vertices."""

    def __init__(self, true, noise=0.0, phases=None):
        self.true, self.noise = list(true), noise
        self.phases = list(phases) if phases is not None else [0.0] * len(self.true)
        self.keys: list[bytes] = []
        self.calls: list[tuple[int, int]] = []  # (meshes, turns) per call

    def __call__(self, meshes, angles):
        if not self.keys:
            self.keys = [np.asarray(V).tobytes() for V, _ in meshes]
        self.calls.append((len(meshes), len(angles)))
        out = []
        for V, _ in meshes:
            i = self.keys.index(np.asarray(V).tobytes())
            a = np.radians(np.asarray(angles, float))
            out.append(self.true[i] * (1.0 + self.noise * np.sin(4.0 * a + self.phases[i])))
        return np.array(out)


def test_the_least_support_wins_and_nan_is_never_chosen(mushroom_run):
    problem, result = mushroom_run
    candidates = candidate_points(result, problem)
    # The rest pose (sliced first: it sets the scale) and three candidates, no noise.
    fake = ScriptedSlicer([4.0, 5.0, 3.0, math.nan])

    selection = select(problem, candidates, top_k=3, slice_fn=fake, turns=4)
    assert [c.source for c in selection.candidates][-1] == "rest" and len(selection.candidates) == 4
    assert selection.chosen is selection.candidates[1] and selection.judged_by == "slicer"
    record = selection.as_dict()
    assert record["chosen"] == 1 and record["candidates"][2]["slicer_support_mm"] is None
    # One turn for all, then the other three for the rest and the one below it at the first turn.
    assert fake.calls == [(4, 1), (2, 3)]
    assert record["turns_deg"] == [0.0, 22.5, 45.0, 67.5] and record["candidates"][1]["slicer_turns_mm"] == [3.0] * 4


@pytest.mark.parametrize("better, chosen", [(0.01, False), (0.20, True)])
def test_a_gain_smaller_than_the_noise_is_not_taken(mushroom_run, better, chosen):
    """3 % noise about each mesh's own phase; the candidate is lower than the rest at
    the first turn (so it reaches the second pass) and better on average by ``better``."""
    problem, result = mushroom_run
    candidates = candidate_points(result, problem)
    rest_mm = 1000.0
    fake = ScriptedSlicer([rest_mm, rest_mm * (1 - better)], noise=0.03, phases=[math.pi / 2, 0.0])
    selection = select(problem, candidates, top_k=1, slice_fn=fake, turns=4)
    assert fake.calls == [(2, 1), (2, 3)]
    rest = selection.candidates[-1]
    # The means are the true values (the sine averages out over four turns).
    assert rest.slicer_support_mm == pytest.approx(rest_mm)
    assert selection.candidates[0].slicer_support_mm == pytest.approx(rest_mm * (1 - better))
    assert (selection.chosen is selection.candidates[0]) is chosen
    if not chosen:
        assert selection.chosen is rest and "noise" in selection.note
        assert selection.as_dict()["note"] == selection.note


def test_the_noise_rule_against_a_brute_force_count():
    """clear_gain against its definition, by hand, on random turns."""
    from supportless.experiments.select import clear_gain

    rng = np.random.default_rng(3)
    for _ in range(200):
        rest = 100 * (1 + 0.05 * rng.uniform(-1, 1, 4))
        candidate = 100 * (1 - rng.uniform(0, 0.2)) * (1 + 0.05 * rng.uniform(-1, 1, 4))
        gain = sum(r - c for r, c in zip(rest, candidate)) / 4
        allowance = (max(rest) - min(rest)) / 2 + (max(candidate) - min(candidate)) / 2
        wins, g, a = clear_gain(rest, candidate)
        assert (wins, g, a) == (gain > allowance, pytest.approx(gain), pytest.approx(allowance))
    assert clear_gain([1.0], [0.5])[0] and not clear_gain([1.0], [1.0])[0]  # one turn: no spread
    assert not clear_gain([1.0, math.nan], [0.5, 0.5])[0]  # a failed turn never wins


def test_where_every_deformation_is_worse_the_rest_shape_is_returned(mushroom_run, prusa_slicer):
    # The mushroom's flat cap underside is a bridge the slicer leaves unsupported;
    # every tilt of it within the limits needs more support (measured below).
    from supportless.experiments.measure.slicer import SlicerSettings, slice_meshes

    from supportless.experiments.measure.slicer_judge import support_judge

    problem, result = mushroom_run
    selection = select(problem, candidate_points(result, problem), top_k=3, slice_fn=support_judge(problem.printer.up, 45.0, 50.0), turns=2)
    rest = selection.candidates[-1]
    first = [c.slicer_turns_mm[0] for c in selection.candidates]
    assert all(v > first[-1] for v in first[:-1])  # none reaches the second pass
    assert selection.chosen is rest and "first turn" in selection.note


def test_a_known_better_pose_is_the_slicer_pick(mushroom_run, prusa_slicer):
    from supportless.experiments.measure.slicer_judge import support_judge

    problem, result = mushroom_run
    centroids = problem.rig.handles.centroids
    # Upside down (a rigid half turn about x: no distortion at all), the cap lies on the plate.
    flipped = rigid_parameters(centroids, [math.pi, 0.0, 0.0], [0.0, 0.0, 0.0])
    candidates = candidate_points(result, problem)[:2] + [Candidate("flipped", flipped, float(problem.evaluate(flipped[None])[0]))]
    slice_fn = support_judge(problem.printer.up, 45.0, 50.0)
    selection = select(problem, candidates, top_k=3, slice_fn=slice_fn, turns=2)
    assert selection.chosen.source == "flipped" and selection.gain_mm > selection.allowance_mm
    assert selection.chosen.slicer_support_mm < selection.candidates[-1].slicer_support_mm


def test_an_interrupt_while_the_judge_slices_keeps_the_stepped_back_optimum():
    from supportless.experiments.solve import Budget, Judge, ProblemSpec, plan
    from supportless.framework.problems.energy import Printer
    from supportless.framework.problems.pipeline import DEFAULT_TERMS
    from supportless.framework.registry import OPTIMIZERS
    from supportless.optimizers import Status

    prepared = prepare("builtin:mushroom")
    spec = ProblemSpec(Printer.default(3), DEFAULT_TERMS, 15.0, 0.05, Limits())

    def ctrl_c(meshes, angles):
        raise KeyboardInterrupt("signal 15")

    solving = plan(prepared, spec, "deform", Budget(Termination(max_evaluations=300)), seed=0)
    solution = solving.run(OPTIMIZERS.create("pso"), judge=Judge(4, 8, ctrl_c))
    assert solution.result.status == Status.INTERRUPTED and "final judge" in solution.result.message
    assert solution.selection.judged_by == "objective" and solution.selection.chosen.source == "optimum"
    assert within(solution.problem.limits, measure_result(solution.problem, solution.x))


def _oriented_mushroom():
    from supportless.experiments.solve import orient, orientation_term
    from supportless.framework.problems.energy import Printer
    from supportless.framework.problems.pipeline import DEFAULT_TERMS

    prepared = prepare("builtin:mushroom")
    return prepared, orient(prepared, Printer.default(3), orientation_term(DEFAULT_TERMS), seed=0)


def test_the_orientation_is_kept_only_when_the_slicer_agrees():
    from supportless.experiments.solve import Judge, judge_orientation

    prepared, oriented = _oriented_mushroom()
    assert not np.allclose(oriented.orientation.rotation, np.eye(3))  # the search turned it
    # A slicer that prefers the shape as given: the turn is undone, and the notice says why.
    kept = judge_orientation(prepared, oriented, Judge(4, 16, ScriptedSlicer([1.0, 2.0, 2.0, 2.0, 2.0]), turns=4))
    assert np.array_equal(kept.orientation.rotation, np.eye(3))
    assert np.array_equal(kept.prepared.output.vertices, prepared.output.vertices)
    assert "kept as given" in kept.prepared.notices[-1]
    assert [j["orientation"] for j in kept.judged][0] == "as given" and kept.judged[0]["slicer_support_mm"] == 1.0
    # One that prefers the search's best (or no slicer at all): the orientation found stays.
    liked = judge_orientation(prepared, oriented, Judge(4, 16, ScriptedSlicer([2.0, 1.0, 3.0, 3.0, 3.0]), turns=4))
    assert liked.prepared is oriented.prepared and liked.orientation is oriented.orientation
    assert judge_orientation(prepared, oriented, Judge()) is oriented
    # The same noise rule as the deformation's: 1 % better under 3 % noise is not taken, 20 % is.
    noisy = lambda better: ScriptedSlicer([1000.0, 1000.0 * (1 - better), 2000.0, 2000.0, 2000.0], 0.03, [math.pi / 2] + [0.0] * 4)  # noqa: E731
    assert "kept as given" in judge_orientation(prepared, oriented, Judge(4, 16, noisy(0.01), turns=4)).prepared.notices[-1]
    assert judge_orientation(prepared, oriented, Judge(4, 16, noisy(0.20), turns=4)).orientation is oriented.orientation


def test_the_slicer_picks_among_the_best_distinct_orientations():
    from supportless.experiments.solve import Judge, judge_orientation
    from supportless.optimizers.orientation import distinct_orientations

    prepared, oriented = _oriented_mushroom()
    up = np.array([0.0, 0.0, 1.0])
    choices = distinct_orientations(oriented.search, up, 4)
    assert len(choices) == 4 and np.array_equal(choices[0][0], oriented.search.x)
    assert [v for _, v in choices] == sorted(v for _, v in choices)
    # Distinct: the shape directions they turn up are more than 10 degrees apart.
    from supportless.framework.rigging.skinning import rotation_matrices

    ups = np.array([rotation_matrices(x[None, 3:], 3)[0].T @ up for x, _ in choices])
    cosines = ups @ ups.T
    assert (cosines[~np.eye(4, dtype=bool)] < np.cos(np.radians(10.0))).all()
    # A slicer that likes the third best: that orientation is returned, the shape turned by it.
    third_best = ScriptedSlicer([5.0, 4.0, 3.0, 1.0, 2.0])
    picked = judge_orientation(prepared, oriented, Judge(4, 16, third_best, turns=1, finalists=4), up)
    assert third_best.calls == [(5, 1)]  # the shape as given and the four best, one turn
    assert np.array_equal(picked.orientation.parameters, choices[2][0])
    np.testing.assert_allclose(picked.prepared.output.vertices, picked.orientation.apply(prepared.output.vertices))
    np.testing.assert_allclose(picked.prepared.rig.solid.vertices, picked.orientation.apply(prepared.rig.solid.vertices))
    assert [j["slicer_support_mm"] for j in picked.judged] == [5.0, 4.0, 3.0, 1.0, 2.0]
    assert "found 3 of 4" in picked.prepared.notices[-1]


def test_the_real_slicer_keeps_the_mushroom_upside_down(prusa_slicer):
    from supportless.experiments.measure.slicer_judge import support_judge
    from supportless.experiments.solve import Judge, judge_orientation

    prepared, oriented = _oriented_mushroom()
    fn = support_judge((0.0, 0.0, 1.0), 45.0, 50.0)
    judged = judge_orientation(prepared, oriented, Judge(4, 16, fn, turns=2), np.array([0.0, 0.0, 1.0]))
    supports = [j["slicer_support_mm"] for j in judged.judged]  # means over both turns; None: first pass only
    assert judged.judged[0]["orientation"] == "as given" and len(supports) == 5 and supports[0] > 0
    measured = [i for i, mm in enumerate(supports) if mm is not None]
    best = min(measured, key=lambda i: supports[i])
    assert best > 0  # a turn (the cap on the plate) beats the mushroom as given, by more than the noise
    np.testing.assert_allclose(judged.orientation.angles, judged.judged[best]["angles"])


def test_a_reused_orientation_is_judged_once():
    from supportless.experiments.solve import Budget, Judge, ProblemSpec, plan
    from supportless.framework.problems.energy import Printer
    from supportless.framework.problems.pipeline import DEFAULT_TERMS

    prepared, oriented = _oriented_mushroom()
    calls = []

    def prefers_as_given(meshes, angles):
        calls.append(len(meshes))
        return np.array([[1.0]] + [[2.0]] * (len(meshes) - 1)) * np.ones(len(angles))

    spec = ProblemSpec(Printer.default(3), tuple(DEFAULT_TERMS), 15.0, 0.05)
    solving = plan(prepared, spec, "orient", Budget(Termination(max_evaluations=300)), seed=0, oriented=oriented,
                   judge=Judge(4, 16, prefers_as_given))
    assert calls == [5] and np.array_equal(solving.oriented.orientation.rotation, np.eye(3))
    # Judged already: not sliced again.
    again = plan(prepared, spec, "orient_deform", Budget(Termination(max_evaluations=300), shared=False), seed=0, oriented=solving.oriented,
                 judge=Judge(4, 16, prefers_as_given))
    assert calls == [5] and again.oriented is solving.oriented


@pytest.mark.parametrize("direction", [1.0, -1.0], ids=["grown", "shrunk"])
def test_a_candidate_that_changes_the_volume_past_the_limit_is_stepped_back(mushroom_run, direction):
    """Every handle moved away from (grown) or towards (shrunk) the part's centre:
    the written surface's volume changes (by trimesh's own volume, a second library)
    past the 1 % limit. The judge must find that on the written surface (the
    absolute change: growth and shrinkage both count) and return the candidate
    scaled back (t < 1) to keep every limit."""
    import trimesh

    problem, _ = mushroom_run
    LIMIT_VOLUME = Limits().volume  # the mushroom_run problem's (the default limits)
    centroids = np.asarray(problem.rig.handles.centroids, float)
    outward = direction * 0.08 * (centroids - centroids.mean(axis=0))
    moved = np.hstack([outward, np.zeros_like(outward)]).ravel()
    assert np.all(moved >= problem.lower) and np.all(moved <= problem.upper)

    def volume(x):
        V, F = problem.deform(x)
        return trimesh.Trimesh(V, F, process=False).volume

    rest_volume = volume(problem.rest_point())
    change = volume(moved) / rest_volume - 1
    assert direction * change > LIMIT_VOLUME  # it grows (or shrinks) the part past the limit
    assert measure_result(problem, moved)["volume"] == pytest.approx(abs(change), rel=1e-6)
    selection = select(problem, [Candidate("moved", moved.copy(), float(problem.evaluate(moved[None])[0]))], top_k=1, slice_fn=None)
    chosen = selection.chosen
    assert chosen.source == "moved" and 0.0 < chosen.t < 1.0
    np.testing.assert_allclose(chosen.x, chosen.t * moved)
    assert within(problem.limits, measure_result(problem, chosen.x))
    assert abs(volume(chosen.x) / rest_volume - 1) <= LIMIT_VOLUME * 1.001
