"""End to end through the real command line: a sweep, its files, its report, interruption.

A 2 optimizers x 2 seeds sweep on a built-in shape with a tiny budget (40
evaluations, a coarse volume mesh) runs through ``supportless run -m``; a
second sweep is forced to fail (a corrupt handles file, found only after the
volume mesh is built). The tetrahedralization cache is shared by the whole
test session, so it is computed once.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from supportless.optimizers import load_checkpoint

ROOT = Path(__file__).resolve().parents[1]
# select.slicer_top_k=0: the final judge is tested in tests/test_limits_app.py and tests/test_select.py.
TINY = ["mode=deform", "budget=40", "mesh=cantilever", "volume.edge_length=0.1", "output.metrics_resolution=64", "select.slicer_top_k=0"]
RUN_FILES = [
    "result.json", "history.jsonl", "rest.stl", "deformed.stl", "deformed.obj", "handles.json",
    "convergence.png", "before.png", "after.png",
]


def supportless_command() -> list[str]:
    script = Path(sys.executable).with_name("supportless")
    return [str(script)] if script.exists() else [sys.executable, "-m", "supportless.experiments.cli"]


@pytest.fixture(scope="session")
def app_env(tmp_path_factory) -> dict[str, str]:
    """Environment for app subprocesses: one preprocessing cache for the session."""
    cache = tmp_path_factory.getbasetemp() / "supportless-cache"
    env = dict(os.environ, SUPPORTLESS_CACHE_DIR=str(cache), PYTHONUNBUFFERED="1")
    env.pop("HYDRA_FULL_ERROR", None)
    return env


def run_app(args: list[str], env: dict[str, str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([*supportless_command(), *args], env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory, app_env):
    root = tmp_path_factory.mktemp("experiments")
    ok = run_app(["run", "-m", "optimizer=pso,bobyqa", "seed=0,1", *TINY, f"hydra.sweep.dir={root / 'sweep'}"], app_env, root)
    broken = root / "broken.json"
    broken.write_text("{not json")
    failing = run_app(
        ["run", "-m", *TINY, "handles=file", f"handles.path={broken}", f"hydra.sweep.dir={root / 'failing'}"], app_env, root
    )
    return root, ok, failing


def job_dirs(sweep: Path) -> list[Path]:
    return sorted((p for p in sweep.iterdir() if p.is_dir() and p.name.isdigit()), key=lambda p: int(p.name))


def test_sweep_runs_every_job_and_writes_every_file(sweeps):
    root, ok, _ = sweeps
    assert ok.returncode == 0, ok.stderr[-3000:]
    jobs = job_dirs(root / "sweep")
    assert len(jobs) == 4
    for job in jobs:
        for name in RUN_FILES:
            assert (job / name).is_file() and (job / name).stat().st_size > 0, f"{job.name}/{name} missing"
        result = json.loads((job / "result.json").read_text())
        overrides = (job / ".hydra" / "overrides.yaml").read_text()
        assert f"optimizer={result['optimizer']['label']}" in overrides
        assert f"seed={result['seed']}" in overrides
        # Checkpoints exist for the optimizer that can resume from them.
        assert (job / "checkpoint.pkl").is_file() == (result["optimizer"]["name"] == "pso")
        assert not (job / "error.json").exists()
        assert "outputs: " + str(job) in ok.stdout


def test_result_json_records_the_run(sweeps):
    import numpy
    import scipy

    root, _, _ = sweeps
    for job in job_dirs(root / "sweep"):
        result = json.loads((job / "result.json").read_text())
        assert result["status"] == "max_evaluations" and result["success"] is True
        assert result["evaluations"] == 40 and result["budget"] == 40
        assert result["seconds"] > 0 and result["total_seconds"] >= result["seconds"]
        assert set(result["terms"]["before"]) == set(result["terms"]["after"]) == {"arap", "overhang", "intersection"}
        # The rest pose is evaluated first by both optimizers, so the result is never worse.
        assert result["objective"]["after"] <= result["objective"]["before"] + 1e-12
        assert result["terms"]["before"]["arap"] == pytest.approx(0.0, abs=1e-9)
        weights = result["energy"]["weights"]
        total = sum(weights[k] * v for k, v in result["terms"]["after"].items())
        assert total == pytest.approx(result["objective"]["after"], rel=1e-9, abs=1e-15)
        for side in ("before", "after"):
            assert result["metrics"][side]["support_volume"] > 0
            assert result["metrics"][side]["volume"] > 0
        assert result["metrics"]["before"]["self_intersection_volume"] == 0.0  # the cantilever does not overlap itself
        assert result["metrics"]["after"]["support_reduction"] == pytest.approx(
            1 - result["metrics"]["after"]["support_volume"] / result["metrics"]["before"]["support_volume"]
        )
        assert len(result["x"]) == 6 * result["mesh"]["handles"]
        assert result["versions"]["numpy"] == numpy.__version__ and result["versions"]["scipy"] == scipy.__version__
        assert result["config"]["budget"] == 40 and result["config"]["mesh"]["name"] == "cantilever"


def test_history_is_the_best_so_far_up_to_the_budget(sweeps):
    root, _, _ = sweeps
    for job in job_dirs(root / "sweep"):
        lines = [json.loads(line) for line in (job / "history.jsonl").read_text().splitlines()]
        assert lines[-1]["nfev"] == 40
        best = [line["best"] for line in lines]
        assert all(b1 >= b2 for b1, b2 in zip(best, best[1:]))
        result = json.loads((job / "result.json").read_text())
        assert best[-1] == pytest.approx(result["optimum"]["objective"], rel=1e-9)
        # What is returned is the judge's pick among the candidates, its objective recorded with it.
        chosen = result["selection"]["candidates"][result["selection"]["chosen"]]
        assert result["objective"]["after"] == pytest.approx(chosen["objective"], rel=1e-9)
        assert result["x"] == pytest.approx(chosen["x"], rel=1e-12, abs=1e-15)


def read_png(path: Path) -> np.ndarray:
    """The decoded picture (height, width, channels), floats in [0, 1]."""
    import matplotlib.image

    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", path
    return matplotlib.image.imread(path)


def red_share(image: np.ndarray) -> float:
    """Share of the pixels drawn in the risky red (shaded), not grey, blue or black."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return float(((r > 0.3) & (r > 2.5 * g) & (r > 2.5 * b)).mean())


