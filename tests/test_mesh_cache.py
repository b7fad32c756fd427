"""The disk cache of loaded meshes (framework/meshes/mesh_cache.py): warm equals cold, keys follow the bytes, bad entries are re-parsed."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest

import supportless.framework.meshes.mesh as mesh_module
from supportless.framework.meshes import mesh_cache
from supportless.framework.plumbing.cache import Cache
from supportless.framework.errors import MeshError
from supportless.framework.meshes.mesh import load_mesh
from supportless.framework.problems.pipeline import HandleSpec, prepare
from supportless.framework.meshes.shapes import builtin_shape
from supportless.framework.rigging.volume import VolumeOptions

from test_mesh import MEDIT_TWO_TETS, write_obj


def repaired_obj(path):
    """A cantilever OBJ that needs repairs: inside-out facets, a duplicate vertex and a duplicate facet."""
    shape = builtin_shape("cantilever").mesh
    vertices = np.vstack([shape.vertices, shape.vertices[:1]])  # an unused duplicate of vertex 0
    faces = np.vstack([shape.faces[:, ::-1], shape.faces[:1, ::-1]])  # inward, and one facet twice
    return write_obj(path, vertices, faces)


def planar_obj(path):
    grid = np.array([[x, y, 0.0] for y in range(3) for x in range(3)], float)
    faces = [[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4], [3, 4, 7], [3, 7, 6], [4, 5, 8], [4, 8, 7]]
    return write_obj(path, grid + [0.0, 0.0, 2.5], faces)  # at z = 2.5: a repair notice


def assert_same_mesh(a, b):
    assert a.dim == b.dim and a.name == b.name and a.repairs == b.repairs
    assert a.vertices.dtype == b.vertices.dtype and a.faces.dtype == b.faces.dtype
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)
    assert (a.tets is None) == (b.tets is None)
    if a.tets is not None:
        np.testing.assert_array_equal(a.tets, b.tets)


@pytest.mark.parametrize("make", ["repaired", "planar", "medit"])
def test_warm_load_equals_cold_and_the_uncached_load(tmp_path, make, monkeypatch):
    if make == "repaired":
        path = repaired_obj(tmp_path / "part.obj")
    elif make == "planar":
        path = planar_obj(tmp_path / "plane.obj")
    else:
        path = tmp_path / "two.mesh"
        path.write_text(MEDIT_TWO_TETS)
    uncached = load_mesh(path)
    assert uncached.repairs  # each case exercises a repair notice, so the notices are cached too
    cold_cache = Cache(tmp_path / "cache")
    cold = load_mesh(path, cache=cold_cache)
    assert (cold_cache.hits, cold_cache.misses) == (0, 1)
    assert_same_mesh(cold, uncached)
    warm_cache = Cache(tmp_path / "cache")
    monkeypatch.setattr(mesh_module, "_parse", lambda *a, **k: pytest.fail("parsed again on a warm load"))
    warm = load_mesh(path, cache=warm_cache)
    assert (warm_cache.hits, warm_cache.misses) == (1, 0)
    assert_same_mesh(warm, uncached)


def test_a_changed_file_is_parsed_again_and_a_touched_one_is_not(tmp_path):
    path = repaired_obj(tmp_path / "part.obj")
    cache = Cache(tmp_path / "cache")
    first = load_mesh(path, cache=cache)
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns + 10**9, stat.st_mtime_ns + 10**9))  # same bytes, newer time
    load_mesh(path, cache=cache)
    assert (cache.hits, cache.misses) == (1, 1)
    text = path.read_text().splitlines()
    x, y, z = map(float, text[0].split()[1:])
    text[0] = f"v {x - 1.5:.17g} {y:.17g} {z:.17g}"  # move one vertex: the file is another mesh
    path.write_text("\n".join(text) + "\n")
    changed = load_mesh(path, cache=cache)
    assert (cache.hits, cache.misses) == (1, 2)
    assert_same_mesh(changed, load_mesh(path))
    assert not np.array_equal(changed.vertices, first.vertices)


def test_same_bytes_under_another_name_hit_and_keep_their_own_name(tmp_path, monkeypatch):
    path = repaired_obj(tmp_path / "part.obj")
    copy = tmp_path / "copy.obj"
    copy.write_bytes(path.read_bytes())
    expected = load_mesh(copy)
    load_mesh(path, cache=Cache(tmp_path / "cache"))
    monkeypatch.setattr(mesh_module, "_parse", lambda *a, **k: pytest.fail("parsed again"))
    cache = Cache(tmp_path / "cache")
    loaded = load_mesh(copy, cache=cache)
    assert loaded.name == "copy.obj" and cache.hits == 1
    assert_same_mesh(loaded, expected)


def test_the_dimension_asked_is_part_of_the_key(tmp_path):
    path = planar_obj(tmp_path / "plane.obj")
    cache = Cache(tmp_path / "cache")
    assert load_mesh(path, cache=cache).dim == 2
    with pytest.raises(MeshError, match="no volume"):
        load_mesh(path, dim=3, cache=cache)  # not served the 2D entry


def test_a_corrupt_entry_is_parsed_again_with_a_warning(tmp_path):
    path = repaired_obj(tmp_path / "part.obj")
    cache = Cache(tmp_path / "cache")
    load_mesh(path, cache=cache)
    (entry,) = (tmp_path / "cache").glob("mesh-*.npz")
    entry.write_bytes(b"half an npz file")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        again = load_mesh(path, cache=cache)
    assert any("corrupt" in str(w.message) and "recomputing" in str(w.message) for w in caught)
    assert_same_mesh(again, load_mesh(path))
    fresh = Cache(tmp_path / "cache")
    load_mesh(path, cache=fresh)
    assert fresh.hits == 1  # the entry was written again


@pytest.mark.parametrize(
    "damage",
    [
        lambda a: a.pop("faces"),
        lambda a: a.update(faces=a["faces"] + len(a["vertices"])),  # indices past the vertices
        lambda a: a.update(dim=np.array(4)),
        lambda a: a.update(vertices=a["vertices"][:, :2]),
    ],
    ids=["missing array", "bad indices", "bad dimension", "bad shape"],
)
def test_a_readable_entry_that_is_not_a_mesh_is_parsed_again(tmp_path, damage):
    path = repaired_obj(tmp_path / "part.obj")
    cache = Cache(tmp_path / "cache")
    good = load_mesh(path, cache=cache)
    key = mesh_cache.mesh_key(path.read_bytes(), ".obj", None)
    arrays = mesh_cache.to_arrays(good)
    damage(arrays)
    cache.store("mesh", key, arrays)
    with pytest.warns(UserWarning, match="not a mesh this version wrote"):
        again = load_mesh(path, cache=cache)
    assert_same_mesh(again, good)
    fresh = Cache(tmp_path / "cache")
    assert_same_mesh(load_mesh(path, cache=fresh), good)
    assert fresh.hits == 1  # repaired in place: no warning the next time


def test_a_bad_file_is_not_cached_and_fails_the_same_way_every_time(tmp_path):
    path = tmp_path / "flat.obj"
    write_obj(path, [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2]])
    cache = Cache(tmp_path / "cache")
    for _ in range(2):
        with pytest.raises(MeshError, match="no volume"):
            load_mesh(path, dim=3, cache=cache)
    assert not list((tmp_path / "cache").glob("mesh-*.npz"))


def test_the_loader_fingerprint_follows_library_versions(monkeypatch):
    mesh_cache.loader_fingerprint.cache_clear()
    before = mesh_cache.loader_fingerprint()
    real = mesh_cache.metadata.version
    monkeypatch.setattr(mesh_cache.metadata, "version", lambda name: "99.0" if name == "trimesh" else real(name))
    mesh_cache.loader_fingerprint.cache_clear()
    try:
        assert mesh_cache.loader_fingerprint() != before
    finally:
        monkeypatch.undo()
        mesh_cache.loader_fingerprint.cache_clear()
    assert mesh_cache.loader_fingerprint() == before


def test_a_disabled_cache_writes_nothing(tmp_path):
    path = repaired_obj(tmp_path / "part.obj")
    cache = Cache(tmp_path / "cache", enabled=False)
    assert_same_mesh(load_mesh(path, cache=cache), load_mesh(path))
    assert not (tmp_path / "cache").exists()


def test_a_warm_prepare_parses_nothing_and_equals_the_cold_one(tmp_path, monkeypatch):
    path = repaired_obj(tmp_path / "part.obj")
    options = dict(handles=HandleSpec("auto", 4), volume=VolumeOptions(edge_length=0.1))
    cold = prepare(str(path), cache=Cache(tmp_path / "cache"), **options)
    monkeypatch.setattr(mesh_module, "_parse", lambda *a, **k: pytest.fail("parsed again on a warm prepare"))
    warm_cache = Cache(tmp_path / "cache")
    warm = prepare(str(path), cache=warm_cache, **options)
    assert (warm_cache.hits, warm_cache.misses) == (3, 0)  # mesh, volume mesh, weights
    assert warm.notices == cold.notices
    for a, b in [
        (warm.rig.solid.vertices, cold.rig.solid.vertices),
        (warm.rig.solid.elements, cold.rig.solid.elements),
        (warm.rig.weights, cold.rig.weights),
        (warm.output.vertices, cold.output.vertices),
        (warm.output.faces, cold.output.faces),
        (warm.output.weights, cold.output.weights),
    ]:
        np.testing.assert_array_equal(a, b)


def test_the_app_parses_a_file_once_when_validation_reads_its_dimension(tmp_path, monkeypatch):
    """With a print direction, validation reads the file for its dimension: through the
    run's cache, so that prepare loads those arrays instead of parsing the file again."""
    from test_configs import compose_app

    from supportless.experiments.validate import validate

    path = repaired_obj(tmp_path / "part.obj")
    parsed = []
    real = mesh_module._parse
    monkeypatch.setattr(mesh_module, "_parse", lambda *a, **k: parsed.append(1) or real(*a, **k))
    cfg = compose_app(["mesh=file", f"mesh.path={path}", "printer=y_up", f"cache.dir={tmp_path / 'cache'}", "handles=auto", "handles.count=3"])
    settings = validate(cfg)
    assert len(parsed) == 1
    prepared = prepare(settings.mesh_spec, handles=settings.handles, volume=VolumeOptions(edge_length=0.1), cache=settings.cache)
    assert len(parsed) == 1 and settings.cache.hits >= 1
    assert prepared.notices[: len(load_mesh(path).repairs)] == load_mesh(path).repairs
