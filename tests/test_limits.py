"""Distortion limits: batched constraint values against closed forms and brute force,
the step-back on the written result, and constrained optimisation by every optimizer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from supportless.framework.problems.energy import DeformationBatch
from supportless.framework.errors import ConfigError
from supportless.framework.problems.limits import (
    ElementGauge,
    Limits,
    LimitSet,
    aligned_deviation,
    enclosed_volumes,
    measure_result,
    step_back,
    within,
)
from supportless.framework.problems.pipeline import build_problem, prepare
from supportless.framework.problems.problem import OutputSurface, Problem
from supportless.framework.registry import ENERGIES, OPTIMIZERS
from supportless.framework.rigging.skinning import rotation_matrices
from supportless.optimizers import NLOPT_ALGORITHMS, Termination, minimize
from supportless.optimizers.constraints import PENALTY, best_index, better, penalised, ranks

from solids import box_union, make_context, rigid_parameters, tee


def _limit_set(solid, points, limits=Limits()):
    context = make_context(solid, points)
    overlap = ENERGIES.create("intersection", context)
    return context, LimitSet(context, limits, overlap=overlap)


class _FixedBatch(DeformationBatch):
    """A batch whose deformed volume vertices are given directly (any map, not only LBS)."""

    def __init__(self, context, volume_vertices):
        super().__init__(context, np.zeros((len(volume_vertices), context.rig.num_parameters)))
        self.__dict__["volume_vertices"] = np.asarray(volume_vertices, float)
        self.__dict__["surface_vertices"] = self.volume_vertices[:, context.rig.surface_vertex_ids]


@pytest.fixture(scope="module")
def tee_limits():
    solid = tee(3)
    return (solid,) + _limit_set(solid, [[0, 0, 1], [-1.5, 0, 2.5], [1.5, 0, 2.5]])


def test_a_rigid_motion_is_on_no_limit(tee_limits):
    solid, context, limits = tee_limits
    R = rotation_matrices(np.array([[0.3, -0.5, 1.1]]), 3)[0]
    moved = solid.vertices @ R.T + np.array([2.0, -1.0, 0.5])
    measured = limits.measure(_FixedBatch(context, moved[None]))
    assert measured["hausdorff"][0] == pytest.approx(0.0, abs=1e-12)
    assert measured["volume"][0] == pytest.approx(0.0, abs=1e-12)
    assert measured["stretch"][0] == pytest.approx(0.0, abs=1e-12)
    assert measured["inverted"][0] == pytest.approx(-1.0, abs=1e-12)
    assert measured["overlap"][0] == 0.0
    # Through the skinning too: parameters that move every handle alike.
    x = rigid_parameters(context.rig.handles.centroids, [0.2, 0.1, -0.3], [0.5, 0.0, 0.2])
    c = limits(DeformationBatch(context, x[None]))
    assert np.all(c[0, [0, 1, 2]] == pytest.approx(-1.0, abs=1e-9))


def test_a_uniform_scale_gives_the_analytic_volume_deviation_and_stretch(tee_limits):
    solid, context, limits = tee_limits
    centre = solid.vertices[np.unique(solid.boundary)].mean(axis=0)
    for s in (0.9, 1.05):
        scaled = centre + s * (solid.vertices - centre)
        m = limits.measure(_FixedBatch(context, scaled[None]))
        assert m["volume"][0] == pytest.approx(abs(s**3 - 1), rel=1e-12)
        assert m["stretch"][0] == pytest.approx(abs(s - 1), rel=1e-12)
        # Kabsch of a scaled copy is the identity about the surface centroid.
        surface = solid.vertices[context.rig.surface_vertex_ids]
        expected = abs(s - 1) * np.linalg.norm(surface - surface.mean(axis=0), axis=1).max() / solid.diagonal
        assert m["hausdorff"][0] == pytest.approx(expected, rel=1e-9)
        assert m["inverted"][0] == pytest.approx(-(s**3), rel=1e-12)


def test_a_shear_gives_the_strain_of_every_edge_by_brute_force(tee_limits):
    solid, context, limits = tee_limits
    F = np.array([[1.0, 0.3, 0.0], [0.0, 1.0, 0.0], [0.1, 0.0, 0.95]])
    sheared = solid.vertices @ F.T
    strain = limits.measure(_FixedBatch(context, sheared[None]))["stretch"][0]
    worst = 0.0
    for tet in solid.elements:  # per element, per edge: an independent loop
        for i in range(4):
            for j in range(i + 1, 4):
                e = solid.vertices[tet[i]] - solid.vertices[tet[j]]
                worst = max(worst, abs(np.linalg.norm(F @ e) / np.linalg.norm(e) - 1))
    assert strain == pytest.approx(worst, rel=1e-12)
    sigma = np.linalg.svd(F, compute_uv=False)
    assert strain <= max(sigma.max() - 1, 1 - sigma.min()) + 1e-12


def test_an_inverted_element_breaks_the_inversion_limit(tee_limits):
    solid, context, limits = tee_limits
    gauge = ElementGauge(solid.vertices, solid.elements)
    flipped = solid.vertices.copy()
    flipped[:, 2] *= -1.0  # a mirror: every element inverted, volume ratio -1
    strain, flattest = gauge(flipped[None])
    assert flattest[0] == pytest.approx(-1.0)
    vertex = solid.elements[0, 0]
    dented = solid.vertices.copy()
    tet = solid.vertices[solid.elements[0]]
    # Push one corner through the opposite face: that element's ratio by numpy's det.
    face_centre = tet[1:].mean(axis=0)
    dented[vertex] = face_centre + 0.5 * (face_centre - tet[0])
    ratios = np.linalg.det(np.stack([dented[solid.elements[:, k]] - dented[solid.elements[:, 0]] for k in (1, 2, 3)], -1)) / np.linalg.det(
        np.stack([solid.vertices[solid.elements[:, k]] - solid.vertices[solid.elements[:, 0]] for k in (1, 2, 3)], -1)
    )
    assert gauge(dented[None])[1][0] == pytest.approx(ratios.min(), rel=1e-12)
    assert ratios.min() < 0
    assert limits(_FixedBatch(context, dented[None]))[0, limits.names.index("inverted")] > 0


def test_two_overlapping_parts_break_the_overlap_limit():
    solid = box_union([((0, 0, 0), (1, 1, 1)), ((2, 0, 0), (3, 1, 1))])
    context, limits = _limit_set(solid, [[0.5, 0.5, 0.5], [2.5, 0.5, 0.5]])
    moved = solid.vertices.copy()
    right = moved[:, 0] > 1.5
    moved[right, 0] -= 1.5  # the right cube now overlaps the left by half of its volume
    value = limits.measure(_FixedBatch(context, moved[None]))["overlap"][0]
    assert value == pytest.approx(0.5 / 2.0, rel=0.02)  # half a unit cube of two
    assert limits(_FixedBatch(context, moved[None]))[0, limits.names.index("overlap")] > 0


def test_aligned_deviation_against_a_second_kabsch():
    rng = np.random.default_rng(3)
    rest = rng.normal(size=(40, 3))
    R = rotation_matrices(np.array([[0.4, 0.2, -0.7]]), 3)[0]
    deformed = rest @ R.T + 0.05 * rng.normal(size=rest.shape) + 3.0
    from scipy.spatial.transform import Rotation

    mirrored = rest * np.array([-1.0, 1.0, 1.0])  # the best orthogonal map is a reflection: Kabsch must not take it
    for target in (deformed, mirrored):
        # scipy aligns centred point sets by the same least-squares criterion, with a proper rotation.
        a, b = rest - rest.mean(0), target - target.mean(0)
        rotation, _ = Rotation.align_vectors(b, a)
        expected = np.linalg.norm(b - rotation.apply(a), axis=1).max()
        assert aligned_deviation(rest, target[None])[0] == pytest.approx(expected, rel=1e-9)
    assert aligned_deviation(rest, mirrored[None])[0] > 0.1


def test_volumes_match_the_elements():
    solid = tee(3)
    surface = solid.vertices
    assert enclosed_volumes(surface[None], solid.boundary)[0] == pytest.approx(solid.volume, rel=1e-12)


def test_limits_are_validated_and_can_be_switched_off():
    with pytest.raises(ConfigError, match="hausdorff = -0.1 is not a positive number"):
        Limits(hausdorff=-0.1)
    assert Limits.none().active == ()
    assert Limits(volume=None, inverted=False).active == ("hausdorff", "stretch", "overlap")


# --------------------------------------------------------------------------- feasibility rules


def test_feasibility_rules_order():
    f = np.array([3.0, 1.0, 2.0, 0.5, 0.1])
    v = np.array([0.0, 0.0, 0.5, 0.2, 0.2])
    # feasible first (by f), then by violation, then by f.
    assert list(np.argsort(ranks(f, v))) == [1, 0, 4, 3, 2]
    assert best_index(f, v) == 1
    assert better(np.array([5.0]), np.array([0.0]), np.array([0.0]), np.array([1e-9]))[0]
    assert not better(np.array([0.0]), np.array([0.1]), np.array([9.0]), np.array([0.0]))[0]
    assert penalised(np.array([1.0, 1.0]), np.array([0.0, 0.5]))[1] == 1.0 + PENALTY * 1.5


class _Ball:
    """min sum(x) subject to |x|^2 <= 1: the optimum -sqrt(k) lies on the boundary."""

    def __init__(self, k):
        self.k = k

    def __call__(self, X):
        return X.sum(axis=1)

    def evaluate_constrained(self, X):
        return X.sum(axis=1), {"sum": X.sum(axis=1)}, (np.einsum("pi,pi->p", X, X) - 1.0)[:, None]


def test_pso_finds_the_constrained_optimum_on_the_boundary():
    k = 5
    result = minimize(_Ball(k), -2 * np.ones(k), 2 * np.ones(k), "pso", termination=Termination(max_evaluations=12_000), seed=0)
    assert result.feasible and np.dot(result.x, result.x) <= 1.0
    assert result.fun == pytest.approx(-math.sqrt(k), abs=1e-3)


def _every_optimizer():
    for name in OPTIMIZERS.names():
        if name == "nlopt":
            yield from (("nlopt", {"algorithm": a}) for a in NLOPT_ALGORITHMS)
        else:
            yield name, {}


@pytest.mark.parametrize("name, options", list(_every_optimizer()), ids=lambda v: v if isinstance(v, str) else v.get("algorithm", ""))
def test_every_registered_optimizer_returns_a_feasible_point(name, options):
    k = 4
    # Start outside the feasible set's interior bias: the box is mostly infeasible.
    result = minimize(_Ball(k), -2 * np.ones(k), 2 * np.ones(k), name, termination=Termination(max_evaluations=2_000), seed=1, **options)
    assert result.feasible, (name, options, result.violation)
    assert np.dot(result.x, result.x) <= 1.0 + 1e-12
    assert result.fun < 0.0  # better than the rest pose, which is feasible


def test_a_constrained_pso_run_resumes_bit_identically(tmp_path):
    from supportless.optimizers import CheckpointWriter, load_checkpoint, resume

    k = 4
    lower, upper = -2 * np.ones(k), 2 * np.ones(k)
    full = minimize(_Ball(k), lower, upper, "pso", termination=Termination(max_evaluations=1_500), seed=4)
    path = tmp_path / "c.pkl"
    minimize(_Ball(k), lower, upper, "pso", termination=Termination(max_evaluations=1_500, max_iterations=20), seed=4,
             callbacks=[CheckpointWriter(path, every=20)])
    checkpoint = load_checkpoint(path)
    assert checkpoint.state.best_violations is not None
    resumed = resume(_Ball(k), checkpoint, termination=Termination(max_evaluations=1_500))
    assert resumed.nfev == full.nfev and np.array_equal(resumed.x, full.x) and resumed.fun == full.fun


def test_an_optimizer_without_constraint_handling_sees_penalised_values():
    from supportless.optimizers.optimizer import Optimizer

    seen = []

    class Grid(Optimizer):
        registry_name = "grid"

        def _search(self, run, state):
            X = np.array([[0.0, 0.0], [0.5, 0.5], [2.0, 0.0]])
            seen.append(run.evaluate(X))
            run.end_iteration(None, 0.0)
            return None

    result = Grid().minimize(_Ball(2), -2 * np.ones(2), 2 * np.ones(2), termination=Termination(max_evaluations=3))
    values = seen[0]
    assert values[:2].tolist() == [0.0, 1.0]
    assert values[2] == pytest.approx(2.0 + PENALTY * (1.0 + 3.0))
    # The best kept is the best feasible point, not the penalised minimum.
    assert result.x.tolist() == [0.0, 0.0] and result.feasible


# --------------------------------------------------------------------------- problems and the written result


@pytest.fixture(scope="module")
def mushroom():
    return prepare("builtin:mushroom")


def test_problem_constraints_come_from_one_batch_and_the_rest_is_feasible(mushroom):
    problem = build_problem(mushroom, limits=Limits())
    assert problem.constraint_names == ("hausdorff", "volume", "stretch", "inverted", "overlap")
    rng = np.random.default_rng(0)
    X = rng.uniform(problem.lower, problem.upper, (6, problem.num_parameters))
    X[0] = 0.0
    total, terms, c = problem.evaluate_constrained(X)
    assert np.array_equal(total, problem.evaluate(X))
    assert np.array_equal(c, problem.violations(X))
    assert np.all(c[0] < 0)
    # The overlap limit and the intersection term read one ray cast.
    batch = problem.batch(X)
    problem.energy.evaluate_terms(batch)
    cached = dict(batch._memo)
    problem.limits(batch)
    assert batch._memo.keys() == cached.keys()


def test_the_step_back_keeps_the_limits_when_the_proxy_disagrees(mushroom):
    problem = build_problem(mushroom, limits=Limits(hausdorff=0.02, volume=0.005))
    k = problem.num_parameters
    result = minimize(problem, problem.lower, problem.upper, "pso", termination=Termination(max_evaluations=1_500), seed=0)
    assert result.feasible
    # A written surface that follows other handles than the proxy does (its weight
    # columns rolled by one): what the proxy kept, it breaks.
    output = problem.output
    weights = np.roll(output.weights, 1, axis=1)
    skewed = Problem(problem.context, problem.energy, problem.lower, problem.upper,
                     OutputSurface(output.vertices, output.faces, weights), limits=problem.limits)
    found = measure_result(skewed, result.x)
    assert not within(skewed.limits, found)
    stepped = step_back(skewed, result.x)
    assert 0.0 < stepped.t < 1.0
    assert within(skewed.limits, stepped.measured)
    assert within(skewed.limits, measure_result(skewed, stepped.x))
    assert np.allclose(stepped.x, stepped.t * result.x)
    # And the real problem keeps its proxy's limits on the written surface at once or after a step back.
    real = step_back(problem, result.x)
    assert within(problem.limits, real.measured)


def test_measured_hausdorff_bounds_the_point_to_surface_distance(mushroom):
    from supportless.experiments.measure.distortion import hausdorff_after_alignment

    problem = build_problem(mushroom, limits=Limits())
    rng = np.random.default_rng(5)
    for _ in range(3):
        x = 0.3 * rng.uniform(problem.lower, problem.upper)
        bound = measure_result(problem, x)["hausdorff"]
        rest_V, faces = problem.rest()
        _, relative = hausdorff_after_alignment(rest_V, problem.deform(x)[0], faces)
        assert relative <= bound + 1e-12
        assert bound > 0


# --------------------------------------------------------------------------- the archive of candidates


def test_the_archive_keeps_the_best_distinct_feasible_points_by_brute_force():
    from supportless.optimizers import Archive

    rng = np.random.default_rng(7)
    k = 3
    lower, upper = -np.ones(k), np.ones(k)
    archive = Archive(lower, upper, size=5, radius=0.1)
    offered = []
    for _ in range(20):
        X = rng.uniform(lower, upper, (30, k))
        f = X.sum(axis=1)
        v = np.maximum(np.einsum("pi,pi->p", X, X) - 1.0, 0.0)
        archive.update(X, f, v)
        offered += [(fv, x) for fv, x, vv in zip(f, X, v) if vv == 0]
    values = np.array(archive.values)
    points = np.array(archive.points)
    assert len(archive) == 5 and np.all(np.diff(values) >= 0)
    # The best feasible point offered heads it; every point was offered and feasible.
    best_value, best_x = min(offered, key=lambda t: t[0])
    assert values[0] == best_value and np.array_equal(points[0], best_x)
    assert all(any(np.array_equal(p, x) and fv == v for fv, x in offered) for p, v in zip(points, values))
    # Distinct: pairwise normalised distances at least the radius (brute force).
    for i in range(len(points)):
        for j in range(i):
            assert np.linalg.norm((points[i] - points[j]) / 2.0) / np.sqrt(k) >= 0.1


def test_a_run_fills_its_archive_and_a_resume_continues_it(tmp_path):
    from supportless.optimizers import Archive, CheckpointWriter, load_checkpoint, resume

    k = 4
    lower, upper = -2 * np.ones(k), 2 * np.ones(k)
    full = minimize(_Ball(k), lower, upper, "pso", termination=Termination(max_evaluations=1_500), seed=4, archive=Archive(lower, upper, size=8))
    assert len(full.archive) == 8 and full.archive.values[0] == full.fun
    assert np.array_equal(full.archive.points[0], full.x)
    path = tmp_path / "c.pkl"
    minimize(_Ball(k), lower, upper, "pso", termination=Termination(max_evaluations=1_500, max_iterations=20), seed=4,
             callbacks=[CheckpointWriter(path, every=20)], archive=Archive(lower, upper, size=8))
    resumed = resume(_Ball(k), load_checkpoint(path), termination=Termination(max_evaluations=1_500))
    again = minimize(_Ball(k), lower, upper, "pso", resume=load_checkpoint(path), termination=Termination(max_evaluations=1_500),
                     archive=Archive(lower, upper, size=8))
    assert again.archive.values == full.archive.values
    assert resumed.fun == full.fun


def test_an_interrupt_inside_a_compiled_kernel_is_an_interrupted_run():
    # A signal handler raising while numba runs reaches Python as a SystemError with the
    # KeyboardInterrupt chained (seen with SIGTERM in the limits' kernel): the run keeps its best.
    from supportless.optimizers import Status

    calls = {"n": 0}

    class Interrupted(_Ball):
        def evaluate_constrained(self, X):
            calls["n"] += 1
            if calls["n"] == 3:
                try:
                    raise KeyboardInterrupt("signal 15")
                except KeyboardInterrupt as stop:
                    raise SystemError("<numba kernel> returned a result with an exception set") from stop
            return super().evaluate_constrained(X)

    result = minimize(Interrupted(3), -2 * np.ones(3), 2 * np.ones(3), "pso", termination=Termination(max_evaluations=3_000), seed=0)
    assert result.status == Status.INTERRUPTED and result.nfev == 60 and result.feasible
