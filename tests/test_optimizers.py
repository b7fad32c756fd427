"""Tests of the optimizer interface, the particle swarm and the nlopt adapter.

References are independent of the code under test: hand-computed PSO steps,
reflections worked out on paper, brute-force loops for the ring topology, and
objectives that record what they were given and returned.
"""

from __future__ import annotations

import json
import math
import pickle

import numpy as np
import pytest

from supportless.framework.errors import ConfigError
from supportless.framework.registry import OPTIMIZERS
from supportless.optimizers import (
    NLOPT_ALGORITHMS,
    Bounds,
    CheckpointWriter,
    CountingObjective,
    HistoryWriter,
    ParticleSwarm,
    Status,
    Termination,
    load_checkpoint,
    minimize,
    resume,
    save_checkpoint,
)
from supportless.optimizers.pso import (
    BoundsHandling,
    Topology,
    apply_bounds,
    constriction_factor,
    initial_positions,
    neighbourhood_best,
    pso_step,
)

# --------------------------------------------------------------------------- fixtures


def configurations() -> list[tuple[str, dict]]:
    """Every registered optimizer, nlopt once per algorithm."""
    configs = []
    for name in OPTIMIZERS.names():
        if name == "nlopt":
            configs += [("nlopt", {"algorithm": a}) for a in NLOPT_ALGORITHMS]
        else:
            configs.append((name, {}))
    return configs


def config_id(config: tuple[str, dict]) -> str:
    name, options = config
    return options.get("algorithm", name)


CONFIGS = configurations()
DIM = 10
SHIFT = np.random.default_rng(7).uniform(-2.0, 2.0, DIM)
ROSENBROCK_OPTIMUM = np.random.default_rng(8).uniform(-1.0, 1.0, DIM)


class Recorder:
    """Batched objective that records every batch it evaluates (rows, values) itself."""

    def __init__(self, function, fail_at_call: int | None = None, interrupt_at_call: int | None = None):
        self.function = function
        self.fail_at_call = fail_at_call
        self.interrupt_at_call = interrupt_at_call
        self.calls = 0
        self.rows = 0
        self.batch_sizes: list[int] = []
        self.inputs: list[np.ndarray] = []
        self.values: list[np.ndarray] = []

    def __call__(self, X: np.ndarray) -> np.ndarray:
        self.calls += 1
        if self.calls == self.fail_at_call:
            raise RuntimeError("objective failed on purpose")
        if self.calls == self.interrupt_at_call:
            raise KeyboardInterrupt
        values = self.function(X)
        self.rows += X.shape[0]
        self.batch_sizes.append(X.shape[0])
        self.inputs.append(X)  # deliberately not copied: tests check the optimizer never reuses it
        self.values.append(np.array(values))
        return values

    def best(self) -> tuple[np.ndarray, float]:
        X = np.concatenate(self.inputs)
        F = np.concatenate(self.values)
        i = int(np.argmin(F))
        return X[i], float(F[i])


def shifted_sphere(X: np.ndarray) -> np.ndarray:
    return np.sum((X - SHIFT) ** 2, axis=1)


def shifted_rosenbrock(X: np.ndarray) -> np.ndarray:
    Z = X - ROSENBROCK_OPTIMUM + 1.0
    return np.sum(100.0 * (Z[:, 1:] - Z[:, :-1] ** 2) ** 2 + (1.0 - Z[:, :-1]) ** 2, axis=1)


class TwoTerms:
    """f = a + b with a = |x|^2 and b = sum(x); reports both terms."""

    def evaluate_terms(self, X):
        a = np.sum(X * X, axis=1)
        b = np.sum(X, axis=1)
        return a + b, {"a": a, "b": b}

    def __call__(self, X):
        return self.evaluate_terms(X)[0]


# Budgets and tolerances per method on the 10-D problems (seed 0). The tolerances
# are what each method reached with a margin (about 10x where the yardstick
# allows), so they guard against a method getting worse; that each is
# meaningful is checked against an independent yardstick, uniform random search
# with the same budget (SPHERE_MARGIN, ROSENBROCK_MARGIN below). ISRES, an
# evolution strategy, is slow on smooth problems and is given larger budgets.
SPHERE = {  # id -> (budget, tolerance on f)
    "pso": (5000, 1e-6),
    "LN_BOBYQA": (5000, 1e-10),
    "LN_COBYLA": (5000, 1e-10),
    "LN_NELDERMEAD": (5000, 1e-10),
    "LN_SBPLX": (5000, 1e-10),
    "GN_DIRECT_L": (5000, 1e-8),
    "GN_CRS2_LM": (5000, 1e-4),
    "GN_ISRES": (20000, 0.4),
    "G_MLSL_LDS": (5000, 1e-10),
    "G_MLSL": (5000, 1e-10),
}
ROSENBROCK = {
    "pso": (10000, 10.0),
    "LN_BOBYQA": (10000, 1e-8),
    "LN_COBYLA": (10000, 0.05),
    "LN_NELDERMEAD": (10000, 1e-8),
    "LN_SBPLX": (10000, 1.0),
    "GN_DIRECT_L": (10000, 26.0),  # deterministic: reaches 22.9 (a local basin) and stays
    "GN_CRS2_LM": (10000, 0.05),
    "GN_ISRES": (20000, 25.0),  # reaches 9.5 (33 with 10,000: too close to random search)
    "G_MLSL_LDS": (10000, 1e-6),
    "G_MLSL": (10000, 1e-6),
}
UNKNOWN_PLUGIN = (10000, 1e-2)  # an optimizer registered by a plugin gets a generic target
# Every stated tolerance must be this many times below the best value that uniform
# random search reaches with the same budget, for the luckiest of five seeds (the
# independent yardstick; test_stated_tolerances_beat_random_search_by_a_margin):
# otherwise the tolerance asserts nothing that no search at all would not pass.
SPHERE_MARGIN = 20.0
ROSENBROCK_MARGIN = 4.0


