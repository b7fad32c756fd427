"""Orient and deform as one search (experiments/joint.py): the placements, the budget split,
the one judge over every placement, the turn in words, and the default run through the
console script (the shape as given always a candidate, mode=deform never turning the part,
a file at its own size)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from supportless.experiments.joint import (
    AS_GIVEN, DISTINCT_DEGREES, choose_placements, deform_placements, judge_placements, split_budget, turn_in_words,
)
from supportless.experiments.solve import Budget, Judge, ProblemSpec, orient, plan
from supportless.framework.problems.energy import Printer
from supportless.framework.problems.limits import Limits
from supportless.framework.problems.pipeline import DEFAULT_TERMS, TermSpec, prepare
from supportless.framework.rigging.skinning import rotation_matrices
from supportless.optimizers import Termination
from supportless.framework.registry import OPTIMIZERS

from test_experiments import app_env, run_app  # noqa: F401  (app_env is a fixture)

AREA = TermSpec("overhang", 1.0, {"variant": "area"})
UP = np.array([0.0, 0.0, 1.0])


def _rotation_x(degrees: float) -> np.ndarray:
    return rotation_matrices(np.radians([[degrees, 0.0, 0.0]]), 3)[0]


def test_the_turn_in_words_names_the_side_that_faces_up():
    assert turn_in_words(np.eye(3), UP) == "kept upright"
    assert turn_in_words(_rotation_x(180.0), UP) == "turned upside down"
    # A quarter turn about x takes the part's +y side to +z (R y = z, so R^T z = y).
    R = _rotation_x(90.0)
    np.testing.assert_allclose(R @ [0.0, 1.0, 0.0], UP, atol=1e-12)
    assert turn_in_words(R, UP) == "tilted 90 deg so that its +y side faces up"
    assert turn_in_words(_rotation_x(-30.0), UP).startswith("tilted 30 deg so that the side along (")
    spun = rotation_matrices(np.radians([[0.0, 0.0, 40.0]]), 3)[0]
    assert turn_in_words(spun, UP) == "kept upright, spun 40 deg about the print direction"


def test_the_budget_is_split_equally_and_adds_up():
    for total, count in ((6000, 3), (1000, 3), (7, 3), (5, 1)):
        shares = split_budget(Termination(max_evaluations=total), count)
        evaluations = [s.max_evaluations for s in shares]
        assert sum(evaluations) == total and max(evaluations) - min(evaluations) <= 1
    assert [s.max_evaluations for s in split_budget(Termination(max_evaluations=2), 3)] == [1, 1, 1]  # each at least one
    timed = split_budget(Termination(max_evaluations=90, max_seconds=30.0), 3)
    assert [s.max_seconds for s in timed] == [10.0, 10.0, 10.0]
    with pytest.raises(ValueError):
        split_budget(Termination(max_evaluations=10), 0)


@pytest.fixture(scope="module")
def mushroom():
    prepared = prepare("builtin:mushroom")
    spec = ProblemSpec(Printer.default(3), tuple(DEFAULT_TERMS), 15.0, 0.05, Limits())
    oriented = orient(prepared, spec.printer, AREA, seed=0)
    return prepared, spec, oriented


def test_the_shape_as_given_is_always_the_first_placement_and_the_turns_are_distinct(mushroom):
    prepared, spec, oriented = mushroom
    placements = choose_placements(prepared, oriented.search, oriented.orientation, spec.build, 4, UP)
    assert len(placements) == 4 and placements[0].label == AS_GIVEN and placements[0].is_given
    assert placements[0].prepared is prepared and np.array_equal(placements[0].orientation.rotation, np.eye(3))
    assert [p.label for p in placements[1:]] == ["turn 1", "turn 2", "turn 3"]
    # Each turned placement is its rotation applied to the shape as given, rig and surface alike.
    for p in placements[1:]:
        np.testing.assert_allclose(p.prepared.output.vertices, p.orientation.apply(prepared.output.vertices))
        np.testing.assert_allclose(p.prepared.rig.solid.vertices, p.orientation.apply(prepared.rig.solid.vertices))
    # Distinct: the sides they turn up are more than DISTINCT_DEGREES apart, the shape as given's included.
    ups = np.array([p.orientation.rotation.T @ UP for p in placements])
    cosines = ups @ ups.T
    assert (cosines[~np.eye(len(ups), dtype=bool)] < math.cos(math.radians(DISTINCT_DEGREES))).all()
    # The best turn by the proxy is the first turned placement.
    assert placements[1].energy == pytest.approx(oriented.orientation.energy_after)
    assert choose_placements(prepared, oriented.search, oriented.orientation, spec.build, 1, UP)[0].is_given


class PlacementSlicer:
    """A stand-in slice function that knows each placement: a mesh is told apart by the
    placement whose rest shape it is nearest (after centring), and by whether it is that
    rest shape itself. ``alone[i]`` and ``deformed[i]`` are placement i's support."""

    def __init__(self, rests, alone, deformed):
        self.rests = [np.asarray(V) - np.asarray(V).mean(axis=0) for V in rests]
        self.alone, self.deformed = alone, deformed
        self.calls: list[tuple[int, int]] = []

    def value(self, V) -> float:
        V = np.asarray(V) - np.asarray(V).mean(axis=0)
        distances = [float(np.abs(V - R).mean()) for R in self.rests]
        i = int(np.argmin(distances))
        return self.alone[i] if distances[i] < 1e-9 else self.deformed[i]

    def __call__(self, meshes, angles):
        self.calls.append((len(meshes), len(angles)))
        return np.array([[self.value(V)] * len(angles) for V, _ in meshes])


