"""Faults, determinism and limits, with real processes.

* Ctrl-C (SIGINT) and SIGTERM during PSO keep the best-so-far result.json
  (status ``interrupted``) and a checkpoint, and ``resume=DIR`` ends with
  exactly the x and objective of a run that was never interrupted.
  (tests/test_experiments.py checks the files a SIGTERM leaves and that a
  finished run can be extended; this adds SIGINT and bit-identity.)
* A joblib sweep in which one job's process is killed with SIGKILL completes
  the other jobs, and ``supportless report`` lists the dead one as failed.
* Two runs started together on one mesh with an empty cache both succeed; the
  cache ends with exactly one readable entry per key, and one of the runs
  tetrahedralized while the other waited on the lock.
* The same config and seed give the same numbers; other seeds other swarms.
* Every long step logs its progress; the element limit's estimate is an upper
  one on fTetWild's real meshes.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from supportless.optimizers import load_checkpoint
from test_robustness import app_environment, supportless_command

# A 2D shape: no fTetWild, thousands of evaluations per second, so the budget
# below lasts long enough to be interrupted.
SIGNAL_RUN = ["mesh=cantilever2d", "budget=15000", "output.renders=false", "output.metrics=false", "output.progress=log"]


def _deform(args: list[str]) -> list[str]:
    """mode=deform unless a mode is given: these tests are of one optimisation (its signals,
    checkpoints and resume), not of the joint search's several."""
    return [] if any(a.startswith("mode=") for a in args) else ["mode=deform"]


def run(args: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*supportless_command(), "run", *args, *_deform(args)], env=env or app_environment(), cwd=cwd, capture_output=True, text=True, timeout=timeout
    )


def _default_signals() -> None:
    # A harness started in the background (nohup, `cmd &`) ignores SIGINT and a child
    # inherits that: the run must see Ctrl-C as a user's terminal sends it.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(args: list[str], cwd: Path, env: dict[str, str] | None = None) -> subprocess.Popen:
    return subprocess.Popen(
        [*supportless_command(), "run", *args, *_deform(args)], env=env or app_environment(), cwd=cwd,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_default_signals,
    )