def random_search_best(objective, lower, upper, budget: int, seed: int = 0) -> float:
    """The best of ``budget`` uniform samples of the box: what no search at all achieves."""
    X = np.random.default_rng(seed).uniform(lower, upper, size=(budget, len(lower)))
    return float(objective(X).min())


def run(config, objective, lower, upper, budget, seed=0, **kwargs):
    name, options = config
    return minimize(
        objective, lower, upper, name, termination=Termination(max_evaluations=budget), seed=seed, **options, **kwargs
    )


# --------------------------------------------------------------------------- conformance


@pytest.mark.parametrize("config", CONFIGS, ids=config_id)
def test_sphere_reaches_tolerance_within_budget(config):
    budget, tolerance = SPHERE.get(config_id(config), UNKNOWN_PLUGIN)
    objective = Recorder(shifted_sphere)
    result = run(config, objective, -5.0 * np.ones(DIM), 5.0 * np.ones(DIM), budget)
    assert result.success
    assert result.fun <= tolerance
    # Random search with this budget gets 10-16 here; every method must be far below.
    assert result.fun <= 0.1 * random_search_best(shifted_sphere, -5.0 * np.ones(DIM), 5.0 * np.ones(DIM), budget)
    assert result.nfev == objective.rows <= budget
    # The reported best is the best the objective itself saw, at the reported x.
    x_seen, f_seen = objective.best()
    assert result.fun == f_seen
    np.testing.assert_array_equal(result.x, x_seen)
    assert shifted_sphere(result.x[None])[0] == result.fun


@pytest.mark.parametrize("config", CONFIGS, ids=config_id)
def test_shifted_rosenbrock_reaches_tolerance_within_budget(config):
    if config_id(config) not in ROSENBROCK:
        pytest.skip("no stated Rosenbrock tolerance for a plugin optimizer")
    budget, tolerance = ROSENBROCK[config_id(config)]
    objective = Recorder(shifted_rosenbrock)
    result = run(config, objective, -2.048 * np.ones(DIM), 2.048 * np.ones(DIM), budget)
    assert result.fun <= tolerance
    assert result.nfev == objective.rows <= budget
    # At least three times better than random search with the same budget (which gets 100-300 here).
    assert result.fun <= random_search_best(shifted_rosenbrock, -2.048 * np.ones(DIM), 2.048 * np.ones(DIM), budget) / 3.0


@pytest.mark.parametrize(
    "table, objective, half_width, margin",
    [(SPHERE, shifted_sphere, 5.0, SPHERE_MARGIN), (ROSENBROCK, shifted_rosenbrock, 2.048, ROSENBROCK_MARGIN)],
    ids=["sphere", "rosenbrock"],
)
def test_stated_tolerances_beat_random_search_by_a_margin(table, objective, half_width, margin):
    """The tolerances above were read off runs; this keeps each one meaningful: at
    least ``margin`` times below what random search with the same budget reaches
    (the best of five seeds), so that no method passes its test by chance."""
    lower, upper = -half_width * np.ones(DIM), half_width * np.ones(DIM)
    for name, (budget, tolerance) in table.items():
        luckiest = min(random_search_best(objective, lower, upper, budget, seed=seed) for seed in range(5))
        assert tolerance * margin <= luckiest, (name, tolerance, luckiest)


@pytest.mark.parametrize("config", CONFIGS, ids=config_id)
def test_budget_is_never_exceeded(config):
    budget = 437  # not a multiple of any swarm size
    objective = Recorder(shifted_rosenbrock)
    result = run(config, objective, -2.0 * np.ones(DIM), 2.0 * np.ones(DIM), budget)
    assert objective.rows == result.nfev <= budget
    if result.status != Status.CONVERGED:  # nlopt may stop earlier by itself
        assert result.nfev == budget
        assert result.status == Status.MAX_EVALUATIONS


@pytest.mark.parametrize("config", CONFIGS, ids=config_id)
def test_same_seed_same_result(config):
    lower, upper = -3.0 * np.ones(DIM), 3.0 * np.ones(DIM)
    # 2000 evaluations: enough for MLSL to get past its first local search (from x0).
    first = run(config, shifted_rosenbrock, lower, upper, 2000, seed=11)
    second = run(config, shifted_rosenbrock, lower, upper, 2000, seed=11)
    np.testing.assert_array_equal(first.x, second.x)
    assert first.fun == second.fun and first.nfev == second.nfev and first.nit == second.nit
    if not OPTIMIZERS.create(config[0], **config[1]).deterministic:
        # The best may come from a deterministic phase (MLSL's first local search
        # from x0): compare the points evaluated, not only the result.
        seeded = [Recorder(shifted_rosenbrock) for _ in range(2)]
        for seed, objective in zip((11, 12), seeded):
            run(config, objective, lower, upper, 2000, seed=seed)
        a, b = (np.concatenate(o.inputs) for o in seeded)
        assert a.shape != b.shape or not np.array_equal(a, b), "the seed has no effect"


@pytest.mark.parametrize("config", CONFIGS, ids=config_id)
def test_capabilities_are_declared(config):
    optimizer = OPTIMIZERS.create(config[0], **config[1])
    for capability in ("batched", "supports_resume", "is_global", "deterministic"):
        assert isinstance(getattr(optimizer, capability), bool)