def _solved_placements(mushroom, count=3, budget=900):
    prepared, spec, oriented = mushroom
    solving = plan(prepared, spec, "orient_deform", Budget(Termination(max_evaluations=budget), shared=False), seed=0,
                   oriented=oriented, candidates=count, judge=Judge(4, 8, None))
    outcomes = deform_placements(solving.placements, OPTIMIZERS.create("pso"), solving.termination, seed=0, archive=8)
    return solving, outcomes


def test_each_placement_is_deformed_on_its_share(mushroom):
    solving, outcomes = _solved_placements(mushroom)
    assert len(outcomes) == 3 and outcomes[0].placement.is_given
    # Half split equally (150 each), the other half continues the placement of least objective.
    evaluations = [o.result.nfev for o in outcomes]
    assert sum(evaluations) == 900 and sorted(evaluations) == [150, 150, 600]
    best = min(outcomes, key=lambda o: (o.result.violation > 0, o.result.violation, o.result.fun))
    assert best.result.nfev == 600
    # Seen by the callbacks as one run: the evaluations go on from the placements before.
    seen = []
    deform_placements(solving.placements[:2], OPTIMIZERS.create("pso"), Termination(max_evaluations=200), seed=0,
                      callbacks=[lambda info: seen.append(info.nfev)])
    assert seen == sorted(seen) and seen[-1] == 200 and any(n <= 100 for n in seen) and any(n > 100 for n in seen)


def test_restarts_split_the_second_half_into_independent_searches_of_the_focused_placement(mushroom):
    """optimizer.restarts=3: the focused placement's second half is the resumed run and two
    fresh searches (seeds from restart_seed), every optimum offered to the judge; restarts=1
    is the plain joint search, evaluation for evaluation."""
    from supportless.optimizers.restarts import restart_seed

    solving, plain = _solved_placements(mushroom)
    outcomes = deform_placements(solving.placements, OPTIMIZERS.create("pso"), solving.termination, seed=0, archive=8, restarts=3)
    evaluations = [o.result.nfev for o in outcomes]
    assert sum(evaluations) == 900 and sorted(evaluations) == [150, 150, 600]
    focused = max(outcomes, key=lambda o: o.result.nfev)
    assert len(focused.optima) == 3 and [r.nfev for r in focused.optima] == [150 + 150, 150, 150]
    assert focused.result.fun == min(r.fun for r in focused.optima)
    problem = focused.placement.problem
    fresh = OPTIMIZERS.create("pso").minimize(problem, problem.lower, problem.upper, termination=Termination(max_evaluations=150),
                                             seed=restart_seed(0, 1))
    assert np.array_equal(focused.optima[1].x, fresh.x)
    # Every search's optimum reaches the judge (once: here they may coincide at the rest pose).
    judged = focused.candidates()
    assert judged[0].source == "optimum"
    assert all(any(np.array_equal(r.x, c.x) for c in judged) for r in focused.optima)
    # restarts=1: the same numbers as the plain joint search.
    for a, b in zip(plain, deform_placements(solving.placements, OPTIMIZERS.create("pso"), solving.termination, seed=0, archive=8, restarts=1)):
        assert np.array_equal(a.result.x, b.result.x) and a.result.nfev == b.result.nfev and not b.optima


def test_the_slicer_picks_the_placement_that_gets_the_second_half(mushroom):
    """With a slicer the budget's second half goes to the placement the slicer prefers at its
    first turn, not the proxy's: here the last placement, whatever the objective says."""
    from supportless.experiments.joint import most_promising

    solving, outcomes = _solved_placements(mushroom)
    rests = [o.placement.problem.deform(o.alone.x)[0] for o in outcomes]
    slicer = PlacementSlicer(rests, alone=[10.0, 9.0, 8.0], deformed=[7.0, 6.0, 2.0])
    assert most_promising(outcomes, slicer) is outcomes[2]
    assert slicer.calls == [(6, 1)]  # the shape as given, the two turns alone, the three optima: one turn
    evaluations = [o.result.nfev for o in deform_placements(
        solving.placements, OPTIMIZERS.create("pso"), solving.termination, seed=0, archive=8, slice_fn=slicer)]
    assert evaluations == [150, 150, 600]


