"""The surface strain quantile (limits.strain, limits.strain_quantile) and the strain
percentiles every run records: against a brute-force per-edge loop and closed forms."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from supportless.experiments.measure.distortion import surface_strain_quantiles
from supportless.framework.problems.energy import DeformationBatch
from supportless.framework.errors import ConfigError
from supportless.framework.problems.limits import Limits, LimitSet, SurfaceStrainGauge, measure_result, step_back, within
from supportless.framework.problems.pipeline import build_problem, prepare
from supportless.framework.meshes.shapes import builtin_shape
from supportless.framework.geometry.solid import boundary_facets

from solids import make_context, rigid_parameters, tee
from test_experiments import app_env, run_app  # noqa: F401  (app_env is a fixture)


def brute_force_quantile(rest, deformed, facets, q):
    """The definition, edge by edge: each facet gives each of its edges an equal share of its
    rest area (a triangle a third to each of three, a 2D segment all of its length to itself);
    the answer is the smallest edge strain s whose edges with strain <= s weigh >= q of the total."""
    weight: dict[tuple[int, int], float] = {}
    for facet in facets:
        corners = [rest[i] for i in facet]
        if len(facet) == 3:
            u, v = corners[1] - corners[0], corners[2] - corners[0]
            area = 0.5 * math.sqrt(sum(c * c for c in np.cross(u, v)))
        else:
            area = math.dist(corners[0], corners[1])
        edges = [(facet[i], facet[j]) for i in range(len(facet)) for j in range(i + 1, len(facet))]
        for a, b in edges:
            key = (min(a, b), max(a, b))
            weight[key] = weight.get(key, 0.0) + area / len(edges)
    strain = {e: abs(math.dist(deformed[e[0]], deformed[e[1]]) / math.dist(rest[e[0]], rest[e[1]]) - 1.0) for e in weight}
    total = math.fsum(weight.values())
    for s in sorted(strain.values()):
        if math.fsum(w for e, w in weight.items() if strain[e] <= s) >= q * total:
            return s
    return max(strain.values())


def small_surface(dim: int, rng):
    """A coarse built-in surface with its rest vertices jittered, so that no two edges weigh
    alike and no cumulative weight meets q exactly (a grid's would)."""
    mesh = builtin_shape("cantilever", dim=dim, cell=8.0).mesh if dim == 3 else builtin_shape("cantilever", dim=2, cell=4.0).mesh
    facets = mesh.faces if dim == 3 else boundary_facets(mesh.faces)
    used = np.unique(facets)
    rest = mesh.vertices.copy()
    rest[used] += rng.normal(scale=0.3, size=(len(used), dim))
    return rest, facets


@pytest.mark.parametrize("dim", [3, 2])
def test_the_batched_quantile_and_the_metric_are_the_brute_force_loops(dim):
    rng = np.random.default_rng(dim)
    rest, facets = small_surface(dim, rng)
    gauge = SurfaceStrainGauge(rest, facets)
    P = 5
    deformed = rest[None] * rng.uniform(0.9, 1.1, size=(P, 1, dim)) + rng.normal(scale=0.4, size=(P,) + rest.shape)
    assert len(gauge.edges) > 30
    for q in (0.99, 0.9, 0.37, 1.0, 1e-6):
        batched = gauge.quantile(deformed, q)
        assert batched.shape == (P,)
        expected = [brute_force_quantile(rest, deformed[p], facets, q) for p in range(P)]
        np.testing.assert_allclose(batched, expected, rtol=1e-12, atol=0)
        for p in range(P):
            assert surface_strain_quantiles(rest, deformed[p], facets, [q])[0] == pytest.approx(expected[p], rel=1e-12)


def test_uniform_scaling_strains_every_edge_alike_and_a_rigid_motion_none():
    mesh = builtin_shape("figure", dim=3).mesh  # a grid: cumulative weights meet q exactly
    gauge = SurfaceStrainGauge(mesh.vertices, mesh.faces)
    for e in (0.07, -0.2):
        scaled = (1 + e) * mesh.vertices + np.array([3.0, -1.0, 2.0])
        for q in (0.5, 0.99, 1.0):
            assert gauge.quantile(scaled[None], q)[0] == pytest.approx(abs(e), rel=1e-12)
        np.testing.assert_allclose(surface_strain_quantiles(mesh.vertices, scaled, mesh.faces, [0.5, 0.99, 1.0]), abs(e), rtol=1e-12)
    c, s = math.cos(0.7), math.sin(0.7)
    turned = mesh.vertices @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
    assert gauge.quantile(turned[None], 0.99)[0] == pytest.approx(0.0, abs=1e-13)
    assert gauge.quantile(mesh.vertices[None], 0.99)[0] == 0.0


def test_the_quantile_is_a_limit_of_the_batch_and_of_the_written_surface():
    solid = tee(3, refine=0.5)
    context = make_context(solid, [[0, 0, 1], [-1.5, 0, 2.5], [1.5, 0, 2.5]])
    limit_set = LimitSet(context, Limits(hausdorff=None, volume=None, stretch=None, strain=0.05, inverted=False, overlap=None))
    assert limit_set.names == ("strain",) and not limit_set.reads_volume
    rng = np.random.default_rng(3)
    X = rng.normal(scale=0.05, size=(7, context.rig.num_parameters))
    X[0] = 0.0
    X[1] = rigid_parameters(context.rig.handles.centroids, [0.2, -0.1, 0.4], [1.0, 0.0, 0.0])
    batch = DeformationBatch(context, X)
    measured = limit_set.measure(batch)["strain"]
    rest, faces = context.rig.rest_surface, context.rig.surface_faces
    expected = [brute_force_quantile(rest, batch.surface_vertices[p], faces, 0.99) for p in range(len(X))]
    np.testing.assert_allclose(measured, expected, rtol=1e-12, atol=1e-15)
    assert measured[0] == pytest.approx(0.0, abs=1e-12) and measured[1] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(limit_set(batch)[:, 0], np.asarray(expected) / 0.05 - 1.0, rtol=1e-12)


@pytest.fixture(scope="module")
def mushroom():
    return prepare("builtin:mushroom")


def test_the_written_surface_is_measured_and_stepped_back_into_the_strain_limit(mushroom):
    problem = build_problem(mushroom, limits=Limits(hausdorff=None, volume=None, stretch=None, strain=0.01, strain_quantile=0.9))
    assert problem.constraint_names == ("strain", "inverted", "overlap")
    x = 0.5 * np.random.default_rng(0).uniform(problem.lower, problem.upper)
    found = measure_result(problem, x)
    rest_V, faces = problem.rest()
    independent = surface_strain_quantiles(rest_V, problem.deform(x)[0], faces, [0.9])[0]
    assert found["strain"] == pytest.approx(independent, rel=1e-12)
    assert found["strain"] > 0.01  # so it must step back
    stepped = step_back(problem, x)
    assert 0.0 < stepped.t < 1.0 and within(problem.limits, stepped.measured)
    assert stepped.measured["strain"] <= 0.01
    assert surface_strain_quantiles(rest_V, problem.deform(stepped.x)[0], faces, [0.9])[0] <= 0.01


def test_the_loop_measures_the_written_surface_which_the_proxy_understates(mushroom):
    """The optimiser's strain column is the written surface's quantile (measure_result's),
    exactly while the written surface has at most LOOP_STRAIN_FACETS facets; a random
    sample of its facets estimates it past that."""
    from supportless.framework.problems.limits import WrittenStrainSample

    problem = build_problem(mushroom, limits=Limits(hausdorff=None, volume=None, stretch=None, strain=0.5, strain_quantile=0.95))
    X = 0.5 * np.random.default_rng(1).uniform(problem.lower, problem.upper, size=(6, len(problem.lower)))
    batch = problem.batch(X)
    rest_V, faces = problem.rest()
    written = [surface_strain_quantiles(rest_V, problem.deform(x)[0], faces, [0.95])[0] for x in X]
    # Every facet: the written surface's own quantile, to rounding.
    whole = WrittenStrainSample(problem.output, max_facets=len(faces))
    assert whole.exact
    np.testing.assert_allclose(whole.quantile(batch, 0.95), written, rtol=1e-9)
    # The loop's column is its sample of the written surface (the mushroom has more facets
    # than LOOP_STRAIN_FACETS), and so is a quarter of the facets with their own areas: both near the whole.
    sample = problem.limits.written_strain_sample
    assert sample is not None and problem.limits.surface_strain is None
    loop = problem.limits.measure(batch)["strain"]
    np.testing.assert_array_equal(loop, sample.quantile(batch, 0.95))
    np.testing.assert_allclose(loop, written, rtol=0.25)
    quarter = WrittenStrainSample(problem.output, max_facets=len(faces) // 4, seed=0)
    assert not quarter.exact
    np.testing.assert_allclose(quarter.quantile(batch, 0.95), written, rtol=0.25)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"strain_quantile": 0.0}, "limit strain_quantile = 0.0 is outside (0, 1]"),
        ({"strain_quantile": 1.5}, "limit strain_quantile = 1.5 is outside (0, 1]"),
        ({"strain": -0.1}, "limit strain = -0.1 is not a positive number"),
        ({"strain": 0}, "limit strain = 0 is not a positive number"),
    ],
)
def test_bad_strain_limits_are_refused_in_one_line(kwargs, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace("]", r"\]")):
        Limits(**kwargs)
    assert Limits().strain is None and Limits().strain_quantile == 0.99 and "strain" not in Limits().active
    assert Limits(strain=0.2).active == ("hausdorff", "volume", "stretch", "strain", "inverted", "overlap")


@pytest.mark.slow
def test_the_app_bounds_the_strain_quantile_and_records_the_percentiles(tmp_path, app_env):
    out = tmp_path / "run"
    done = run_app(
        [
            "run", "mode=deform", "budget=600", "volume.edge_length=0.1", "output.metrics_resolution=64",
            "select.slicer_top_k=0", "output.renders=false", "limits.hausdorff=null", "limits.stretch=null",
            "limits.strain=0.02", f"hydra.run.dir={out}",
        ],
        app_env,
        tmp_path,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads((out / "result.json").read_text())
    entry = result["limits"]["values"]["strain"]
    assert entry["limit"] == 0.02 and entry["value"] <= 0.02 and entry["margin"] >= 0
    after = result["metrics"]["after"]
    assert after["strain_p50"] <= after["strain_p90"] <= after["strain_p99"] <= after["strain_max"]
    # The independent metric, on the same written surface, is the limit's own value (q = 0.99).
    assert after["strain_p99"] == pytest.approx(entry["value"], rel=1e-9, abs=1e-12)
    assert np.abs(result["x"]).max() > 0 and entry["value"] > 0.001  # a deformation that strains the surface