@pytest.mark.parametrize("config", CONFIGS, ids=config_id)
def test_terms_at_best_and_json_result(config):
    objective = TwoTerms()
    result = run(config, objective, -np.ones(4), np.ones(4), 300)
    assert set(result.terms) == {"a", "b"}
    assert result.terms["a"] == pytest.approx(np.sum(result.x**2), rel=1e-12, abs=1e-15)
    assert result.terms["b"] == pytest.approx(np.sum(result.x), rel=1e-12, abs=1e-15)
    assert result.terms["a"] + result.terms["b"] == pytest.approx(result.fun, rel=1e-12, abs=1e-15)
    record = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert record["nfev"] == result.nfev and record["status"] == str(result.status)


# --------------------------------------------------------------------------- PSO: update, bounds, init


def test_pso_step_matches_hand_computation():
    X = np.array([[0.0, 0.0], [1.0, 2.0]])
    V = np.array([[1.0, -1.0], [0.0, 0.5]])
    P_best = np.array([[1.0, 1.0], [1.0, 2.0]])
    N_best = np.array([[2.0, 0.0]])
    r1 = np.array([[0.5, 0.5], [0.25, 1.0]])
    r2 = np.array([[1.0, 0.0], [0.5, 0.5]])
    # Particle 0: 0.5 [1, -1] + 2 [0.5, 0.5] [1, 1] + 1 [1, 0] [2, 0] = [3.5, 0.5]
    # Particle 1: 0.5 [0, 0.5] + 2 [0.25, 1] [0, 0] + 1 [0.5, 0.5] [1, -2] = [0.5, -0.75]
    X_new, V_new = pso_step(X, V, P_best, N_best, r1, r2, w=0.5, c1=2.0, c2=1.0)
    np.testing.assert_allclose(V_new, [[3.5, 0.5], [0.5, -0.75]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(X_new, [[3.5, 0.5], [1.5, 1.25]], rtol=0, atol=1e-15)
    # Velocity clamp at 1 per coordinate, and a constriction factor of 0.5.
    X_new, V_new = pso_step(X, V, P_best, N_best, r1, r2, w=0.5, c1=2.0, c2=1.0, v_max=np.array([1.0, 1.0]))
    np.testing.assert_allclose(V_new, [[1.0, 0.5], [0.5, -0.75]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(X_new, [[1.0, 0.5], [1.5, 1.25]], rtol=0, atol=1e-15)
    _, V_new = pso_step(X, V, P_best, N_best, r1, r2, w=0.5, c1=2.0, c2=1.0, chi=0.5)
    np.testing.assert_allclose(V_new, [[1.75, 0.25], [0.25, -0.375]], rtol=0, atol=1e-15)
    # Inputs are untouched (the step is pure).
    np.testing.assert_array_equal(X, [[0.0, 0.0], [1.0, 2.0]])
    np.testing.assert_array_equal(V, [[1.0, -1.0], [0.0, 0.5]])


def test_constriction_factor_closed_form():
    # Clerc and Kennedy: phi = 4.1 gives chi = 0.729843788...
    assert constriction_factor(2.05, 2.05) == pytest.approx(0.7298437881, rel=1e-9)


def test_tell_applies_the_step_with_the_generators_draws():
    pso = ParticleSwarm(swarm_size=6, inertia="constant", w=0.5, c1=1.5, c2=1.0, velocity_clamp=None, bounds="clip")
    bounds = Bounds.of(-10 * np.ones(3), 10 * np.ones(3))
    state = pso.init_state(bounds, seed=5)
    values = np.arange(6.0)[::-1]  # particle 5 is the best
    new = pso.tell(state, values, bounds, progress=0.0)
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = state.rng_state
    r1, r2 = rng.random((2, 6, 3))
    X = state.positions
    expected_V = 0.5 * state.velocities + 1.5 * r1 * (X - X) + 1.0 * r2 * (X[5] - X)
    np.testing.assert_allclose(new.velocities, expected_V, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(new.positions, X + expected_V, rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal(new.best_values, values)
    assert new.iteration == 1


def test_reflect_clip_random_by_hand():
    bounds = Bounds.of([0.0, -1.0], [1.0, 1.0])
    X = np.array([[1.25, 0.0], [-0.25, 3.5], [2.5, -1.0], [-1.5, 0.5]])
    V = np.ones_like(X)
    # Reflect: 1.25 -> 0.75; -0.25 -> 0.25; 3.5 -> (1 - 2.5 = -1.5) -> -0.5; 2.5 -> 0.5; -1.5 -> 0.5.
    Xr, Vr = apply_bounds(X, V, bounds, "reflect")
    np.testing.assert_allclose(Xr, [[0.75, 0.0], [0.25, -0.5], [0.5, -1.0], [0.5, 0.5]], atol=1e-15)
    np.testing.assert_array_equal(Vr, [[-1, 1], [-1, -1], [-1, 1], [-1, 1]])
    Xc, Vc = apply_bounds(X, V, bounds, "clip")
    np.testing.assert_array_equal(Xc, [[1.0, 0.0], [0.0, 1.0], [1.0, -1.0], [0.0, 0.5]])
    np.testing.assert_array_equal(Vc, [[0, 1], [0, 0], [0, 1], [0, 1]])
    Xs, Vs = apply_bounds(X, V, bounds, "random", np.random.default_rng(0))
    outside = (X < bounds.lower) | (X > bounds.upper)
    np.testing.assert_array_equal(Xs[~outside], X[~outside])  # inside coordinates untouched
    assert bounds.contains(Xs) and np.all(Vs[outside] == 0)


@pytest.mark.parametrize("strategy", list(BoundsHandling))
def test_non_finite_coordinates_come_back_inside(strategy):
    # A diverging swarm (inertia > 1, no velocity clamp) overflows to inf, and inf - inf is NaN:
    # NaN compares false against both bounds, so it must still count as outside.
    bounds = Bounds.of([0.0, -1.0, 2.0], [1.0, 1.0, 2.0])
    X = np.array([[np.inf, np.nan, 2.0], [-np.inf, 0.5, np.nan]])
    V = np.array([[np.inf, np.nan, 0.0], [-np.inf, 1.0, np.nan]])
    X_new, V_new = apply_bounds(X, V, bounds, strategy, np.random.default_rng(0))
    assert bounds.contains(X_new) and np.isfinite(V_new).all()
    assert X_new[1, 1] == 0.5 and V_new[1, 1] == 1.0  # a finite inside coordinate is untouched
    if strategy is not BoundsHandling.RANDOM:
        # +inf to the upper bound, -inf to the lower one, NaN to the middle, at rest.
        np.testing.assert_array_equal(X_new, [[1.0, 0.0, 2.0], [0.0, 0.5, 2.0]])
    seen = []

    def record(X):
        seen.append(np.isfinite(X).all())
        return np.sum(X**2, axis=1)

    pso = ParticleSwarm(swarm_size=10, inertia="constant", w=1.5, velocity_clamp=None, bounds=strategy)
    with np.errstate(over="ignore", invalid="ignore"):  # the velocities overflow on purpose
        pso.minimize(record, -np.ones(3), np.ones(3), termination=Termination(max_iterations=3000), seed=0)
    assert all(seen)


@pytest.mark.parametrize("strategy", list(BoundsHandling))
def test_bounds_strategy_keeps_every_particle_inside(strategy):
    # A fixed parameter (lower == upper) and a box excluding 0 (the rest pose is clipped).
    lower = np.array([-1.0, 0.5, 2.0, -3.0])
    upper = np.array([1.0, 0.5, 4.0, -1.0])
    bounds = Bounds.of(lower, upper)
    X = np.random.default_rng(1).normal(scale=20.0, size=(500, 4))
    X_new, _ = apply_bounds(X, np.ones_like(X), bounds, strategy, np.random.default_rng(2))
    assert bounds.contains(X_new)

    def inside_or_fail(X):
        assert np.all(X >= lower) and np.all(X <= upper), "an optimizer evaluated a point outside the box"
        return np.sum((X - 10.0) ** 2, axis=1)  # optimum outside the box: particles press on the bounds

    pso = ParticleSwarm(swarm_size=20, bounds=strategy, velocity_clamp=None, initial_velocity=1.0)
    result = pso.minimize(inside_or_fail, lower, upper, termination=Termination(max_iterations=60), seed=3)
    assert result.status == Status.MAX_ITERATIONS
    np.testing.assert_allclose(result.x, upper, atol=0.5)


def test_rest_pose_is_an_initial_particle_clipped_into_the_box():
    objective = Recorder(shifted_sphere)
    lower = np.array([-1.0] * 5 + [0.5] * 5)  # 0 lies outside for the last five parameters
    upper = np.ones(10)
    ParticleSwarm(swarm_size=8).minimize(objective, lower, upper, termination=Termination(max_iterations=1), seed=0)
    np.testing.assert_array_equal(objective.inputs[0][0], [0.0] * 5 + [0.5] * 5)
    assert objective.batch_sizes == [8]


def test_latin_hypercube_has_one_point_per_stratum():
    bounds = Bounds.of([-2.0, 0.0, 10.0], [2.0, 1.0, 20.0])
    X = initial_positions(bounds, 16, "lhs", np.random.default_rng(4))
    strata = np.floor((X - bounds.lower) / bounds.width * 16).astype(int)
    for axis in range(3):
        assert sorted(strata[:, axis]) == list(range(16))


def test_ring_topology_matches_brute_force():
    rng = np.random.default_rng(9)
    positions = rng.normal(size=(7, 3))
    values = rng.normal(size=7)
    for radius in (1, 2):
        best = neighbourhood_best(positions, values, Topology.RING, radius)
        for i in range(7):
            neighbours = [(i + o) % 7 for o in range(-radius, radius + 1)]
            j = min(neighbours, key=lambda n: values[n])
            np.testing.assert_array_equal(best[i], positions[j])
    np.testing.assert_array_equal(neighbourhood_best(positions, values, Topology.GLOBAL)[0], positions[np.argmin(values)])


def test_linear_inertia_schedule_endpoints():
    pso = ParticleSwarm(inertia="linear", w_start=0.9, w_end=0.4)
    assert pso.inertia_weight(0.0) == 0.9 and pso.inertia_weight(1.0) == pytest.approx(0.4)
    assert pso.inertia_weight(0.5) == pytest.approx(0.65)


def test_truncated_last_batch_meets_the_budget_exactly():
    objective = Recorder(shifted_sphere)
    result = ParticleSwarm(swarm_size=30).minimize(
        objective, -np.ones(DIM), np.ones(DIM), termination=Termination(max_evaluations=1037), seed=0
    )
    assert result.nfev == objective.rows == 1037
    assert objective.batch_sizes[-1] == 1037 - 34 * 30 and max(objective.batch_sizes) == 30


# --------------------------------------------------------------------------- PSO: checkpoint and resume


def _assert_same_run(a, b):
    np.testing.assert_array_equal(a.x, b.x)
    assert a.fun == b.fun and a.nfev == b.nfev and a.nit == b.nit and a.status == b.status
    assert a.terms == b.terms
    for field in ("positions", "velocities", "best_positions", "best_values"):
        np.testing.assert_array_equal(getattr(a.state, field), getattr(b.state, field))
    assert a.state.rng_state == b.state.rng_state


@pytest.mark.parametrize("options", [{}, {"topology": "ring", "bounds": "random", "inertia": "linear", "init": "uniform"}])
def test_checkpoint_resume_is_bit_identical(options, tmp_path):
    lower, upper = -2.0 * np.ones(DIM), 2.0 * np.ones(DIM)
    termination = Termination(max_evaluations=1000, stall_iterations=200)
    pso = ParticleSwarm(swarm_size=30, **options)
    reference = pso.minimize(TwoTerms(), lower, upper, termination=termination, seed=21)
    assert reference.status == Status.MAX_EVALUATIONS and reference.nfev == 1000

    # Interrupted inside the 20th evaluation (Ctrl-C), with periodic checkpoints on disk.
    periodic = []

    class Interrupting(TwoTerms):
        calls = 0

        def evaluate_terms(self, X):
            Interrupting.calls += 1
            if Interrupting.calls == 20:
                raise KeyboardInterrupt
            return super().evaluate_terms(X)

    path = tmp_path / "swarm.pkl"
    interrupted = pso.minimize(
        Interrupting(),
        lower,
        upper,
        termination=termination,
        seed=21,
        callbacks=[CheckpointWriter(path, every=7), lambda info: periodic.append(info.checkpoint) if info.iteration == 7 else None],
    )
    assert interrupted.status == Status.INTERRUPTED and not interrupted.success
    assert interrupted.checkpoint.nit == 19 and interrupted.nfev == 19 * 30
    assert load_checkpoint(path).nit == 19  # written again at the interruption

    resumed_from_memory = pso.minimize(TwoTerms(), lower, upper, termination=termination, resume=interrupted.checkpoint)
    resumed_from_file = pso.minimize(TwoTerms(), lower, upper, termination=termination, resume=path)
    save_checkpoint(periodic[0], tmp_path / "seven.pkl")
    resumed_from_seven = ParticleSwarm(swarm_size=30, **options).minimize(
        TwoTerms(), lower, upper, termination=termination, resume=tmp_path / "seven.pkl"
    )
    # The module-level resume takes optimizer, options, bounds, seed and termination from the file.
    resumed_by_name = resume(TwoTerms(), path)
    for resumed in (resumed_from_memory, resumed_from_file, resumed_from_seven, resumed_by_name):
        _assert_same_run(reference, resumed)


@pytest.mark.parametrize("entry", ["minimize", "method", "module-from-file"])
def test_resume_continues_from_the_checkpoint_instead_of_restarting(entry, tmp_path):
    """What only a real resume does. A restart with the checkpoint's seed reproduces the
    uninterrupted run's result too, so comparing results cannot tell the two apart; the
    evaluations made, the first batch and the iteration numbers can."""
    lower, upper = -2.0 * np.ones(DIM), 2.0 * np.ones(DIM)
    budget = 1000
    termination = Termination(max_evaluations=budget)
    pso = ParticleSwarm(swarm_size=30)
    uninterrupted = Recorder(shifted_rosenbrock)
    reference = pso.minimize(uninterrupted, lower, upper, termination=termination, seed=21)
    stopped = pso.minimize(Recorder(shifted_rosenbrock, interrupt_at_call=14), lower, upper, termination=termination, seed=21)
    checkpoint = stopped.checkpoint
    assert stopped.status == Status.INTERRUPTED and checkpoint.nit == 13 and checkpoint.nfev == 13 * 30
    stored_positions = np.array(checkpoint.state.positions)

    resumed_objective = Recorder(shifted_rosenbrock)
    iterations, counts = [], []

    def listen(info):
        iterations.append(info.iteration)
        counts.append(info.nfev)

    if entry == "minimize":
        resumed = pso.minimize(resumed_objective, lower, upper, resume=checkpoint, callbacks=[listen])
    elif entry == "method":
        resumed = pso.resume(resumed_objective, checkpoint, callbacks=[listen])
    else:
        path = save_checkpoint(checkpoint, tmp_path / "swarm.pkl")
        resumed = resume(resumed_objective, path, callbacks=[listen])
    _assert_same_run(reference, resumed)
    # It evaluates only what the checkpoint had left of the budget...
    assert resumed_objective.rows == budget - checkpoint.nfev == resumed.nfev - checkpoint.nfev
    # ...starting with the stored swarm's next positions (not a fresh initial swarm)...
    np.testing.assert_array_equal(resumed_objective.inputs[0], stored_positions)
    assert not np.array_equal(resumed_objective.inputs[0], uninterrupted.inputs[0])
    # ...and exactly the points the uninterrupted run evaluated after the checkpoint.
    np.testing.assert_array_equal(np.concatenate(resumed_objective.inputs), np.concatenate(uninterrupted.inputs)[checkpoint.nfev :])
    # Its history continues at the checkpoint's iteration + 1, with the counts carried on.
    assert iterations == list(range(checkpoint.nit + 1, reference.nit + 1))
    assert counts[0] == checkpoint.nfev + 30 and counts[-1] == budget


def test_ctrl_c_inside_the_iteration_bookkeeping_leaves_a_whole_checkpoint(monkeypatch):
    """Ctrl-C can land anywhere, also while the driver records a finished iteration.
    The checkpoint must then be the previous iteration's, whole: once (in CI) it paired
    the new swarm state with the old counters, and the resume went its own way."""
    from supportless.optimizers.termination import StallTracker

    lower, upper = -2.0 * np.ones(DIM), 2.0 * np.ones(DIM)
    termination = Termination(max_evaluations=900)
    pso = ParticleSwarm(swarm_size=30, inertia="linear")
    reference = pso.minimize(shifted_rosenbrock, lower, upper, termination=termination, seed=5)
    update = StallTracker.update
    calls = []

    def interrupted_update(self, best, iteration, tolerance):
        calls.append(iteration)
        if len(calls) == 12:
            raise KeyboardInterrupt  # as a signal handler would, in the middle of end_iteration
        return update(self, best, iteration, tolerance)

    monkeypatch.setattr(StallTracker, "update", interrupted_update)
    stopped = pso.minimize(shifted_rosenbrock, lower, upper, termination=termination, seed=5)
    monkeypatch.setattr(StallTracker, "update", update)
    assert stopped.status == Status.INTERRUPTED
    checkpoint = stopped.checkpoint
    assert checkpoint.nit == checkpoint.state.iteration == 11 and checkpoint.nfev == 11 * 30
    _assert_same_run(reference, pso.resume(shifted_rosenbrock, checkpoint))


def test_extending_a_finished_run_equals_a_longer_run():
    # Constant inertia and whole iterations: nothing depends on the budget but when to stop.
    pso = ParticleSwarm(swarm_size=30, inertia="constant")
    lower, upper = -2.0 * np.ones(DIM), 2.0 * np.ones(DIM)
    short = pso.minimize(shifted_rosenbrock, lower, upper, termination=Termination(max_evaluations=600), seed=4)
    extended = pso.resume(shifted_rosenbrock, short.checkpoint, termination=Termination(max_evaluations=1200))
    longer = pso.minimize(shifted_rosenbrock, lower, upper, termination=Termination(max_evaluations=1200), seed=4)
    assert short.nit == 20 and extended.nit == 40
    _assert_same_run(longer, extended)


def test_swarm_state_pickles_and_resume_checks_options(tmp_path):
    pso = ParticleSwarm(swarm_size=10)
    result = pso.minimize(shifted_sphere, -np.ones(DIM), np.ones(DIM), termination=Termination(max_iterations=3), seed=0)
    state = pickle.loads(pickle.dumps(result.state))
    np.testing.assert_array_equal(state.positions, result.state.positions)
    with pytest.raises(ConfigError, match="checkpoint was written by"):
        ParticleSwarm(swarm_size=12).minimize(shifted_sphere, -np.ones(DIM), np.ones(DIM), resume=result.checkpoint)
    with pytest.raises(ConfigError, match="other bounds"):
        pso.minimize(shifted_sphere, -2 * np.ones(DIM), np.ones(DIM), resume=result.checkpoint)
    with pytest.raises(ConfigError, match="cannot resume"):
        minimize(shifted_sphere, -np.ones(DIM), np.ones(DIM), "nlopt", resume=result.checkpoint)


def test_resuming_a_finished_run_evaluates_nothing_more():
    lower, upper = -np.ones(DIM), np.ones(DIM)
    pso = ParticleSwarm(swarm_size=10)
    for termination, status in (
        (Termination(max_iterations=5), Status.MAX_ITERATIONS),
        (Termination(max_evaluations=10_000, target=10.0), Status.TARGET),  # met at the first iteration
    ):
        finished = pso.minimize(shifted_sphere, lower, upper, termination=termination, seed=0)
        assert finished.status == status

        def must_not_run(X):
            raise AssertionError("a finished run evaluated another batch on resume")

        again = pso.resume(must_not_run, finished.checkpoint)
        assert (again.status, again.nit, again.nfev, again.fun) == (status, finished.nit, finished.nfev, finished.fun)
        np.testing.assert_array_equal(again.x, finished.x)
    # minimize(resume=...) without a termination keeps the checkpoint's, not the default budget.
    short = pso.minimize(shifted_sphere, lower, upper, termination=Termination(max_evaluations=200), seed=0)
    continued = pso.minimize(must_not_run, lower, upper, resume=short.checkpoint)
    assert continued.status == Status.MAX_EVALUATIONS and continued.nfev == 200


def test_numpy_integer_budget_gives_plain_ints(tmp_path):
    termination = Termination(max_evaluations=np.int64(25), max_iterations=np.int32(100))
    assert type(termination.max_evaluations) is int and type(termination.max_iterations) is int
    result = ParticleSwarm(swarm_size=10).minimize(
        shifted_sphere, -np.ones(DIM), np.ones(DIM), termination=termination, seed=0,
        callbacks=[HistoryWriter(tmp_path / "h.jsonl")],
    )
    assert type(result.nfev) is int and result.nfev == 25
    assert json.loads((tmp_path / "h.jsonl").read_text().splitlines()[-1])["nfev"] == 25


# --------------------------------------------------------------------------- termination and callbacks


def test_stall_stops_early_on_a_flat_function():
    flat = Recorder(lambda X: np.zeros(X.shape[0]))
    result = ParticleSwarm(swarm_size=10).minimize(
        flat, -np.ones(3), np.ones(3), termination=Termination(max_evaluations=10_000, stall_iterations=5), seed=0
    )
    # The best (0) is found in iteration 1 and never improves: stop after 5 more.
    assert result.status == Status.STALLED and result.nit == 6 and result.nfev == flat.rows == 60


def test_stall_tolerance_ignores_small_improvements():
    # The best falls by 1e-3 per iteration: below a tolerance of 1e-2, it stalls.
    class Slow:
        calls = 0

        def __call__(self, X):
            Slow.calls += 1
            return np.full(X.shape[0], -1e-3 * Slow.calls)

    termination = Termination(max_iterations=1000, stall_iterations=20, stall_tolerance=1e-2)
    result = ParticleSwarm(swarm_size=4).minimize(Slow(), -np.ones(2), np.ones(2), termination=termination, seed=0)
    # Improvements beyond 1e-2 happen every 11 iterations, so a 20-iteration window never stalls...
    assert result.status == Status.MAX_ITERATIONS
    termination = Termination(max_iterations=1000, stall_iterations=10, stall_tolerance=1e-2)
    Slow.calls = 0
    result = ParticleSwarm(swarm_size=4).minimize(Slow(), -np.ones(2), np.ones(2), termination=termination, seed=0)
    # ...while a 10-iteration window does: reference at iteration 1, no gain > 1e-2 until iteration 12.
    assert result.status == Status.STALLED and result.nit == 11


def test_target_and_iteration_and_time_limits():
    result = minimize(shifted_sphere, -5 * np.ones(DIM), 5 * np.ones(DIM), "pso",
                      termination=Termination(max_evaluations=100_000, target=1.0), seed=0)
    assert result.status == Status.TARGET and result.fun <= 1.0 and result.nfev < 100_000
    result = minimize(shifted_sphere, -5 * np.ones(DIM), 5 * np.ones(DIM), "pso", swarm_size=7,
                      termination=Termination(max_iterations=9), seed=0)
    assert result.status == Status.MAX_ITERATIONS and result.nit == 9 and result.nfev == 63
    result = minimize(shifted_sphere, -5 * np.ones(DIM), 5 * np.ones(DIM), "nlopt", algorithm="LN_SBPLX",
                      termination=Termination(max_iterations=50), seed=0)
    assert result.nit == result.nfev == 50  # an nlopt iteration is one evaluation

    def slow(X):
        import time

        time.sleep(0.002)
        return shifted_sphere(X)

    clock = []
    result = minimize(slow, -np.ones(DIM), np.ones(DIM), "pso", termination=Termination(max_seconds=0.05), seed=0,
                      callbacks=[lambda info: clock.append(info.seconds)])
    # It stops at the first iteration that ends past the limit, however slow the machine.
    assert result.status == Status.MAX_SECONDS and result.seconds >= 0.05
    assert clock[-1] >= 0.05 and (len(clock) == 1 or clock[-2] < 0.05)


@pytest.mark.parametrize("config", [("pso", {}), ("nlopt", {"algorithm": "LN_BOBYQA"})], ids=config_id)
def test_callback_can_stop_the_run(config):
    seen = []

    def stop_at_five(info):
        seen.append(info.iteration)
        return info.iteration == 5

    result = run(config, shifted_sphere, -np.ones(DIM), np.ones(DIM), 5000, callbacks=[stop_at_five])
    assert result.status == Status.CALLBACK and result.nit == 5 and seen == [1, 2, 3, 4, 5]

    def raise_stop(info):
        if info.iteration == 3:
            raise StopIteration

    result = run(config, shifted_sphere, -np.ones(DIM), np.ones(DIM), 5000, callbacks=[raise_stop])
    assert result.status == Status.CALLBACK and result.nit == 3


def test_history_writer_writes_one_flushed_line_per_iteration(tmp_path):
    path = tmp_path / "out" / "history.jsonl"
    lines_while_running = []
    totals = []

    class Terms(TwoTerms):
        def evaluate_terms(self, X):
            total, terms = super().evaluate_terms(X)
            totals.append(total)
            return total, terms

    result = ParticleSwarm(swarm_size=10).minimize(
        Terms(), -np.ones(3), np.ones(3), termination=Termination(max_iterations=12), seed=0,
        callbacks=[HistoryWriter(path), lambda info: lines_while_running.append(len(path.read_text().splitlines()))],
    )
    assert lines_while_running == list(range(1, 13))  # flushed after every line
    records = [json.loads(line) for line in path.read_text().splitlines()]
    assert [r["iteration"] for r in records] == list(range(1, 13))
    assert [r["nfev"] for r in records] == [10 * i for i in range(1, 13)]
    assert [r["best"] for r in records] == pytest.approx(np.minimum.accumulate([t.min() for t in totals]).tolist())
    assert [r["mean"] for r in records] == pytest.approx([t.mean() for t in totals])
    for r in records:
        assert set(r) == {"iteration", "nfev", "best", "mean", "seconds", "terms"}
        assert set(r["terms"]) == {"a", "b"} and r["terms"]["a"] + r["terms"]["b"] == pytest.approx(r["best"])
    assert records[-1]["best"] == result.fun and records[-1]["seconds"] >= records[0]["seconds"]


# --------------------------------------------------------------------------- the counting wrapper


def test_counting_objective_truncates_counts_and_keeps_the_best():
    counter = CountingObjective(lambda X: np.array([3.0, np.nan, 1.0, 2.0])[: X.shape[0]], dim=2, max_evaluations=6)
    X = np.arange(8.0).reshape(4, 2)
    np.testing.assert_array_equal(counter(X), [3.0, np.inf, 1.0, 2.0])  # NaN is +inf
    assert counter.best_fun == 1.0 and np.array_equal(counter.best_x, [4.0, 5.0])
    assert counter(X).shape == (2,) and counter.nfev == 6 and counter.remaining == 0
    with pytest.raises(Exception, match="budget"):
        counter(X)


def test_counting_objective_rejects_bad_shapes_and_protects_the_batch():
    with pytest.raises(ConfigError, match=r"shape \(4, 1\)"):
        CountingObjective(lambda X: X[:, :1], dim=2)(np.zeros((4, 2)))

    def writes_into_input(X):
        X[0, 0] = 1.0
        return X[:, 0]

    with pytest.raises(ValueError, match="read-only"):
        CountingObjective(writes_into_input, dim=2)(np.zeros((4, 2)))


# --------------------------------------------------------------------------- nlopt adapter


@pytest.mark.parametrize("algorithm", list(NLOPT_ALGORITHMS))
def test_nlopt_objective_that_raises_still_yields_the_best_point(algorithm):
    objective = Recorder(shifted_sphere, fail_at_call=60)
    result = minimize(objective, -5 * np.ones(DIM), 5 * np.ones(DIM), "nlopt", algorithm=algorithm,
                      termination=Termination(max_evaluations=1000), seed=0)
    if objective.calls < 60:
        pytest.skip(f"{algorithm} converged before the failing call")
    assert result.status == Status.ERROR and not result.success
    assert isinstance(result.exception, RuntimeError) and "failed on purpose" in result.message
    x_seen, f_seen = objective.best()
    assert result.nfev == objective.rows == 59
    assert result.fun == f_seen and np.array_equal(result.x, x_seen)


@pytest.mark.parametrize("algorithm", ["LN_BOBYQA", "GN_CRS2_LM"])
def test_nlopt_interrupt_returns_best_so_far(algorithm):
    objective = Recorder(shifted_sphere, interrupt_at_call=40)
    result = minimize(objective, -5 * np.ones(DIM), 5 * np.ones(DIM), "nlopt", algorithm=algorithm,
                      termination=Termination(max_evaluations=1000), seed=0)
    assert result.status == Status.INTERRUPTED and result.nfev == objective.rows == 39
    assert result.fun == objective.best()[1] and result.checkpoint is None


def test_failure_before_any_evaluation_propagates():
    with pytest.raises(RuntimeError, match="on purpose"):
        minimize(Recorder(shifted_sphere, fail_at_call=1), -np.ones(3), np.ones(3), "nlopt", algorithm="LN_BOBYQA",
                 termination=Termination(max_evaluations=10))


@pytest.mark.parametrize("algorithm", ["LN_BOBYQA", "LN_COBYLA", "LN_NELDERMEAD", "LN_SBPLX"])
def test_nlopt_initial_step_with_a_fixed_parameter(algorithm):
    # The step is a fraction of each width; a fixed parameter has width 0, which nlopt refuses.
    lower, upper = np.array([-1.0, 0.5, -1.0]), np.array([1.0, 0.5, 1.0])
    result = minimize(
        lambda X: np.sum((X - 0.3) ** 2, axis=1), lower, upper, "nlopt", algorithm=algorithm, initial_step=0.1,
        termination=Termination(max_evaluations=300), seed=1,
    )
    assert result.x[1] == 0.5
    np.testing.assert_allclose(result.x[[0, 2]], 0.3, atol=1e-2)


def test_nlopt_points_are_copies_and_local_methods_start_at_rest():
    objective = Recorder(shifted_sphere)
    lower = np.array([-1.0] * 8 + [0.25, 0.25])
    result = minimize(objective, lower, np.ones(DIM), "nlopt", algorithm="LN_NELDERMEAD",
                      termination=Termination(max_evaluations=200), seed=0)
    np.testing.assert_array_equal(objective.inputs[0][0], [0.0] * 8 + [0.25, 0.25])
    rows = np.concatenate(objective.inputs)
    # Were the batches views of one buffer nlopt reuses, all rows would now be equal.
    assert len(np.unique(rows, axis=0)) > 100 and set(objective.batch_sizes) == {1}
    assert isinstance(result.fun, float) and result.nfev == objective.rows


# --------------------------------------------------------------------------- configuration errors


def test_invalid_options_raise_one_line_config_errors():
    with pytest.raises(ConfigError, match="valid values: 'reflect', 'clip', 'random'") as info:
        OPTIMIZERS.create("pso", bounds="bounce")
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="valid values: 'constant', 'linear', 'constriction'"):
        OPTIMIZERS.create("pso", inertia="exponential")
    with pytest.raises(ConfigError, match="valid options: swarm_size"):
        OPTIMIZERS.create("pso", particles=10)
    with pytest.raises(ConfigError, match="swarm_size"):
        OPTIMIZERS.create("pso", swarm_size=1)
    with pytest.raises(ConfigError, match="c1 \\+ c2 > 4"):
        OPTIMIZERS.create("pso", inertia="constriction")
    with pytest.raises(ConfigError, match="valid values: LN_BOBYQA, LN_COBYLA"):
        OPTIMIZERS.create("nlopt", algorithm="LN_FOO")
    with pytest.raises(ConfigError, match="local_algorithm"):
        OPTIMIZERS.create("nlopt", algorithm="G_MLSL", local_algorithm="GN_ISRES")
    with pytest.raises(ConfigError, match="no bound"):
        minimize(shifted_sphere, -np.ones(3), np.ones(3), termination=Termination(target=0.0))
    with pytest.raises(ConfigError, match="max_evaluations"):
        Termination(max_evaluations=0)
    with pytest.raises(ConfigError, match="exceeds upper"):
        minimize(shifted_sphere, [0.0, 2.0], [1.0, 1.0])
    with pytest.raises(ConfigError, match="equal length"):
        minimize(shifted_sphere, [0.0, 0.0], [1.0])
    with pytest.raises(ConfigError, match="seed"):
        minimize(shifted_sphere, -np.ones(3), np.ones(3), seed=-1)


def test_unseeded_run_records_its_seed():
    lower, upper = -np.ones(DIM), np.ones(DIM)
    first = minimize(shifted_sphere, lower, upper, termination=Termination(max_evaluations=300))
    again = minimize(shifted_sphere, lower, upper, termination=Termination(max_evaluations=300), seed=first.seed)
    assert isinstance(first.seed, int) and np.array_equal(first.x, again.x)


def test_interrupt_before_any_evaluation_returns_the_rest_pose():
    result = minimize(Recorder(shifted_sphere, interrupt_at_call=1), [0.5, -1.0], [1.0, 1.0], "pso",
                      termination=Termination(max_evaluations=100), seed=0)
    assert result.status == Status.INTERRUPTED and result.nfev == 0 and result.fun == math.inf
    np.testing.assert_array_equal(result.x, [0.5, 0.0])
    assert result.to_dict()["fun"] is None  # JSON has no infinity


def test_termination_progress_is_the_largest_fraction():
    assert Termination(max_evaluations=1000).progress(nfev=500, nit=3) == 0.5
    assert Termination(max_evaluations=1000, max_iterations=4).progress(nfev=500, nit=3) == 0.75
    assert Termination(max_seconds=10.0).progress(nfev=500, nit=3, seconds=2.5) == 0.25
    assert Termination(max_iterations=2).progress(nfev=0, nit=5) == 1.0