def test_a_turn_worse_alone_but_best_once_deformed_is_found(mushroom):
    """The case the sequential search misses: turn 2 needs more support alone than turn 1,
    and less than anything once deformed."""
    solving, outcomes = _solved_placements(mushroom)
    rests = [o.placement.problem.deform(o.alone.x)[0] for o in outcomes]
    slicer = PlacementSlicer(rests, alone=[10.0, 5.0, 6.0], deformed=[9.0, 4.0, 1.0])
    index, selection = judge_placements(outcomes, top_k=4, slice_fn=slicer, turns=4, finalists=2)
    assert outcomes[index].placement.label == "turn 2" and selection.judged_by == "slicer"
    assert selection.chosen.slicer_support_mm == 1.0 and selection.chosen.source.startswith("turn 2: ")
    # The reference is the shape as given, last; the chosen placement alone is sliced at every turn too.
    assert selection.candidates[-1].source == "rest" and selection.candidates[-1].slicer_support_mm == 10.0
    alone = next(c for c in selection.candidates if c.source == "turn 2")
    assert alone.slicer_support_mm == 6.0
    listed = [o.as_dict(UP) for o in outcomes]
    assert [p["label"] for p in listed] == ["as given", "turn 1", "turn 2"]
    assert [p["alone"]["slicer_support_mm"] for p in listed] == [10.0, 5.0, 6.0]
    assert [p["deformed"]["slicer_support_mm"] for p in listed][1:] == [4.0, 1.0]
    # The shape as given's best deformation may have been stepped back to its rest (then it reads as alone).
    given_best = outcomes[0].best_deformed()
    assert listed[0]["deformed"]["slicer_support_mm"] == slicer.value(outcomes[0].placement.problem.deform(given_best.x)[0])
    # Every candidate stayed within its placement's limits.
    from supportless.framework.problems.limits import within

    for o in outcomes:
        for c in o.deformed:
            assert within(o.placement.problem.limits, c.limits)


def test_where_nothing_beats_the_shape_as_given_it_is_returned(mushroom):
    _, outcomes = _solved_placements(mushroom, count=2, budget=400)
    rests = [o.placement.problem.deform(o.alone.x)[0] for o in outcomes]
    index, selection = judge_placements(outcomes, top_k=4, slice_fn=PlacementSlicer(rests, [1.0, 2.0], [3.0, 3.0]), turns=2, finalists=2)
    assert outcomes[index].placement.is_given and selection.chosen is selection.candidates[-1]
    assert selection.chosen.source == "rest" and "the shape as given" in selection.note
    # Without a slicer the least objective over every placement's candidates is returned.
    _, outcomes = _solved_placements(mushroom, count=2, budget=400)
    index, selection = judge_placements(outcomes, top_k=4, slice_fn=None, turns=4, finalists=2)
    best = min((c.objective for o in outcomes for c in [o.alone, *o.deformed]))
    assert selection.judged_by == "objective" and selection.chosen.objective == best


# ---------------------------------------------------------------- the console script


@pytest.fixture(scope="module")
def default_figure(tmp_path_factory, app_env):
    from conftest import SLICER_HINT, missing
    from supportless.experiments.measure.slicer import slicer_available

    if not slicer_available():
        missing(SLICER_HINT)
    out = tmp_path_factory.mktemp("joint") / "run"
    done = run_app(["run", "mesh=figure", "+experiment=pose", "budget=6000", "output.renders=false", f"hydra.run.dir={out}"], app_env, out.parent)
    assert done.returncode == 0, done.stderr[-3000:]
    return out, done.stdout


def test_the_default_mode_deforms_every_placement_and_keeps_the_best(default_figure):
    out, stdout = default_figure
    result = json.loads((out / "result.json").read_text())
    assert result["mode"] == "orient_deform" and result["config"]["orientation"]["candidates"] == 3
    placements = result["placements"]
    assert placements[0]["label"] == "as given" and placements[0]["turn"] == "kept upright" and len(placements) == 3
    assert sum(p["evaluations"] for p in placements) + result["orientation"]["evaluations"] == result["evaluations"] == 6000
    slicer = result["slicer"]
    given = slicer["before"]["slicer_support_mm"]
    assert placements[0]["alone"]["slicer_support_mm"] == pytest.approx(given)
    # The result needs no more support than the shape as given or any placement alone measured at every turn.
    after = slicer["after"]["slicer_support_mm"]
    assert after <= given
    for p in placements:
        if p["alone"]["turns_sliced"] == len(slicer["turns_deg"]):
            assert after <= p["alone"]["slicer_support_mm"] + 1e-9
    # The two shares add up to the whole reduction, and the summary line says them and the turn.
    a = slicer["after"]
    assert a["orientation_share"] + a["deformation_share"] == pytest.approx(a["slicer_support_reduction"])
    summary = next(line for line in stdout.splitlines() if line.startswith("figure /"))
    assert "the turn " in summary and "the deformation " in summary and " g" in summary and "placement: " in summary
    if result["orientation"]["turn"] != "kept upright":
        assert "mode=deform keeps the placement as given" in summary


