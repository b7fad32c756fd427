"""The cluster path, exercised: the same sweep through hydra-submitit-launcher's local mode,
and through the joblib launcher. Each job runs in its own process, as on SLURM."""

from __future__ import annotations

import json

import pytest
import trimesh

from test_experiments import RUN_FILES, TINY, app_env, job_dirs, read_png, run_app  # noqa: F401  (fixture)


def launched_sweep(launcher: str, options: list[str], sweep: list[str], tmp_path, env) -> set:
    done = run_app(
        ["run", "-m", f"hydra/launcher={launcher}", *options, *sweep, *TINY, f"hydra.sweep.dir={tmp_path / 'sweep'}"],
        env, tmp_path, timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    seen = set()
    for job in job_dirs(tmp_path / "sweep"):
        for name in RUN_FILES:
            assert (job / name).is_file(), f"{launcher}: {job.name}/{name} missing"
        result = json.loads((job / "result.json").read_text())
        assert result["status"] == "max_evaluations" and result["evaluations"] == 40
        # Written by the launched process in full: the mesh and the picture read back.
        obj = trimesh.load(job / "deformed.obj", process=False, force="mesh")
        assert obj.vertices.shape == (result["mesh"]["output_vertices"], 3) and len(obj.faces) == result["mesh"]["output_faces"]
        assert read_png(job / "after.png").shape[:2] == (484, 990)
        seen.add((result["optimizer"]["label"], result["seed"]))
    return seen


@pytest.mark.slow
def test_the_e2e_sweep_through_submitit_local(tmp_path, app_env):  # noqa: F811
    """Four concurrent processes on an empty cache: one solves the weights, three wait and reuse them.
    (A built-in shape's volume mesh is its grid, not cached; the fTetWild cache under
    concurrency is tested with a file mesh in test_robustness_faults.py.)"""
    env = dict(app_env, SUPPORTLESS_CACHE_DIR=str(tmp_path / "fresh-cache"))
    seen = launched_sweep("submitit_local", ["hydra.launcher.timeout_min=10"], ["optimizer=pso,bobyqa", "seed=0,1"], tmp_path, env)
    assert seen == {("pso", 0), ("pso", 1), ("bobyqa", 0), ("bobyqa", 1)}
    assert (tmp_path / "sweep" / ".submitit").is_dir()  # the jobs really went through submitit
    logs = [(job / "supportless.log").read_text() for job in job_dirs(tmp_path / "sweep")]
    assert sum("solving bounded biharmonic weights" in log for log in logs) == 1
    assert sum("cache hit: weights-" in log for log in logs) == 3
    assert len(list((tmp_path / "fresh-cache").glob("weights-*.npz"))) == 1


@pytest.mark.slow
def test_a_sweep_through_joblib(tmp_path, app_env):  # noqa: F811
    seen = launched_sweep("joblib", ["hydra.launcher.n_jobs=2"], ["optimizer=bobyqa", "seed=0,1"], tmp_path, app_env)
    assert seen == {("bobyqa", 0), ("bobyqa", 1)}
