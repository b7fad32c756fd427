"""Replay (issue 27): a run folder holds the volume mesh and handles it used, and
``volume.path=`` with ``handles=file`` repeats the run byte for byte with an empty
cache; a sweep's jobs share one volume mesh even with separate caches."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from supportless.experiments.replay import read_volume_mesh, volume_mesh_file, write_volume_mesh
from supportless.framework.plumbing.cache import Cache, digest
from supportless.framework.errors import ConfigError
from supportless.framework.problems.pipeline import prepare

from conftest import shared_mesh


def _command() -> list[str]:
    script = Path(sys.executable).with_name("supportless")
    return [str(script)] if script.exists() else [sys.executable, "-m", "supportless.experiments.cli"]


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "SUPPORTLESS_CACHE_DIR"}
    done = subprocess.run([*_command(), "run", *args], capture_output=True, text=True, env=env, cwd=cwd, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    return done


#: A small deforming run on a real surface (fTetWild meshes it): no slicer, so the
#: optimiser's own optimum is written and the result is never the rest shape.
COMMON = ["mode=deform", "budget=300", "printer.size_mm=50", "select.slicer_top_k=0", "output.renders=false"]


def test_a_run_replayed_from_its_folder_with_an_empty_cache_writes_the_same_deformed_stl(tmp_path):
    cow = shared_mesh("cow.obj")
    first, again = tmp_path / "first", tmp_path / "again"
    _run([f"mesh.path={cow}", *COMMON, f"cache.dir={tmp_path / 'cache-first'}", f"hydra.run.dir={first}"], tmp_path)
    replay = [f"volume.path={first}", "handles=file", f"handles.path={first / 'handles.json'}"]
    _run([f"mesh.path={cow}", *COMMON, *replay, f"cache.dir={tmp_path / 'cache-again'}", f"hydra.run.dir={again}"], tmp_path)

    assert list((tmp_path / "cache-first").glob("solid-*.npz"))
    assert not list((tmp_path / "cache-again").glob("solid-*.npz"))  # nothing meshed: the folder's volume mesh was used
    written = (first / "deformed.stl").read_bytes()
    assert written != (first / "rest.stl").read_bytes().replace(b"supportless rest", b"supportless deformed")  # it deformed
    assert (again / "deformed.stl").read_bytes() == written
    assert (again / "deformed.obj").read_bytes() == (first / "deformed.obj").read_bytes()
    a, b = (json.loads((d / "result.json").read_text()) for d in (first, again))
    assert a["x"] == b["x"]
    # result.json's digests are those of the files in the folder.
    for record, folder in ((a, first), (b, again)):
        vertices, elements = read_volume_mesh(folder / "volume.npz")
        assert record["inputs"]["volume_mesh"] == digest(vertices, elements)
        assert {"volume.npz", "handles.json"} <= set(record["files"])
    assert a["inputs"]["volume_mesh"] == b["inputs"]["volume_mesh"] and a["inputs"]["handles"] == b["inputs"]["handles"]
    assert a["inputs"]["volume_source"] == "fTetWild" and b["inputs"]["volume_source"].startswith("file ")


def test_a_sweeps_jobs_with_separate_caches_share_one_volume_mesh(tmp_path):
    """Two jobs, each with a cache of its own (as on two machines): the first to ask
    meshes the surface into the sweep's store, the second reads it."""
    cow = shared_mesh("cow.obj")
    sweep = tmp_path / "sweep"
    _run(
        ["-m", f"mesh.path={cow}", *COMMON, "budget=30", f"cache.dir={tmp_path / 'c0'},{tmp_path / 'c1'}", f"hydra.sweep.dir={sweep}"],
        tmp_path,
    )
    records = [json.loads((sweep / str(job) / "result.json").read_text()) for job in (0, 1)]
    assert records[0]["inputs"]["volume_mesh"] == records[1]["inputs"]["volume_mesh"]
    assert all(r["inputs"]["volume_source"] == "fTetWild, shared by the sweep" for r in records)
    assert len(list((sweep / "volume-meshes").glob("solid-*.npz"))) == 1


def test_volume_path_errors_name_the_problem_and_the_fix(tmp_path):
    with pytest.raises(ConfigError, match="does not exist.*run folder that holds volume.npz"):
        volume_mesh_file(tmp_path)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ConfigError, match="cannot be read.*give the volume.npz a run wrote"):
        read_volume_mesh(bad)
    np.savez(tmp_path / "flat.npz", vertices=np.zeros((4, 2)), elements=np.zeros((1, 3), int))
    with pytest.raises(ConfigError, match="2D run's triangle mesh.*drop volume.path"):
        read_volume_mesh(tmp_path / "flat.npz")
    np.savez(tmp_path / "odd.npz", vertices=np.zeros((4, 3)), elements=np.zeros((1, 3), int))
    with pytest.raises(ConfigError, match=r"not \(n, 3\) and \(t, 4\)"):
        read_volume_mesh(tmp_path / "odd.npz")
    np.savez(tmp_path / "dangling.npz", vertices=np.zeros((4, 3)), elements=np.array([[0, 1, 2, 7]]))
    with pytest.raises(ConfigError, match="missing vertices"):
        read_volume_mesh(tmp_path / "dangling.npz")


def test_a_volume_mesh_written_and_read_back_is_the_same_arrays(tmp_path):
    rng = np.random.default_rng(0)
    vertices, elements = rng.normal(size=(9, 3)), rng.integers(0, 9, size=(5, 4))
    write_volume_mesh(tmp_path / "v.npz", vertices, elements)
    again = read_volume_mesh(tmp_path / "v.npz")
    assert again[0].dtype == np.float64 and np.array_equal(again[0], vertices) and np.array_equal(again[1], elements)
    assert digest(*again) == digest(vertices, elements)


def test_a_volume_mesh_of_another_part_is_refused_before_any_weight_is_solved(tmp_path):
    cow = shared_mesh("cow.obj")
    tetra = (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float), np.array([[0, 1, 2, 3]]))
    with pytest.raises(ConfigError, match="does not fit cow.*bounding box"):
        prepare(str(cow), volume_mesh=tetra, cache=Cache(tmp_path / "cache"))
    with pytest.raises(ConfigError, match="built-in shape.*drop volume.path"):
        prepare("builtin:arch", volume_mesh=tetra, cache=Cache(tmp_path / "cache"))
