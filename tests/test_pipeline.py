"""mesh -> solid -> handles -> weights -> problem, end to end, in 2D and 3D."""

import time

import numpy as np
import pytest

from supportless.framework.plumbing.cache import Cache
from supportless.framework.problems.energy import Printer
from supportless.framework.errors import ConfigError
from supportless.framework.problems.pipeline import HandleSpec, TermSpec, build_problem, prepare
from supportless.framework.rigging.volume import VolumeOptions

from conftest import shared_mesh


@pytest.fixture(scope="module", params=["builtin:mushroom", "builtin:figure2d"])
def problem(request):
    return build_problem(prepare(request.param, volume=VolumeOptions(edge_length=0.08)))


def test_evaluate_terms_and_deform(problem):
    rng = np.random.default_rng(1)
    X = rng.uniform(problem.lower, problem.upper, size=(6, problem.num_parameters))
    X[0] = 0.0
    total, terms = problem.evaluate_terms(X)
    assert total.shape == (6,) and set(terms) == {"arap", "overhang", "intersection"}
    expected = sum(problem.energy.weights[k] * terms[k] for k in terms)
    np.testing.assert_allclose(total, expected, rtol=1e-12)
    np.testing.assert_allclose(problem.evaluate(X), total)
    assert abs(terms["arap"][0]) < 1e-9  # the rest pose is not distorted
    V, F = problem.deform(X[0])
    R, _ = problem.rest()
    np.testing.assert_allclose(V, R, atol=1e-9 * problem.diagonal)
    V1, _ = problem.deform(X[1])
    assert (V1 @ problem.printer.up).min() == pytest.approx(0.0, abs=1e-12)  # on the plate
    assert len(F) == len(problem.output.faces)


def test_second_prepare_hits_the_cache(tmp_path):
    from supportless.framework.meshes.mesh_formats import save_mesh
    from supportless.framework.meshes.shapes import builtin_shape

    shape = builtin_shape("cantilever").mesh
    path = save_mesh(tmp_path / "cantilever.stl", shape.vertices, shape.faces)  # a file: meshed by fTetWild
    cache = Cache(tmp_path / "cache")
    started = time.perf_counter()
    cold = prepare(str(path), handles=HandleSpec("auto", 4), volume=VolumeOptions(edge_length=0.1), cache=cache)
    wall = time.perf_counter() - started
    assert cache.hits == 0 and cache.misses == 3  # the parsed mesh, volume mesh and weights
    # Each stage is timed, in order, and the laps add up to no more than the call.
    assert list(cold.seconds) == ["load", "volume mesh", "small parts", "handles", "weights"]
    from benchmarks.bench_large import PREPARE_STAGES

    assert tuple(cold.seconds) == PREPARE_STAGES  # the benchmark's columns are prepare's stages
    assert all(v >= 0 for v in cold.seconds.values()) and sum(cold.seconds.values()) <= wall
    assert cold.seconds["volume mesh"] == max(cold.seconds.values())  # fTetWild, cold
    again = Cache(tmp_path / "cache")
    prepare(str(path), handles=HandleSpec("auto", 4), volume=VolumeOptions(edge_length=0.1), cache=again)
    assert again.hits == 3 and again.misses == 0


def test_a_recomputed_volume_mesh_gets_its_own_weights(tmp_path, monkeypatch):
    """fTetWild gives another mesh each time: weights cached for a lost volume mesh must not be reused."""
    from supportless.framework.meshes.mesh_formats import save_mesh
    from supportless.framework.meshes.shapes import builtin_shape

    shape = builtin_shape("cantilever").mesh
    path = save_mesh(tmp_path / "cantilever.stl", shape.vertices, shape.faces)
    handles = tmp_path / "handles.json"
    handles.write_text('{"handles": [[5, 0, 5], [40, 0, 35]]}')  # fixed handles: their key does not change
    cache = Cache(tmp_path / "cache")
    coarse = prepare(str(path), handles=HandleSpec(str(handles)), volume=VolumeOptions(edge_length=0.1), cache=cache)
    # Lose the volume mesh entry, and let "fTetWild" return another mesh (a finer one) this time.
    for entry in (tmp_path / "cache").glob("solid-*.npz"):
        entry.unlink()
    import supportless.framework.problems.pipeline
    from supportless.framework.rigging.volume import tetrahedralize

    monkeypatch.setattr(supportless.framework.problems.pipeline, "tetrahedralize", lambda V, F, options: tetrahedralize(V, F, VolumeOptions(edge_length=0.07)))
    again = prepare(str(path), handles=HandleSpec(str(handles)), volume=VolumeOptions(edge_length=0.1), cache=Cache(tmp_path / "cache"))
    assert len(again.rig.solid.vertices) != len(coarse.rig.solid.vertices)
    assert again.rig.weights.shape == (len(again.rig.solid.vertices), 2)


