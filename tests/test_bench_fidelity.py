"""The fidelity benchmark: its shapes keep the default limits, its statistics match
hand-computed values, and its meshes resolve to files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from conftest import SHARED_MESHES, missing


@pytest.fixture(scope="module")
def mushroom_problem():
    from supportless.framework.problems.energy import Printer
    from supportless.framework.problems.limits import Limits
    from supportless.framework.problems.pipeline import build_problem, prepare

    prepared = prepare("builtin:mushroom")
    printer = Printer((0.0, 0.0, 1.0), 45.0)
    return prepared, printer, build_problem(prepared, printer=printer, limits=Limits())


def _within_both(problem, x) -> bool:
    """Independent of the sampler's own bookkeeping: the proxy's constraint values and the
    written result's limits, measured afresh."""
    from supportless.framework.problems.limits import measure_result, within

    proxy = problem.violations(np.asarray(x)[None])[0]
    return bool(np.all(proxy <= 0.0)) and within(problem.limits, measure_result(problem, np.asarray(x)))


def test_random_shapes_keep_every_limit_and_are_labelled(mushroom_problem):
    from benchmarks.fidelity_shapes import MAGNITUDES, random_shapes

    _, _, problem = mushroom_problem
    shapes = random_shapes(problem, 2, seed=3)
    assert [s.source for s in shapes] == ["rest"] + [f"random-m{m:g}" for m in MAGNITUDES for _ in range(2)]
    assert np.array_equal(shapes[0].x, problem.rest_point()) and shapes[0].t == 1.0
    for shape in shapes:
        assert _within_both(problem, shape.x), shape.label
        assert 0.0 <= shape.t <= 1.0
    # The full box breaks the 5 % Hausdorff / 1 % volume limits: those draws were stepped back
    # (towards the rest, not replaced): the point is t times the draw, and still moves.
    stepped = [s for s in shapes if s.t < 1.0]
    assert stepped, "no draw was stepped back: the test no longer exercises the step-back"
    assert all(np.linalg.norm(s.x) > 0 for s in stepped if s.t > 0)


def test_step_into_limits_keeps_a_feasible_point_and_scales_an_infeasible_one(mushroom_problem):
    from benchmarks.fidelity_shapes import step_into_limits

    _, _, problem = mushroom_problem
    rest = problem.rest_point()
    far = problem.upper.copy()  # every handle turned and moved to the box's corner
    X, t, measured = step_into_limits(problem, np.array([rest, far]))
    assert t[0] == 1.0 and np.array_equal(X[0], rest)
    assert 0.0 <= t[1] < 1.0 and np.allclose(X[1], t[1] * far)
    assert _within_both(problem, X[1])
    assert set(measured[1]) == set(problem.limits.names)


def test_optimizer_shapes_keep_every_limit(mushroom_problem):
    from benchmarks.fidelity_shapes import distinct, optimizer_shapes

    prepared, printer, problem = mushroom_problem
    for energy in ("default", "support"):
        shapes = optimizer_shapes(prepared, printer, energy, seeds=[0], evaluations=60, swarm_size=10, log=lambda *_: None)
        assert shapes and all(s.source == f"pso-{energy}" for s in shapes)
        assert len({s.label for s in shapes}) == len(shapes)
        for shape in distinct(shapes):
            assert _within_both(problem, shape.x), shape.label


def test_support_preset_is_the_configured_one():
    """The `support` energy preset as experiments/conf/energy/support.yaml gives it."""
    from omegaconf import OmegaConf

    from benchmarks.fidelity_shapes import energy_terms
    from conftest import ROOT

    conf = OmegaConf.load(ROOT / "experiments" / "conf" / "energy" / "support.yaml")
    expected = {name: float(term.weight) for name, term in conf.terms.items() if term.enabled}
    assert {t.name: t.weight for t in energy_terms("support")} == expected
    with pytest.raises(ValueError, match="unknown energy preset"):
        energy_terms("nope")


def test_statistics_against_hand_computed_values():
    from benchmarks.fidelity_tables import calibration, proxy_statistics

    slicer = np.array([10.0, 20.0, 40.0, 30.0, math.nan])
    # d = rank differences (0, 0, 1, -1): rho = 1 - 6 * 2 / (4 * 15) = 0.8;
    # pairs: 5 concordant, 1 discordant: tau = 4 / 6.
    stats = proxy_statistics(np.array([1.0, 2.0, 3.0, 4.0, 5.0]), slicer, factor=10.0)
    assert stats["n"] == 4
    assert stats["rho"] == pytest.approx(0.8)
    assert stats["tau"] == pytest.approx(4 / 6)
    assert stats["regret"] == 0.0  # the proxy's best (10) is the slicer's best
    # |10 x - s| / s = 0, 0, 10/40, 10/30: the median is the mean of the middle two (0 and 1/4)
    assert stats["median_error"] == pytest.approx(0.5 * (0.0 + 0.25))
    reversed_stats = proxy_statistics(np.array([4.0, 3.0, 2.0, 1.0, 0.0]), slicer)
    assert reversed_stats["rho"] == pytest.approx(-0.8)
    assert reversed_stats["regret"] == pytest.approx(30.0 / 10.0 - 1.0)  # it picks the 30 mm shape
    assert "median_error" not in reversed_stats
    from scipy.stats import spearmanr

    rng = np.random.default_rng(1)
    a, b = rng.random(9), rng.random(9)
    assert proxy_statistics(a, b)["rho"] == pytest.approx(spearmanr(a, b).statistic)
    rows = [{"slicer_mm": s, "support": v} for s, v in [(10.0, 2.0), (30.0, 10.0), (math.nan, 1.0), (8.0, 0.0)]]
    assert calibration(rows, "support") == pytest.approx(np.median([5.0, 3.0]))