def test_every_job_writes_pictures_and_meshes_that_read_back(sweeps, app_env):
    """Beyond their existence: the renders decode at the size they are drawn at, show
    the rest pose's risky facets in red, and the meshes are problem.deform(x) of the
    recorded x, vertex for vertex and facet for facet, in every job of the sweep."""
    import trimesh

    from supportless.framework.plumbing.cache import Cache
    from supportless.framework.problems.pipeline import HandleSpec, build_problem, prepare
    from supportless.framework.rigging.volume import VolumeOptions

    root, _, _ = sweeps
    prepared = prepare(
        "builtin:cantilever", handles=HandleSpec(), volume=VolumeOptions(edge_length=0.1),
        cache=Cache(app_env["SUPPORTLESS_CACHE_DIR"]),
    )
    problem = build_problem(prepared)
    rest_V, rest_F = problem.rest()
    tolerance = 1e-5 * problem.diagonal  # STL stores float32
    for job in job_dirs(root / "sweep"):
        result = json.loads((job / "result.json").read_text())
        before, after = read_png(job / "before.png"), read_png(job / "after.png")
        # render.render_shape draws 9.0 x 4.4 inches at 110 dpi; plot_convergence 9.0 x 3.6.
        assert before.shape[:2] == after.shape[:2] == (484, 990)
        assert read_png(job / "convergence.png").shape[:2] == (396, 990)
        for image in (before, after):
            assert image[..., :3].std() > 0.05  # a drawn shape, not a blank canvas
        assert red_share(before) > 1e-3  # the cantilever's arm underside needs support
        expected_V, expected_F = problem.deform(np.array(result["x"]))
        obj = trimesh.load(job / "deformed.obj", process=False, force="mesh")
        np.testing.assert_allclose(obj.vertices, expected_V, atol=1e-6 * problem.diagonal)
        np.testing.assert_array_equal(obj.faces, expected_F)
        for name, (V, F) in (("deformed.stl", (expected_V, expected_F)), ("rest.stl", (rest_V, rest_F))):
            stl = trimesh.load(job / name, process=False, force="mesh")
            # Every triangle, in order, with its corners in order (orientation kept).
            np.testing.assert_allclose(stl.triangles, V[F], atol=tolerance, err_msg=f"{job.name}/{name}")