def test_builtin_shapes_get_the_same_volume_mesh_every_time():
    first = prepare("builtin:figure", cache=Cache(enabled=False)).rig.solid
    second = prepare("builtin:figure", cache=Cache(enabled=False)).rig.solid
    np.testing.assert_array_equal(first.vertices, second.vertices)
    np.testing.assert_array_equal(first.elements, second.elements)
    np.testing.assert_allclose(first.volume, 11904.0)  # the figure's boxes, by hand


def test_automatic_handle_count(tmp_path):
    prepared = prepare("builtin:arch", handles=HandleSpec("auto", 7), volume=VolumeOptions(edge_length=0.1))
    assert len(prepared.rig.handles) == 7


def test_unknown_energy_and_bad_printer_fail_clearly():
    prepared = prepare("builtin:figure2d")
    with pytest.raises(ConfigError, match="unknown energy 'nope'; known energies: .*arap"):
        build_problem(prepared, terms=[TermSpec("nope")])
    with pytest.raises(ConfigError, match="has 3 components but the shape is 2D"):
        build_problem(prepared, printer=Printer((0, 0, 1)))
    with pytest.raises(ConfigError, match="weight of energy 'arap' is -1"):
        build_problem(prepared, terms=[TermSpec("arap", -1.0)])


def test_dense_scan_deforms_at_full_resolution():
    """The 70k-facet bunny: weights on a coarse proxy, output at full resolution."""
    prepared = prepare(str(shared_mesh("stanford-bunny.obj")), handles=HandleSpec("auto", 11))
    assert len(prepared.output.faces) > 69000
    assert len(prepared.rig.solid.elements) < 15000
    problem = build_problem(prepared, printer=Printer((0, 1, 0)))
    V0 = prepared.output.vertices
    import trimesh

    from supportless.framework.rigging.skinning import rotation_matrices
    from solids import rigid_parameters

    # The output is the input file's own surface (trimesh's reading of it), placed on the plate.
    raw = trimesh.load(str(shared_mesh("stanford-bunny.obj")), force="mesh", process=False)
    assert len(raw.faces) == len(prepared.output.faces)
    rest, _ = problem.deform(np.zeros(problem.num_parameters))
    np.testing.assert_allclose(rest - rest.mean(0), V0 - V0.mean(0), atol=1e-12 * problem.diagonal)
    # The same rigid motion for every handle moves every full-resolution vertex rigidly
    # (weights interpolated from the proxy still sum to 1), up to the move onto the plate.
    angles = np.array([0.1, -0.2, 0.15])
    x = rigid_parameters(prepared.rig.handles.centroids, angles, [0.01, 0.0, -0.02])
    moved, F = problem.deform(x)
    expected = V0 @ rotation_matrices(angles, 3).T
    np.testing.assert_allclose(moved - moved.mean(0), expected - expected.mean(0), atol=1e-9 * problem.diagonal)
    # One handle turned alone: the surface bends (not rigid), smoothly (finite, nothing flies off).
    x = np.zeros(problem.num_parameters)
    x[3] = 0.2
    bent, _ = problem.deform(x)
    assert np.isfinite(bent).all() and bent.shape == V0.shape
    assert np.abs(bent - bent.mean(0) - (V0 - V0.mean(0))).max() > 1e-3 * problem.diagonal
    assert np.abs(bent - rest).max() < 0.5 * problem.diagonal


def test_orient_turns_rig_and_output_together():
    from supportless.experiments.solve import orient

    prepared = prepare("builtin:mushroom", volume=VolumeOptions(edge_length=0.08))
    # The app's default overhang term (prism, margin 10), passed in: the solve path names no energy itself.
    oriented = orient(prepared, Printer.default(3), TermSpec("overhang", 1.0, {"variant": "prism", "margin": 10.0}),
                      options={"samples": 64, "hull_candidates": 16, "refine": 1})
    turned, result = oriented.prepared, oriented.orientation
    assert result.energy_after < 1e-9 < result.energy_before  # the cap goes down on the plate
    np.testing.assert_allclose(turned.output.vertices, result.apply(prepared.output.vertices))
    np.testing.assert_array_equal(turned.rig.weights, prepared.rig.weights)
    problem = build_problem(turned)
    assert problem.terms(np.zeros((1, problem.num_parameters)))["overhang"][0] < 1e-9
    # Deforming the turned rig at rest gives the turned full-resolution surface.
    V, _ = problem.deform(np.zeros(problem.num_parameters))
    R, _ = problem.rest()
    np.testing.assert_allclose(V, R, atol=1e-9 * problem.diagonal)