def test_goal_lines_say_whether_the_goal_holds():
    from benchmarks.fidelity_tables import goal_lines

    good = {"rho": 0.95, "tau": 0.8, "regret": 0.0, "median_error": 0.05}
    bad = {"rho": 0.6, "tau": 0.4, "regret": 0.2, "median_error": 0.3}
    assert "the goal holds" in goal_lines({"a": {"support": good}, "b": {"support": good}}, "support")
    line = goal_lines({"a": {"support": good}, "b": {"support": bad}}, "support")
    assert "does NOT hold" in line and "rho >= 0.9 on 1 of 2 meshes (a)" in line


def test_markdown_from_rows_reports_optimizer_points_apart():
    from benchmarks.fidelity_tables import PROXIES, markdown

    rng = np.random.default_rng(0)
    rows = []
    for i, source in enumerate(["rest"] + ["random-m1"] * 4 + ["pso-default"] * 4 + ["pso-support"] * 3):
        slicer = 100.0 + 10.0 * i
        row = {"mesh": "m", "shape": f"s{i}", "source": source, "slicer_mm": slicer, "support_seconds": 1e-3}
        row.update({p: slicer + rng.random() for p in PROXIES})
        rows.append(row)
    text = markdown(rows, "note", {"x": "MeshError: cannot"})
    assert "- x: MeshError: cannot" in text
    assert "| m | 12 / 7 |" in text  # all shapes / optimizer points
    assert "rest (mm)" in text and "| m | 100 |" in text


def test_every_mesh_case_resolves_to_a_file():
    from benchmarks.bench_fidelity import DEFAULT_MESHES
    from benchmarks.bench_outcome import CASES

    assert {"beetle", "ogre", "suzanne", "teapot", "cow", "fandisk", "bunny"} <= set(DEFAULT_MESHES)
    assert all(len(CASES[n].direction) == 3 for n in DEFAULT_MESHES)
    files = [case for case in CASES.values() if not case.spec.startswith("builtin:")]
    if not SHARED_MESHES.is_dir():
        missing(f"{SHARED_MESHES} is absent (tests read real meshes from ../shared/meshes, or set SUPPORTLESS_SHARED_MESHES)")
    for case in files:
        path = Path(case.spec)
        assert path.is_file(), f"{case.name}: {path} is not a file"
        assert np.isclose(np.linalg.norm(case.direction), 1.0), case.name


def test_turned_about_is_a_rigid_turn_about_the_print_direction():
    """The noise copies are the same geometry: heights along the print direction and every
    distance are kept, and a quarter turn about +z maps x to y (closed form)."""
    from scipy.spatial.distance import pdist

    from benchmarks.bench_fidelity import turned_about

    rng = np.random.default_rng(2)
    V = rng.random((20, 3))
    up = np.array([0.0, 1.0, 0.0])
    W = turned_about(V, up, 7.0)
    assert np.allclose(W @ up, V @ up)
    assert np.allclose(pdist(W), pdist(V))
    assert not np.allclose(W, V)
    quarter = turned_about(np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]), np.array([0.0, 0.0, 1.0]), 90.0)
    assert np.allclose(quarter, [[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])


def test_the_slicers_noise_floor_is_its_agreement_with_itself_over_the_turns():
    from benchmarks.fidelity_tables import noise_floor

    rng = np.random.default_rng(3)
    true = rng.uniform(100.0, 200.0, 60)
    # No noise: the halves rank alike, and a proxy could reach rho 1.
    assert noise_floor([{"slicer_turns_mm": [v, v, v, v]} for v in true]) == (1.0, 1.0)
    # Only noise (one geometry): the halves do not agree, the ceiling is near 0.
    same = [{"slicer_turns_mm": list(150.0 + rng.normal(0.0, 10.0, 4))} for _ in true]
    half, ceiling = noise_floor(same)
    assert abs(half) < 0.35 and ceiling < 0.6
    # Between: Spearman-Brown on the halves' rho, then its square root.
    noisy = [{"slicer_turns_mm": list(v + rng.normal(0.0, 25.0, 4))} for v in true]
    half, ceiling = noise_floor(noisy)
    assert 0.2 < half < 0.95 and ceiling == pytest.approx(np.sqrt(2 * half / (1 + half)))
    # Too little to say: fewer than 3 shapes, or one turn each.
    assert all(np.isnan(noise_floor([{"slicer_turns_mm": [1.0, 2.0]}] * 2)))
    assert all(np.isnan(noise_floor([{"slicer_turns_mm": [v]} for v in true])))
