"""benchmarks/bench_large.py's machinery: its stage columns are what prepare and the app time, and --before imports the named commit."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from conftest import ROOT

from benchmarks import bench_large


def test_stages_time_every_column_and_read_the_cache_warm(tmp_path):
    cold = bench_large.stages("builtin:mushroom", str(tmp_path))
    warm = bench_large.stages("builtin:mushroom", str(tmp_path))
    for seconds in (cold, warm):
        assert set(bench_large.PREPARE_STAGES + bench_large.APP_STAGES) <= set(seconds)
        assert all(seconds[k] >= 0 for k in bench_large.PREPARE_STAGES + bench_large.APP_STAGES)
    # A built-in shape's grid volume is not cached; its weights are, so warm reads them.
    assert (cold["hits"], cold["misses"]) == (0, 1) and (warm["hits"], warm["misses"]) == (1, 0)
    assert (cold["facets"], cold["tets"]) == (warm["facets"], warm["tets"])


def test_checkout_puts_the_commit_first_on_the_path(tmp_path):
    inside = subprocess.run(["git", "rev-parse", "--verify", "HEAD"], cwd=ROOT, capture_output=True, check=False)
    if inside.returncode != 0:
        pytest.skip("not a git checkout: --before needs the repository's history")
    path = bench_large.checkout("HEAD", tmp_path)
    env = {**os.environ, "PYTHONPATH": str(path)}
    found = subprocess.run(
        [sys.executable, "-c", "import supportless.framework.problems.pipeline as p; print(p.__file__)"],
        cwd=ROOT, env=env, capture_output=True, text=True, check=True,
    ).stdout.strip()
    assert found.startswith(str(tmp_path)) and found.endswith("pipeline.py")
    committed = subprocess.run(["git", "show", "HEAD:framework/problems/pipeline.py"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert (tmp_path / "source" / "framework" / "problems" / "pipeline.py").read_text() == committed
