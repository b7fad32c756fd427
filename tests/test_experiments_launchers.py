"""The cluster path, exercised: the same sweep through hydra-submitit-launcher's local mode,
and through the joblib launcher. Each job runs in its own process, as on SLURM."""

from __future__ import annotations

import json

import pytest

from test_experiments import RUN_FILES, TINY, app_env, job_dirs, run_app  # noqa: F401  (fixture)


@pytest.mark.slow
@pytest.mark.parametrize("launcher", ["submitit_local", "joblib"])
def test_sweep_through_launcher(launcher, tmp_path, app_env):  # noqa: F811
    extra = ["hydra.launcher.timeout_min=10"] if launcher == "submitit_local" else ["hydra.launcher.n_jobs=2"]
    done = run_app(
        ["run", "-m", f"hydra/launcher={launcher}", *extra, "optimizer=pso,bobyqa", "seed=0,1", *TINY,
         f"hydra.sweep.dir={tmp_path / 'sweep'}"],
        app_env, tmp_path, timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    jobs = job_dirs(tmp_path / "sweep")
    assert len(jobs) == 4
    seen = set()
    for job in jobs:
        for name in RUN_FILES:
            assert (job / name).is_file(), f"{launcher}: {job.name}/{name} missing"
        result = json.loads((job / "result.json").read_text())
        assert result["status"] == "max_evaluations" and result["evaluations"] == 40
        seen.add((result["optimizer"]["label"], result["seed"]))
    assert seen == {("pso", 0), ("pso", 1), ("bobyqa", 0), ("bobyqa", 1)}
    if launcher == "submitit_local":
        assert (tmp_path / "sweep" / ".submitit").is_dir()  # the jobs really went through submitit