def test_mode_deform_never_turns_the_part(tmp_path, app_env):
    out = tmp_path / "run"
    done = run_app(["run", "mesh=cantilever", "mode=deform", "budget=600", "select.slicer_top_k=0", "output.renders=false",
                    f"hydra.run.dir={out}"], app_env, tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads((out / "result.json").read_text())
    assert result["mode"] == "deform" and result.get("orientation") is None and result["placements"] is None
    import trimesh

    rest = trimesh.load(out / "rest.stl", force="mesh")
    deformed = trimesh.load(out / "deformed.stl", force="mesh")
    # Within the default 5 % Hausdorff (no turn), measured on the written files.
    assert np.abs(deformed.vertices - rest.vertices).max() <= 0.05 * np.linalg.norm(rest.extents) * (1 + 1e-4)


def _box_stl(path, size):
    import trimesh

    trimesh.creation.box(extents=(size, 0.6 * size, 0.4 * size)).export(path)
    return path


def test_a_file_is_printed_at_its_own_size(tmp_path, app_env):
    part = _box_stl(tmp_path / "block.stl", 20.0)
    out = tmp_path / "own"
    done = run_app(["run", str(part), "mode=deform", "budget=200", "select.slicer_top_k=0", "output.renders=false",
                    f"hydra.run.dir={out}"], app_env, tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads((out / "result.json").read_text())
    assert result["config"]["printer"]["size_mm"] is None and result["printer"]["size_mm"] == pytest.approx(20.0)
    assert "printer.size_mm=" not in done.stdout + done.stderr
    # An explicit size wins (a built-in shape prints at 50 mm: test_configs).
    out = tmp_path / "given"
    done = run_app(["run", str(part), "printer.size_mm=35", "mode=deform", "budget=200", "select.slicer_top_k=0",
                    "output.renders=false", f"hydra.run.dir={out}"], app_env, tmp_path)
    assert done.returncode == 0 and json.loads((out / "result.json").read_text())["printer"]["size_mm"] == 35.0


@pytest.mark.parametrize("size", [0.05, 2000.0])
def test_a_file_of_an_implausible_size_gets_one_line_naming_the_override(tmp_path, app_env, size):
    part = _box_stl(tmp_path / "block.stl", size)
    out = tmp_path / "run"
    done = run_app(["run", str(part), "mode=deform", "budget=100", "select.slicer_top_k=0", "output.renders=false",
                    "output.metrics=false", f"hydra.run.dir={out}"], app_env, tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = [line for line in (done.stdout + done.stderr).splitlines() if "printer.size_mm=" in line]
    assert len(lines) == 1 and f"{size:.4g}" in lines[0]


def test_the_slicer_reaches_a_file_at_its_own_size(tmp_path, prusa_slicer):
    """The judge's scale: the shape as given's largest extent at size_mm, so a file at its own
    size is sliced at scale 1, and a turned shape at the same scale as the shape as given."""
    from supportless.experiments.measure import slicer as slicer_module
    from supportless.experiments.measure.slicer_judge import support_judge

    seen = []
    original = slicer_module.slice_meshes

    def spy(meshes, up, alpha_max, **kwargs):
        seen.append(kwargs.get("scale"))
        return original(meshes, up, alpha_max, **kwargs)

    V = np.array([[0, 0, 0], [20, 0, 0], [0, 10, 0], [0, 0, 8]], float)
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    try:
        slicer_module.slice_meshes = spy
        fn = support_judge(UP, 45.0, 20.0, reference=V)
        # Turned 45 degrees about z its axis-aligned extent grows (about 21.4 against 20): first in
        # the call, it would set a scale below 1 without the reference.
        turned = V @ rotation_matrices(np.radians([[0.0, 0.0, 45.0]]), 3)[0].T
        assert np.ptp(turned, axis=0).max() > 21.0
        fn([(turned, F), (V, F)], [0.0])
    finally:
        slicer_module.slice_meshes = original
    assert seen == [pytest.approx(1.0)]