def test_meshes_are_full_resolution_on_the_plate_and_match_x(sweeps, app_env):
    """Read the files back with trimesh and compare with the deformation of the recorded x."""
    import trimesh

    from supportless.framework.problems.pipeline import HandleSpec, build_problem, prepare
    from supportless.framework.plumbing.cache import Cache
    from supportless.framework.rigging.volume import VolumeOptions

    root, _, _ = sweeps
    job = job_dirs(root / "sweep")[0]
    result = json.loads((job / "result.json").read_text())
    prepared = prepare(
        "builtin:cantilever", handles=HandleSpec(), volume=VolumeOptions(edge_length=0.1),
        cache=Cache(app_env["SUPPORTLESS_CACHE_DIR"]),
    )
    problem = build_problem(prepared)
    expected_V, expected_F = problem.deform(np.array(result["x"]))
    obj = trimesh.load(job / "deformed.obj", process=False, force="mesh")
    assert obj.vertices.shape == expected_V.shape == (result["mesh"]["output_vertices"], 3)
    np.testing.assert_allclose(obj.vertices, expected_V, atol=1e-6 * problem.diagonal)
    np.testing.assert_array_equal(obj.faces, expected_F)
    for name in ("deformed.stl", "rest.stl"):
        stl = trimesh.load(job / name, force="mesh")
        assert len(stl.faces) == result["mesh"]["output_faces"]
        assert stl.bounds[0][2] == pytest.approx(0.0, abs=1e-6 * problem.diagonal)  # on the plate (up = +z)
        assert stl.is_watertight
    rest = trimesh.load(job / "rest.stl", force="mesh")
    assert rest.volume == pytest.approx(40 * 12 * 12 + 32 * 12 * 8, rel=1e-4)  # the cantilever's column and arm

    from supportless.framework.rigging.handles import read_handles

    handles = read_handles(job / "handles.json", 3)
    assert len(handles) == result["mesh"]["handles"]


def test_forced_failure_is_reported_in_one_line_and_in_error_json(sweeps):
    root, _, failing = sweeps
    assert failing.returncode == 2
    assert failing.stderr.strip().splitlines()[-1].startswith("error: ")
    assert "Traceback" not in failing.stderr
    (job,) = job_dirs(root / "failing")
    error = json.loads((job / "error.json").read_text())
    assert error["status"] == "failed" and "broken.json" in error["error"]
    assert not (job / "result.json").exists()