def wait_for_lines(path: Path, count: int, process: subprocess.Popen, timeout: float = 120) -> None:
    """Wait until ``path`` has ``count`` lines (the run is well into its optimisation)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise AssertionError(f"the run ended before it was interrupted: {process.communicate()[1][-2000:]}")
        if path.exists() and len(path.read_text().splitlines()) >= count:
            return
        time.sleep(0.05)
    raise AssertionError(f"{path} did not reach {count} lines in {timeout} s")


def wait_for_file(path: Path, process: subprocess.Popen, timeout: float = 120) -> None:
    """Wait until ``path`` exists (written atomically, so existing means complete)."""
    deadline = time.monotonic() + timeout
    while not path.exists():
        if process.poll() is not None:
            raise AssertionError(f"the run ended before {path.name} was written: {process.communicate()[1][-2000:]}")
        if time.monotonic() > deadline:
            raise AssertionError(f"{path} was not written in {timeout} s")
        time.sleep(0.05)


def result(run_dir: Path) -> dict:
    return json.loads((run_dir / "result.json").read_text())


# --------------------------------------------------------------------------- signals and resume


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> dict:
    folder = tmp_path_factory.mktemp("uninterrupted")
    done = run([*SIGNAL_RUN, f"hydra.run.dir={folder / 'run'}"], folder)
    assert done.returncode == 0, done.stderr
    return result(folder / "run")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_keeps_the_best_so_far_and_resume_is_bit_identical(signum, tmp_path, uninterrupted):
    first = tmp_path / "interrupted"
    process = start([*SIGNAL_RUN, f"hydra.run.dir={first}"], tmp_path)
    wait_for_lines(first / "history.jsonl", 15, process)
    process.send_signal(signum)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 130, stderr
    assert "Traceback" not in stdout + stderr
    (line,) = stderr.strip().splitlines()  # one line: where the best result so far is
    assert line.startswith("interrupted") and str(first) in line

    stopped = result(first)
    assert stopped["status"] == "interrupted" and stopped["success"] is False
    assert 0 < stopped["evaluations"] < 15000
    assert stopped["objective"]["after"] <= stopped["objective"]["before"]
    assert len(stopped["x"]) == len(uninterrupted["x"])
    assert (first / "checkpoint.pkl").is_file() and (first / "deformed.stl").is_file()
    error = json.loads((first / "error.json").read_text())
    assert error["status"] == "interrupted"

    second = tmp_path / "resumed"
    checkpoint = load_checkpoint(first / "checkpoint.pkl")
    done = run([*SIGNAL_RUN, f"resume={first}", f"hydra.run.dir={second}"], tmp_path)
    assert done.returncode == 0, done.stderr
    resumed = result(second)
    # Resumed, not restarted: the new history starts at the checkpoint's next iteration.
    history = [json.loads(line) for line in (second / "history.jsonl").read_text().splitlines()]
    assert history[0]["iteration"] == checkpoint.nit + 1 and history[0]["nfev"] > checkpoint.nfev > 0
    assert resumed["status"] == "max_evaluations" and resumed["evaluations"] == uninterrupted["evaluations"] == 15000
    # Bit for bit: JSON floats round-trip exactly, so compare them with ==.
    assert resumed["x"] == uninterrupted["x"]
    assert resumed["objective"]["after"] == uninterrupted["objective"]["after"]
    assert resumed["terms"]["after"] == uninterrupted["terms"]["after"]
    assert resumed["iterations"] == uninterrupted["iterations"]


def test_sigterm_while_preparing_is_an_interrupted_run(tmp_path):
    # A cluster may preempt a job while it tetrahedralizes: that too is an interrupted run.
    path = tmp_path / "ball.stl"
    trimesh.creation.icosphere(subdivisions=3, radius=10.0).export(path)
    env = dict(app_environment(), SUPPORTLESS_CACHE_DIR=str(tmp_path / "cache"))  # a cold cache: fTetWild runs
    run_dir = tmp_path / "run"
    process = start(
        ["mesh=file", f"mesh.path={path}", "handles=auto", "handles.count=3", "budget=100", "output.renders=false",
         f"hydra.run.dir={run_dir}"],
        tmp_path, env,
    )
    log = run_dir / "supportless.log"
    deadline = time.monotonic() + 120
    while not (log.exists() and "tetrahedralizing" in log.read_text()):
        assert process.poll() is None, process.communicate()[1][-2000:]
        assert time.monotonic() < deadline, "the run never started tetrahedralizing"
        time.sleep(0.02)
    process.send_signal(signal.SIGTERM)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 130, stderr
    assert "Traceback" not in stdout + stderr
    assert json.loads((run_dir / "error.json").read_text())["status"] == "interrupted"
    assert not (run_dir / "result.json").exists()


def test_a_reused_run_folder_holds_only_the_last_runs_files(tmp_path):
    folder = tmp_path / "run"
    first = run(["mesh=cantilever2d", "budget=60", "output.renders=false", f"hydra.run.dir={folder}"], tmp_path)
    assert first.returncode == 0, first.stderr
    assert (folder / "checkpoint.pkl").exists() and (folder / "deformed.stl").exists()
    (folder / "error.json").write_text("{}")  # as a failed run in this folder would have left it
    second = run(
        ["mesh=cantilever2d", "budget=60", "optimizer=bobyqa", "output.meshes=false", "output.renders=false",
         f"hydra.run.dir={folder}"],
        tmp_path,
    )
    assert second.returncode == 0, second.stderr
    left = {p.name for p in folder.iterdir() if p.is_file()}
    assert not left & {"checkpoint.pkl", "deformed.stl", "rest.stl", "error.json"}, left
    assert set(result(folder)["files"]) <= left


# --------------------------------------------------------------------------- a killed joblib job


def processes_holding(path: Path) -> list[int]:
    """Pids of the processes that have ``path`` open (from /proc; no psutil)."""
    target = str(path)
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            links = [os.readlink(f"/proc/{entry}/fd/{fd}") for fd in os.listdir(f"/proc/{entry}/fd")]
        except OSError:  # the process ended, or is not ours to read
            continue
        if target in links:
            pids.append(int(entry))
    return pids


def test_a_joblib_sweep_survives_a_killed_job_and_the_report_marks_it(tmp_path):
    sweep = tmp_path / "sweep"
    process = start(
        ["-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "mesh=cantilever2d", "seed=0,1,2", "budget=15000",
         "output.renders=false", "output.metrics_resolution=32", "output.progress=log", f"hydra.sweep.dir={sweep}"],
        tmp_path,
    )
    history = sweep / "1" / "history.jsonl"
    wait_for_lines(history, 10, process)
    # The checkpoint is written after the history line of its iteration; a kill
    # between the two (seen once on CI) would leave no checkpoint to assert on.
    wait_for_file(sweep / "1" / "checkpoint.pkl", process)
    # The process writing job 1's history is the one doing its work (the HistoryWriter keeps the file open).
    (victim,) = processes_holding(history)
    os.kill(victim, signal.SIGKILL)
    stdout, stderr = process.communicate(timeout=300)
    # The sweep ends with the dead job's error, in one line, after the other jobs finished.
    assert process.returncode == 2, stderr
    assert "Traceback" not in stderr
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("error: the run's process ended with signal SIGKILL") and "resume=" in last
    for job in ("0", "2"):
        finished = result(sweep / job)
        assert finished["status"] == "max_evaluations" and finished["evaluations"] == 15000
        assert (sweep / job / "deformed.stl").is_file()
        written = trimesh.load(sweep / job / "deformed.stl", process=False, force="mesh")
        assert len(written.faces) == finished["mesh"]["output_faces"] > 0
    dead = sweep / "1"
    assert result(dead)["status"] == "running"  # the best point so far, as the last snapshot left it
    assert json.loads((dead / "error.json").read_text())["status"] == "failed"
    assert (dead / "checkpoint.pkl").is_file() and not (dead / "deformed.stl").exists()

    report = subprocess.run([*supportless_command(), "report", str(sweep)], env=app_environment(), cwd=tmp_path,
                            capture_output=True, text=True, timeout=300)
    assert report.returncode == 0, report.stderr
    with open(sweep / "report.csv", newline="") as stream:
        rows = {Path(r["run"]).name: r for r in csv.DictReader(stream)}
    assert {name: rows[name]["status"] for name in ("0", "1", "2")} == {"0": "max_evaluations", "1": "failed", "2": "max_evaluations"}
    assert "SIGKILL" in rows["1"]["error"]
    assert "SIGKILL" in (sweep / "report.md").read_text()


# --------------------------------------------------------------------------- a shared cache


@pytest.fixture(scope="module")
def concurrent_runs(tmp_path_factory):
    """Two runs of the same 3D mesh started together on an empty cache."""
    folder = tmp_path_factory.mktemp("concurrent")
    cache = folder / "cache"
    env = dict(app_environment(), SUPPORTLESS_CACHE_DIR=str(cache))
    part = folder / "part.stl"  # a file, so that fTetWild runs (built-in shapes have their own grid)
    part.write_bytes(trimesh.creation.capsule(height=20.0, radius=5.0, count=[12, 12]).export(file_type="stl"))
    args = ["mesh=file", f"mesh.path={part}", "handles=auto", "handles.count=4", "volume.edge_length=0.1", "budget=60",
            "output.renders=false", "output.metrics_resolution=32", "output.progress=log"]
    processes = [start([*args, f"hydra.run.dir={folder / name}"], folder, env) for name in ("a", "b")]
    outputs = [p.communicate(timeout=600) for p in processes]
    return folder, cache, processes, outputs


def test_concurrent_runs_share_the_cache_without_corrupting_it(concurrent_runs):
    folder, cache, processes, outputs = concurrent_runs
    for process, (stdout, stderr) in zip(processes, outputs):
        assert process.returncode == 0, stderr
    logs = [stdout for stdout, _ in outputs]
    # One run tetrahedralized and solved the weights; the other waited on the lock and read them.
    assert sum("tetrahedralizing" in log for log in logs) == 1
    assert sum("cache hit: solid-" in log for log in logs) == 1
    assert sum("cache hit: weights-" in log for log in logs) == 1
    solids, weights = sorted(cache.glob("solid-*.npz")), sorted(cache.glob("weights-*.npz"))
    assert len(solids) == 1 and len(weights) == 1
    assert not list(cache.glob("*.tmp*"))  # no half-written file left behind
    with np.load(solids[0]) as data:
        assert data["elements"].shape[1] == 4 and len(data["vertices"]) > 4
    with np.load(weights[0]) as data:
        np.testing.assert_allclose(data["weights"].sum(axis=1), 1.0, atol=1e-9)
    a, b = result(folder / "a"), result(folder / "b")
    assert a["mesh"] == b["mesh"] and a["x"] == b["x"]


def test_long_steps_log_their_progress(concurrent_runs):
    """With an empty cache every preprocessing step and the optimisation say what they are doing."""
    _, _, _, outputs = concurrent_runs
    computing = next(stdout for stdout, _ in outputs if "tetrahedralizing" in stdout)
    for line in ("tetrahedralizing", "fTetWild: about", "volume mesh:", "solving bounded biharmonic weights",
                 "prepared in", "iteration 1, 30/60 evaluations", "max_evaluations after 60 evaluations"):
        assert line in computing, f"no {line!r} in the log"


# --------------------------------------------------------------------------- determinism


def test_same_seed_same_numbers_other_seed_other_swarm(tmp_path):
    """Repeated runs on a warm cache give identical result.json numbers.

    (fTetWild itself is not deterministic from run to run; the cache keeps
    the first volume mesh, so every later run of the mesh sees the same one.)
    """
    args = ["mesh=cantilever2d", "budget=3000", "output.renders=false", "output.metrics_resolution=64", "output.progress=off"]
    runs = {}
    for name, seed in (("first", 0), ("again", 0), ("other", 1)):
        done = run([*args, f"seed={seed}", f"hydra.run.dir={tmp_path / name}"], tmp_path)
        assert done.returncode == 0, done.stderr
        runs[name] = result(tmp_path / name)
    first, again, other = runs["first"], runs["again"], runs["other"]
    for key in ("x", "objective", "terms", "metrics", "evaluations", "iterations"):
        assert first[key] == again[key], key
    history = [[json.loads(line) for line in (tmp_path / name / "history.jsonl").read_text().splitlines()] for name in runs]
    assert [(h["best"], h["mean"]) for h in history[0]] == [(h["best"], h["mean"]) for h in history[1]]
    # Another seed: another initial swarm (its first mean differs) and another result.
    assert history[2][0]["mean"] != history[0][0]["mean"]
    assert other["x"] != first["x"]


# --------------------------------------------------------------------------- limits


def test_element_estimate_of_a_cube_is_the_closed_form():
    from supportless.framework.rigging.volume import estimated_elements

    cube = trimesh.creation.box((2.0, 2.0, 2.0))
    edge = 0.1
    # volume 8, edge 0.1 * diagonal (2 sqrt 3), regular tet volume L^3 / (6 sqrt 2)
    L = edge * 2.0 * np.sqrt(3.0)
    assert estimated_elements(cube.vertices, cube.faces, edge) == pytest.approx(8.0 / (L**3 / (6.0 * np.sqrt(2.0))))
    inside_out = cube.faces[:, ::-1]
    # An inside-out (or open) surface falls back to the bounding box, the same 8 here.
    assert estimated_elements(cube.vertices, inside_out, edge) == pytest.approx(8.0 / (L**3 / (6.0 * np.sqrt(2.0))))


def test_element_estimate_is_an_upper_one_on_fine_fTetWild_meshes():
    from supportless.framework.rigging.volume import VolumeOptions, estimated_elements, tetrahedralize

    # Where the limit matters (many elements) the surface's own detail no longer
    # dominates and the estimate is above the real count (measured 0.7 to 0.8 of it
    # here; at 0.1, a few hundred elements, a curved surface can need up to twice the
    # estimate). Only the upper side is asserted: the limit refuses on the estimate, so
    # it must not undercount, while fTetWild's coarsening is not deterministic across
    # machines (CI once coarsened the box to 1,050 elements where this machine makes
    # about 7,950 every time).
    for mesh in (trimesh.creation.capsule(height=20.0, radius=5.0, count=[12, 12]), trimesh.creation.box((30, 4, 10))):
        solid = tetrahedralize(mesh.vertices, mesh.faces, VolumeOptions(edge_length=0.03))
        estimate = estimated_elements(mesh.vertices, mesh.faces, 0.03)
        assert 0 < len(solid.elements) <= estimate, (len(solid.elements), estimate)


def test_separate_parts_get_their_own_weights():
    """Two disjoint boxes: a handle's weight is 0 on the other box, rows sum to 1."""
    from supportless.framework.rigging.handles import Handles
    from supportless.framework.geometry.solid import Solid, boundary_facets
    from supportless.framework.rigging.weights import bbw_weights, connected_parts

    from solids import box_union

    left = box_union([((0, 0, 0), (2, 1, 1))], refine=0.5)
    right = box_union([((5, 0, 0), (6, 1, 1))], refine=0.5)
    vertices = np.vstack([left.vertices, right.vertices])
    elements = np.vstack([left.elements, right.elements + len(left.vertices)])
    solid = Solid(vertices, elements, boundary_facets(elements))
    labels, count = connected_parts(solid)
    assert count == 2
    handles = Handles.from_points(np.array([[0.0, 0.5, 0.5], [2.0, 0.5, 0.5], [5.5, 0.5, 0.5]]))
    W = bbw_weights(solid, handles)
    on_left = labels == labels[0]
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(W[on_left, 2], 0.0)
    np.testing.assert_array_equal(W[~on_left, :2], 0.0)
    np.testing.assert_array_equal(W[~on_left, 2], 1.0)
    # The left box blends its two handles: 1 at handle 0, 0 at handle 1, in between halfway.
    def at(point):
        return W[np.argmin(np.linalg.norm(vertices - point, axis=1))]

    assert at([0.0, 0.5, 0.5])[0] == 1.0 and at([2.0, 0.5, 0.5])[0] == 0.0
    assert 0.0 < at([1.0, 0.5, 0.5])[0] < 1.0


def test_automatic_handles_are_distinct_when_candidates_are_scarce():
    """A coarse volume mesh with exactly as many interior vertices as handles: each is
    taken once (the farthest-point swap used to repeat one, refused as two handles
    'closer than the volume mesh resolution')."""
    from supportless.framework.rigging.handles import farthest_point_handles

    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5], [9, 9, 9.0]])
    interior = np.array([True, True, True, False, False])
    handles = farthest_point_handles(vertices, 3, prefer=interior)
    assert len(np.unique(handles.starts, axis=0)) == 3
    assert {tuple(p) for p in handles.starts} == {(0, 0, 0), (1, 0, 0), (0, 1, 0)}