def test_report_lists_every_run_and_the_failed_one(sweeps, app_env):
    root, _, _ = sweeps
    out = root / "report"
    done = run_app(["report", str(root), "--out", str(out)], app_env, root)
    assert done.returncode == 0, done.stderr
    assert "5 runs (1 failed)" in done.stdout
    with open(out / "report.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 5
    finished = [r for r in rows if r["status"] == "max_evaluations"]
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(finished) == 4 and len(failed) == 1
    assert sorted((r["optimizer"], r["seed"]) for r in finished) == [("bobyqa", "0"), ("bobyqa", "1"), ("pso", "0"), ("pso", "1")]
    assert "broken.json" in failed[0]["error"]
    for row in finished:
        result = json.loads((root / row["run"] / "result.json").read_text())
        assert float(row["objective"]) == pytest.approx(result["objective"]["after"])
        assert float(row["support_reduction"]) == pytest.approx(result["metrics"]["after"]["support_reduction"])
        assert int(float(row["evaluations"])) == 40
    markdown = (out / "report.md").read_text()
    assert "## Failed runs" in markdown and "broken.json" in markdown
    # Group means over the seeds, recomputed here from the per-run rows.
    pso = [float(r["objective"]) for r in finished if r["optimizer"] == "pso"]
    mean = sum(pso) / len(pso)
    assert f"{mean:.4g}" in markdown
    html = (out / "report.html").read_text()
    assert "broken.json" in html
    for name in ("report_convergence.png", "report_pareto.png", "report_meshes.png"):
        picture = read_png(out / name)  # decodes, with a drawing on it
        assert min(picture.shape[:2]) >= 200 and picture[..., :3].std() > 0.02, name


def test_sigterm_keeps_the_best_so_far(tmp_path, app_env):
    """A run killed with SIGTERM writes its files with status "interrupted" and exits 130."""
    command = [*supportless_command(), "run", "mesh=cantilever2d", "budget=100000000", "output.snapshot_seconds=0",
               "output.progress=log", f"hydra.run.dir={tmp_path / 'run'}"]
    process = subprocess.Popen(command, env=app_env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    history = tmp_path / "run" / "history.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        if history.exists() and len(history.read_text().splitlines()) >= 5:
            break
        time.sleep(0.2)
    assert process.poll() is None, process.communicate()[1]
    # While running, result.json already holds the best point so far (a SIGKILL would leave it).
    running = json.loads((tmp_path / "run" / "result.json").read_text())
    assert running["status"] == "running" and len(running["x"]) > 0
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 130, stderr
    result = json.loads((tmp_path / "run" / "result.json").read_text())
    assert result["status"] == "interrupted" and result["success"] is False
    assert 0 < result["evaluations"] < 100000000
    assert (tmp_path / "run" / "deformed.stl").is_file() and (tmp_path / "run" / "after.png").is_file()
    # The files of the best-so-far point read back: the picture decodes, and the mesh
    # is the 2D shape's whole triangulation, flat in z = 0.
    assert read_png(tmp_path / "run" / "after.png")[..., :3].std() > 0.05
    stl = trimesh.load(tmp_path / "run" / "deformed.stl", force="mesh")
    assert len(stl.faces) == result["mesh"]["output_faces"] and np.all(stl.vertices[:, 2] == 0.0)


def test_resume_continues_a_pso_run(tmp_path, app_env):
    first = run_app(["run", *TINY, "budget=60", f"hydra.run.dir={tmp_path / 'a'}"], app_env, tmp_path)
    assert first.returncode == 0, first.stderr
    second = run_app(["run", *TINY, "budget=120", f"resume={tmp_path / 'a'}", f"hydra.run.dir={tmp_path / 'b'}"], app_env, tmp_path)
    assert second.returncode == 0, second.stderr
    a = json.loads((tmp_path / "a" / "result.json").read_text())
    b = json.loads((tmp_path / "b" / "result.json").read_text())
    assert a["evaluations"] == 60 and b["evaluations"] == 120
    assert b["objective"]["after"] <= a["objective"]["after"]
    # A real resume, not a restart with the checkpoint's seed (which would end the same):
    # the resumed process's history continues at the checkpoint's iteration + 1 with its
    # counts carried on, and it evaluates only the 120 - 60 the checkpoint had left.
    checkpoint = load_checkpoint(tmp_path / "a" / "checkpoint.pkl")
    first_history = [json.loads(line) for line in (tmp_path / "a" / "history.jsonl").read_text().splitlines()]
    resumed_history = [json.loads(line) for line in (tmp_path / "b" / "history.jsonl").read_text().splitlines()]
    swarm = first_history[0]["nfev"]
    assert checkpoint.nfev == 60 and checkpoint.nit == first_history[-1]["iteration"]
    assert [h["iteration"] for h in resumed_history] == list(range(checkpoint.nit + 1, checkpoint.nit + 1 + len(resumed_history)))
    assert resumed_history[0]["nfev"] == checkpoint.nfev + swarm and resumed_history[-1]["nfev"] == 120
    assert b["iterations"] == checkpoint.nit + len(resumed_history)
    other = run_app(["run", *TINY, "optimizer.options.swarm_size=10", f"resume={tmp_path / 'a'}", f"hydra.run.dir={tmp_path / 'c'}"], app_env, tmp_path)
    assert other.returncode == 2 and "was written by pso with options" in other.stderr
    assert not (tmp_path / "c" / "history.jsonl").exists()  # refused before optimising


def test_python_dash_m_runs_the_app(tmp_path, app_env):
    done = subprocess.run(
        [sys.executable, "-m", "supportless.experiments.run", "mesh=mushroom2d", "budget=30", "output.renders=false", f"hydra.run.dir={tmp_path}"],
        env=app_env, cwd=ROOT, capture_output=True, text=True, timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert json.loads((tmp_path / "result.json").read_text())["mesh"]["dim"] == 2


def test_an_energy_that_raises_mid_run_keeps_the_best_so_far(tmp_path, monkeypatch, app_env):
    """A bug in a term (here: it raises on its third batch) ends the run with status "error":
    result.json holds the best point so far, error.json the traceback, and the error propagates."""
    from supportless.framework.registry import ENERGIES

    from supportless.experiments import cli

    class Exploding:
        name = "exploding"
        calls = 0

        def __init__(self, context):
            self.faces = context.rig.surface_faces

        def __call__(self, batch):
            Exploding.calls += 1
            if Exploding.calls == 3:
                raise RuntimeError("boom in the third batch")
            return np.zeros(len(batch))

    ENERGIES.names()  # load the built-ins first, then add the test term
    monkeypatch.setitem(ENERGIES._factories, "exploding", Exploding)
    monkeypatch.setitem(ENERGIES._metadata, "exploding", {})
    monkeypatch.setenv("SUPPORTLESS_CACHE_DIR", app_env["SUPPORTLESS_CACHE_DIR"])
    conf = tmp_path / "conf" / "energy"
    conf.mkdir(parents=True)
    (conf / "exploding.yaml").write_text("defaults:\n  - default\n  - _self_\nterms:\n  exploding:\n    weight: 1.0\n")
    run_dir = tmp_path / "run"
    with pytest.raises(RuntimeError, match="boom in the third batch"):
        cli.main(["run", f"hydra.searchpath=[file://{tmp_path / 'conf'}]", "energy=exploding", "mesh=cantilever2d", "mode=deform",
                  "budget=1000", "output.progress=off", f"hydra.run.dir={run_dir}"])
    result = json.loads((run_dir / "result.json").read_text())
    error = json.loads((run_dir / "error.json").read_text())
    assert result["status"] == "error" and result["success"] is False
    assert result["evaluations"] == 30  # the first batch of the swarm was evaluated, the second raised
    assert (run_dir / "deformed.stl").is_file()
    assert error["type"] == "RuntimeError" and "Traceback" in error["traceback"]


def test_orientation_modes_measure_against_the_given_shape(tmp_path):
    """mode=orient turns the cantilever onto a face (no support, no distortion);
    its 'before' is still the shape as given."""
    import json
    import subprocess
    import sys

    out = tmp_path / "orient"
    proc = subprocess.run(
        [sys.executable, "-m", "supportless.experiments.run", "mesh=cantilever", "mode=orient", "output.renders=false", f"hydra.run.dir={out}"],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    result = json.loads((out / "result.json").read_text())
    assert result["mode"] == "orient" and result["orientation"]["energy_after"] < result["orientation"]["energy_before"]
    assert result["metrics"]["before"]["support_volume"] > 0
    assert result["metrics"]["after"]["support_volume"] == pytest.approx(0.0, abs=1e-9)
    assert result["metrics"]["after"]["hausdorff_rel"] < 1e-9  # a rigid turn is no distortion
    assert result["objective"]["after"] < result["objective"]["before"]
    searched = result["orientation"]["evaluations"]
    assert result["evaluations"] == searched > 0 and result["seconds"] == result["orientation"]["seconds"] > 0
    assert "history.jsonl" not in result["files"]  # no optimiser ran, so no history was written

    # orient_deform: `budget` counts the orientation's evaluations too, as in every mode.
    both = tmp_path / "both"
    proc = subprocess.run(
        [sys.executable, "-m", "supportless.experiments.run", "mesh=cantilever2d", "mode=orient_deform", "budget=1000",
         "output.renders=false", f"hydra.run.dir={both}"],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    combined = json.loads((both / "result.json").read_text())
    assert combined["evaluations"] == 1000 and 0 < combined["orientation"]["evaluations"] < 1000
    history = [json.loads(line) for line in (both / "history.jsonl").read_text().splitlines()]
    assert history[-1]["nfev"] == 1000 - combined["orientation"]["evaluations"]  # the deformation's share
    # A budget the orientation alone spends is refused in one line.
    proc = subprocess.run(
        [sys.executable, "-m", "supportless.experiments.run", "mesh=cantilever2d", "mode=orient_deform", "budget=1",
         "output.renders=false", f"hydra.run.dir={tmp_path / 'tiny'}"],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 2 and "spent by the orientation search alone" in proc.stderr
